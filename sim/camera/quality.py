"""Quality presets of the fast engines: named sets of explicit parameters.

Users pick a preset (``--quality standard``) or pass the parameters. What each preset costs and
how much error it leaves is measured by ``cell bench tradeoff`` (docs/camera-twin.md).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Quality:
    """How hard an engine works per pixel.

    ``supersample``: n x n stratified sub-samples over each pixel's footprint.
    ``prefilter``: integrate the pattern over each sub-sample's footprint (summed-area table)
    instead of point-sampling it.
    ``lobe_samples``: samples of the specular lobe per sub-sample (screen emitter only).
    """

    name: str
    supersample: int
    prefilter: bool
    lobe_samples: int

    def __post_init__(self) -> None:
        if self.supersample < 1 or self.lobe_samples < 1:
            raise ValueError(f"quality {self.name!r}: supersample and lobe_samples must be >= 1")


PRESETS: dict[str, Quality] = {
    "draft": Quality("draft", supersample=1, prefilter=True, lobe_samples=16),
    "standard": Quality("standard", supersample=2, prefilter=True, lobe_samples=64),
    "fine": Quality("fine", supersample=4, prefilter=True, lobe_samples=256),
}


def resolve(quality: str | Quality) -> Quality:
    """A preset by name, or an explicit :class:`Quality` as it is."""
    if isinstance(quality, Quality):
        return quality
    try:
        return PRESETS[quality]
    except KeyError:
        raise ValueError(
            f"unknown quality preset {quality!r}; expected one of {', '.join(PRESETS)}"
        ) from None
