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
    ``defect_pitch_mm``: where a pixel's footprint overlaps a defect's bounding box, the part of
    the pixel inside the box's image is sampled again with sub-samples at most this far apart
    on the plate (per axis, and never coarser than ``supersample``), and the defect's change of
    radiance over the flat plate is added to the pixel (sim/camera/defect_sampling.py). The
    preset's n x n sub-samples elsewhere: a 0.6 mm crater at 1 px/mm covers 0.28 px^2 and a
    crack 0.06 px^2, which n x n point samples per pixel do not resolve. 0 switches it off
    (every sub-sample then sees the defects directly, as before this parameter existed).
    """

    name: str
    supersample: int
    prefilter: bool
    lobe_samples: int
    defect_pitch_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.supersample < 1 or self.lobe_samples < 1:
            raise ValueError(f"quality {self.name!r}: supersample and lobe_samples must be >= 1")
        if not self.defect_pitch_mm >= 0:
            raise ValueError(f"quality {self.name!r}: defect_pitch_mm must be >= 0 (0 = off)")


# Defect pitches: 0.1 mm puts 6 x 6 sub-samples on a 0.6 mm crater and one across a 0.1 mm
# crack; 0.05 mm 12 x 12 and 2; 0.025 mm 24 x 24 and 4 (cost: docs/tradeoff/README.md).
PRESETS: dict[str, Quality] = {
    "draft": Quality("draft", supersample=1, prefilter=True, lobe_samples=16, defect_pitch_mm=0.1),
    "standard": Quality(
        "standard", supersample=2, prefilter=True, lobe_samples=64, defect_pitch_mm=0.05
    ),
    "fine": Quality("fine", supersample=4, prefilter=True, lobe_samples=256, defect_pitch_mm=0.025),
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
