"""The study's success rate (paper section 5.2): how much of the defects a camera sees.

success = (pixels where the golden and the defective image differ by at least ``chi`` in any
channel) / (the estimated number of defect pixels, ``count x area x scale^2``).

How partial pixels count: a pixel counts as one whole different pixel as soon as any of its
channels differs by ``chi`` or more, however small the part of it the defect covers; pixels the
defect changes outside its own footprint (a highlight or shadow it moves) count too. The estimate
in the denominator is the defects' area in pixels at the nominal scale, a real number, not
foreshortened by the viewing angle. So at coarse scales a 0.28 px^2 crater that straddles pixel
borders can change up to 4 pixels and the raw ratio exceeds 1; at oblique views the defects
cover fewer pixels than the estimate and the rate falls with cos(view), as the paper's metric
intends. ``success_rate`` is the raw ratio clipped to 0..1; ``raw_ratio`` keeps the unclipped
value.

Which chi: 1 DN (the default) counts any change an ideal 8-bit sensor records. A cell's compare
step must also reject its own noise and part-to-part variation, so it flags a pixel only when it
differs from the golden by more than a band of several DN (about 6-12 DN for the camera twin at
the study's exposure); the study can record rates at further thresholds
(``cell study run --chi-dn 1,4,8,16``, columns ``success_rate_chi{N}``) so a planner can read the
column matched to the cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_CHI_DN = 1
DEFECT_COUNT = 25


@dataclass(frozen=True)
class Success:
    diff_pixels: int
    expected_pixels: float
    raw_ratio: float
    success_rate: float


def expected_defect_pixels(area_mm2: float, px_per_mm: float, count: int = DEFECT_COUNT) -> float:
    """The paper's estimate of the pixels covering the defects: count x area x scale^2."""
    if not (area_mm2 > 0 and px_per_mm > 0 and count > 0):
        raise ValueError(
            f"need area > 0, scale > 0 and count > 0, got {area_mm2}, {px_per_mm}, {count}"
        )
    return float(count * area_mm2 * px_per_mm**2)


def different_pixels(golden: np.ndarray, defective: np.ndarray, chi: int = DEFAULT_CHI_DN) -> int:
    """Pixels where any channel differs by at least ``chi`` digital numbers.

    Images are integer sensor output (uint8 or uint16), shape (H, W) or (H, W, C), same shape.
    """
    if golden.shape != defective.shape:
        raise ValueError(f"image shapes differ: {golden.shape} vs {defective.shape}")
    for img in (golden, defective):
        if not np.issubdtype(img.dtype, np.integer):
            raise TypeError(f"the metric compares quantised sensor images, got {img.dtype}")
    if chi < 1:
        raise ValueError(f"chi must be >= 1 DN, got {chi}")
    # int32 so that uint8/uint16 differences neither wrap nor overflow.
    diff = np.abs(golden.astype(np.int32) - defective.astype(np.int32)) >= chi
    if diff.ndim == 3:
        diff = diff.any(axis=-1)
    return int(np.count_nonzero(diff))


def different_pixels_at(
    golden: np.ndarray, defective: np.ndarray, chis: tuple[int, ...]
) -> list[int]:
    """:func:`different_pixels` at each threshold of ``chis`` (one difference image)."""
    if not chis:
        raise ValueError("need at least one threshold")
    different_pixels(golden[:0], defective[:0], min(chis))  # the same checks, on no pixels
    diff = np.abs(golden.astype(np.int32) - defective.astype(np.int32))
    if diff.ndim == 3:
        diff = diff.max(axis=-1)
    return [int(np.count_nonzero(diff >= c)) for c in chis]


def parse_chis(text: str) -> tuple[int, ...]:
    """``"1,4,8,16"`` -> (1, 4, 8, 16): distinct integers >= 1, the first one the main one."""
    try:
        chis = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise ValueError(f"chi thresholds must be integers [DN], got {text!r}") from None
    if not chis or min(chis) < 1 or len(set(chis)) != len(chis):
        raise ValueError(f"chi thresholds must be distinct integers >= 1 DN, got {text!r}")
    return chis


def rate(diff_pixels: int, expected: float) -> float:
    """The success rate of a count of different pixels: clipped to 0..1."""
    return min(max(diff_pixels / expected, 0.0), 1.0)


def success(
    golden: np.ndarray,
    defective: np.ndarray,
    *,
    area_mm2: float,
    px_per_mm: float,
    count: int = DEFECT_COUNT,
    chi: int = DEFAULT_CHI_DN,
) -> Success:
    """The success rate of one defective image against its golden image."""
    n = different_pixels(golden, defective, chi)
    expected = expected_defect_pixels(area_mm2, px_per_mm, count)
    raw = n / expected
    return Success(n, expected, raw, rate(n, expected))
