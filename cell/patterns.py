"""The lighting patterns of the paper (eqs 25-30), used by the controller, the screen firmware
and the renderer alike.

A pattern is a grid of regions of lighting on the source (ROG), each region lit by one element
of an ordered sequence of wavelengths. ``sequence`` gives the ordered sequence, ``grid`` the
wavelength of every region, ``rgb_grid``/``grey_grid`` the values a colour or monochrome screen
shows.

Conventions (the paper leaves these open; see docs/patterns.md):
- Delta^L (eq 25) is ``n`` wavelengths evenly spaced from ``lo_nm`` to ``hi_nm`` inclusive.
- The split of eq 27 uses i = ceil(n/2), so for odd n the top half Delta_t has one element more;
  eq 28 then fills the even positions of Delta^E from Delta_t and the odd ones from Delta_b.
- ``reference`` (eq 30) is one element: polychromatic white light. Its wavelength grid reports
  the centre of the range as a nominal value; its RGB is white and its grey level is 1.
- The grey variant (the paper's last paragraph) replaces each wavelength by its rank in Delta^L,
  scaled to 0..1, i.e. (lambda - lo) / (hi - lo); for xy kinds eq 29 averages two such levels.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from cell.hal import PATTERN_KINDS, PatternKind

LINEAR_KINDS: Final = ("linear-x", "linear-xy")
INTERLACED_KINDS: Final = ("interlaced-x", "interlaced-xy")
X_KINDS: Final = ("linear-x", "interlaced-x")
XY_KINDS: Final = ("linear-xy", "interlaced-xy")

# Table 3: region sizes [mm] and, for interlaced kinds, the number of wavelengths that spans the
# 12 mm plate once (12 / size); linear kinds always use 10.
STUDY_ROG_MM: Final = (0.1, 0.2, 0.3, 0.6)
STUDY_PLATE_MM: Final = 12.0
LINEAR_LEVELS: Final = 10


def study_levels(kind: str, rog_mm: float) -> int:
    """Number of wavelengths Table 3 uses for a pattern kind and region size."""
    _check_kind(kind)
    if kind == "reference":
        return 1
    if kind in LINEAR_KINDS:
        return LINEAR_LEVELS
    return round(STUDY_PLATE_MM / rog_mm)


def _check_kind(kind: str) -> None:
    if kind not in PATTERN_KINDS:
        raise ValueError(
            f"unknown pattern kind {kind!r}; expected one of {', '.join(PATTERN_KINDS)}"
        )


def _check_range(n: int, lo_nm: float, hi_nm: float) -> None:
    if int(n) != n or n < 2:
        raise ValueError(f"a pattern sequence needs n >= 2 wavelengths, got {n!r}")
    if not (math.isfinite(lo_nm) and math.isfinite(hi_nm)) or hi_nm < lo_nm:
        raise ValueError(f"wavelength range must satisfy lo <= hi, got {lo_nm}..{hi_nm} nm")


def linear_sequence(n: int, lo_nm: float = 380.0, hi_nm: float = 780.0) -> np.ndarray:
    """Delta^L, eq 25: delta_i = lo + mod(i, n) (hi - lo) / (n - 1)."""
    _check_range(n, lo_nm, hi_nm)
    i = np.arange(n, dtype=np.float64)
    return lo_nm + np.mod(i, n) * (hi_nm - lo_nm) / (n - 1)


def interlaced_sequence(n: int, lo_nm: float = 380.0, hi_nm: float = 780.0) -> np.ndarray:
    """Delta^E, eqs 27-28: the two halves of Delta^L interleaved, top half at even positions."""
    lin = linear_sequence(n, lo_nm, hi_nm)
    split = math.ceil(n / 2)
    top, bottom = lin[:split], lin[split:]
    out = np.empty(n, dtype=np.float64)
    out[0::2] = top
    out[1::2] = bottom
    return out


def sequence(kind: str, n: int, lo_nm: float = 380.0, hi_nm: float = 780.0) -> np.ndarray:
    """The ordered sequence of ``n`` wavelengths [nm] for a pattern kind.

    Delta^L for linear kinds, Delta^E for interlaced kinds; ``reference`` gives Delta^L (its grid
    is uniform whatever the sequence). ``n < 2`` raises ValueError.
    """
    _check_kind(kind)
    if kind in INTERLACED_KINDS:
        return interlaced_sequence(n, lo_nm, hi_nm)
    return linear_sequence(n, lo_nm, hi_nm)


def grid(
    kind: str, n: int, cols: int, rows: int, lo_nm: float = 380.0, hi_nm: float = 780.0
) -> np.ndarray:
    """Wavelength [nm] of ROG(x=col, y=row), shape (rows, cols).

    Eq 26 for x kinds (Delta(x mod n)), eq 29 for xy kinds ((Delta(x mod n) + Delta(y mod n))/2);
    ``reference`` is uniform at the centre of the range.
    """
    seq = sequence(kind, n, lo_nm, hi_nm)
    if cols < 1 or rows < 1:
        raise ValueError(f"grid needs cols, rows >= 1, got {cols} x {rows}")
    if kind == "reference":
        return np.full((rows, cols), 0.5 * (lo_nm + hi_nm))
    x = np.arange(cols) % n
    y = np.arange(rows) % n
    if kind in X_KINDS:
        return np.broadcast_to(seq[x][None, :], (rows, cols)).copy()
    return 0.5 * (seq[x][None, :] + seq[y][:, None])


def grey_grid(
    kind: str, n: int, cols: int, rows: int, lo_nm: float = 380.0, hi_nm: float = 780.0
) -> np.ndarray:
    """The monochrome variant: each region's rank in Delta^L as a grey level in 0..1."""
    if kind == "reference":  # one element (eq 30): any n is fine
        return np.ones((rows, cols))
    g = grid(kind, n, cols, rows, lo_nm, hi_nm)
    span = hi_nm - lo_nm
    return (g - lo_nm) / span if span > 0 else np.ones_like(g)


# ----------------------------------------------------------------------- wavelength to colour

# CIE 1931 2-degree colour-matching functions, the multi-lobe Gaussian fit of Wyman, Sloan and
# Shirley (JCGT 2013, "Simple Analytic Approximations to the CIE XYZ Color Matching Functions").
_XYZ_LOBES: Final = {
    "x": ((1.056, 599.8, 37.9, 31.0), (0.362, 442.0, 16.0, 26.7), (-0.065, 501.1, 20.4, 26.2)),
    "y": ((0.821, 568.8, 46.9, 40.5), (0.286, 530.9, 16.3, 31.1)),
    "z": ((1.217, 437.0, 11.8, 36.0), (0.681, 459.0, 26.0, 13.8)),
}
# XYZ to linear sRGB (D65).
_XYZ_TO_RGB: Final = np.array(
    [
        [3.2404542, -1.5371385, -0.4985314],
        [-0.9692660, 1.8760108, 0.0415560],
        [0.0556434, -0.2040259, 1.0572252],
    ]
)


def _lobe(lam: np.ndarray, amp: float, mu: float, s_lo: float, s_hi: float) -> np.ndarray:
    s = np.where(lam < mu, s_lo, s_hi)
    return amp * np.exp(-0.5 * ((lam - mu) / s) ** 2)


def wavelength_to_xyz(lam_nm: np.ndarray | float) -> np.ndarray:
    """CIE XYZ of unit-power monochromatic light, shape (..., 3)."""
    lam = np.asarray(lam_nm, dtype=np.float64)
    return np.stack([sum(_lobe(lam, *p) for p in _XYZ_LOBES[c]) for c in ("x", "y", "z")], axis=-1)


def _rgb_scale() -> float:
    """Normalisation so that the brightest channel over the visible range reaches 1."""
    lam = np.linspace(380.0, 780.0, 4001)
    rgb = np.clip(wavelength_to_xyz(lam) @ _XYZ_TO_RGB.T, 0.0, None)
    return float(1.0 / rgb.max())


_RGB_SCALE: Final = _rgb_scale()


def wavelength_to_rgb(lam_nm: np.ndarray | float) -> np.ndarray:
    """Linear RGB in 0..1 that a colour screen shows for a wavelength, shape (..., 3).

    Monochromatic light lies outside the sRGB gamut; negative components are clipped (the screen
    cannot emit them) and one common scale maps the brightest channel anywhere to 1, so relative
    brightness between wavelengths is kept (deep violet and far red are dim, as they look).
    """
    rgb = wavelength_to_xyz(lam_nm) @ _XYZ_TO_RGB.T
    return np.clip(rgb * _RGB_SCALE, 0.0, 1.0)


def rgb_grid(
    kind: str, n: int, cols: int, rows: int, lo_nm: float = 380.0, hi_nm: float = 780.0
) -> np.ndarray:
    """Linear RGB (rows, cols, 3) a colour screen shows; ``reference`` is white."""
    if kind == "reference":  # one element (eq 30): any n is fine
        return np.ones((rows, cols, 3))
    return wavelength_to_rgb(grid(kind, n, cols, rows, lo_nm, hi_nm))


def render_pattern(
    kind: PatternKind,
    levels: int,
    cell_px: int,
    width_px: int,
    height_px: int,
    colour: bool,
    shift_px: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """The pattern as a screen of ``width_px`` x ``height_px`` shows it: uint8, (H, W, 3) for
    colour or (H, W) for grey, each region ``cell_px`` square, region (0, 0) at the top-left.

    ``shift_px`` (x, y) translates the grid right and down: screen pixel (u, v) shows region
    (floor((u - x) / cell_px), floor((v - y) / cell_px)), indices taken modulo the sequence as
    eqs 26 and 29 do, so a shifted pattern is the same infinite pattern seen through another
    window.
    """
    if cell_px < 1:
        raise ValueError(f"cell size must be >= 1 px, got {cell_px}")
    sx, sy = shift_px
    if not (0 <= sx < cell_px and 0 <= sy < cell_px):
        raise ValueError(f"pattern shift must be in 0..{cell_px - 1} px, got {shift_px}")
    # Values depend on a region's indices modulo the sequence only (eqs 26, 29): one period
    # of n x n regions holds every value, indexed per screen row and column.
    if kind == "reference":  # one element (eq 30): uniform white
        period, values = 1, np.ones((1, 1, 3) if colour else (1, 1))
    else:
        period = int(levels)
        grid_fn = rgb_grid if colour else grey_grid
        values = grid_fn(kind, period, period, period)
    codes = np.round(values * 255.0).astype(np.uint8)
    cols = ((np.arange(width_px) - sx) // cell_px) % period
    rows = ((np.arange(height_px) - sy) // cell_px) % period
    return np.ascontiguousarray(codes[rows][:, cols])
