"""Defect-footprint supersampling: where pixels overlap a defect, sample the defect at a pitch
in millimetres (``Quality.defect_pitch_mm``), whatever the pixel size.

A pixel's value is the mean of its radiance over the pixel. With this on, the engines compute it
as the flat plate's mean (the preset's n x n sub-samples, no defects) plus the defect's change:

    L_pixel = mean_{n x n}(L_flat) + sum over the strata of (pixel ∩ R) of (L_def - L_flat) a

where R is the bounding rectangle, in image coordinates, of a defect's bounding box on the plate
(its four corners projected: the rectangle holds the box's whole image), each stratum a
sub-rectangle of area a [px^2] shaded at its centre. L_def - L_flat is zero outside the defect
(its relief lies below z = 0 inside its box, so a ray whose plane hit is outside the box sees
the flat plate); a stratum whose plane hit is outside its own defect's box contributes nothing,
so each defect is counted once even where rectangles of neighbours overlap. The strata are at
most ``pitch`` apart on the plate along each axis, and never coarser than the preset's
sub-samples: per axis, ceil(extent_px x max(n, mm_per_px / pitch)) strata.

Consequences: a golden image (no defects) is unchanged; pixels away from every defect are
unchanged; the difference between a defective image and its golden is the second term alone,
sampled at the pitch, i.e. a 0.1 mm crack gets ~2 strata across at 0.05 mm whether the pixel is
1 mm or 0.07 mm wide. The numpy engine uses these functions; the GL shader
(sim/camera/shaders/defect_strata.glsl) repeats them per fragment in float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.camera import plate
from sim.camera.scene import Defects, Scene

# Per-axis strata of one (defect, pixel) overlap at most: a bound against degenerate views,
# far above what any study view needs (a 0.6 mm box at 0.025 mm needs 25).
MAX_STRATA = 256
# ceil(x - EPS): a count that is an integer up to rounding does not flip between float32 (GL)
# and float64 (numpy).
_CEIL_EPS = 1e-3


def box_half_extent_mm(defects: Defects) -> tuple[float, float]:
    """Half sizes (x, y) of one defect's bounding box on the plate: what it changes."""
    if defects.kind == "colour":
        return defects.size_mm / 2, defects.size_mm / 2
    return plate.relief_half_extent_mm(defects)


def project(scene: Scene, pts_mm: NDArray) -> tuple[NDArray, NDArray]:
    """Image coordinates (col, row) [px, origin at the top-left corner] of plate points
    (..., 3), the inverse of :func:`sim.camera.plate.camera_rays`."""
    cam = plate.camera(scene)
    q = np.asarray(pts_mm, dtype=np.float64) - cam.origin_mm
    z = q @ cam.forward
    return (
        cam.width_px / 2 + cam.focal_px * (q @ cam.right) / z,
        cam.height_px / 2 - cam.focal_px * (q @ cam.up) / z,
    )


@dataclass(frozen=True)
class Strata:
    """Sample points of the defect term: pixel (row, col) each adds ``(L_def - L_flat) x area``
    of its stratum centred at image coordinates (u, v) [px], of size (su, sv) [px], belonging
    to the defect at ``centre`` with box half sizes ``half`` [mm]."""

    row: NDArray[np.intp]
    col: NDArray[np.intp]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    su: NDArray[np.float64]
    sv: NDArray[np.float64]
    centre: NDArray[np.float64]  # (N, 2)
    half: tuple[float, float]
    density: NDArray[np.float64]  # strata per square pixel of its overlap (per axis product)

    def __len__(self) -> int:
        return len(self.u)

    @property
    def area(self) -> NDArray[np.float64]:
        return self.su * self.sv


def active(scene: Scene, pitch_mm: float) -> bool:
    return pitch_mm > 0 and scene.defects.kind != "none" and scene.defects.count > 0


def _per_px(mm_per_px: NDArray, n: int, pitch_mm: float) -> NDArray:
    """Strata per pixel along one axis: at most ``pitch_mm`` apart, never fewer than n."""
    return np.maximum(float(n), mm_per_px / pitch_mm)


def _counts(extent_px: NDArray, per_px: NDArray) -> NDArray:
    return np.clip(np.ceil(extent_px * per_px - _CEIL_EPS), 1, MAX_STRATA).astype(np.intp)


def mm_per_px(scene: Scene, col: NDArray, row: NDArray) -> tuple[NDArray, NDArray]:
    """The plate's extent [mm] of one pixel along x and y at image coordinates (col, row)."""
    cam = plate.camera(scene)
    u = np.asarray(col, dtype=np.float64) - cam.width_px / 2
    v = cam.height_px / 2 - np.asarray(row, dtype=np.float64)
    d = cam.forward + (u[..., None] * cam.right + v[..., None] * cam.up) / cam.focal_px
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return plate.footprint_mm(scene, d, 1)


def strata(scene: Scene, supersample: int, pitch_mm: float) -> Strata:
    """Every stratum of every (defect, pixel) overlap of ``scene``."""
    d = scene.defects
    cam = plate.camera(scene)
    w, h = cam.width_px, cam.height_px
    hx, hy = box_half_extent_mm(d)
    empty = np.zeros(0)
    none = Strata(empty.astype(np.intp), empty.astype(np.intp), empty, empty, empty, empty,
                  np.zeros((0, 2)), (hx, hy), empty)  # fmt: skip
    if not active(scene, pitch_mm) or w == 0 or h == 0:
        return none
    centres = d.centres_mm(scene.plate_mm)
    corners = np.array([[-hx, -hy], [hx, -hy], [-hx, hy], [hx, hy]])
    pts = np.zeros((len(centres), 4, 3))
    pts[..., :2] = centres[:, None, :] + corners[None]
    cu, cv = project(scene, pts)
    u0, u1 = cu.min(axis=1), cu.max(axis=1)
    v0, v1 = cv.min(axis=1), cv.max(axis=1)
    # (defect, pixel) overlaps
    parts: tuple[list[NDArray], ...] = ([], [], [], [], [], [], [])
    rows_, cols_, a0, a1, b0, b1, owner = parts
    for k in range(len(centres)):
        c_lo, c_hi = max(0, math.floor(u0[k])), min(w, math.ceil(u1[k]))
        r_lo, r_hi = max(0, math.floor(v0[k])), min(h, math.ceil(v1[k]))
        if c_lo >= c_hi or r_lo >= r_hi:
            continue
        cc, rr = np.meshgrid(np.arange(c_lo, c_hi), np.arange(r_lo, r_hi))
        cc, rr = cc.ravel(), rr.ravel()
        ua, ub = np.maximum(cc, u0[k]), np.minimum(cc + 1, u1[k])
        va, vb = np.maximum(rr, v0[k]), np.minimum(rr + 1, v1[k])
        keep = (ub > ua) & (vb > va)
        for lst, arr in zip((rows_, cols_, a0, a1, b0, b1), (rr, cc, ua, ub, va, vb), strict=True):
            lst.append(arr[keep])
        owner.append(np.full(int(keep.sum()), k))
    if not owner:
        return none
    row, col = np.concatenate(rows_), np.concatenate(cols_)
    ua, ub, va, vb = (np.concatenate(x) for x in (a0, a1, b0, b1))
    own = np.concatenate(owner)
    mx, my = mm_per_px(scene, (ua + ub) / 2, (va + vb) / 2)
    px_u, px_v = _per_px(mx, supersample, pitch_mm), _per_px(my, supersample, pitch_mm)
    nu, nv = _counts(ub - ua, px_u), _counts(vb - va, px_v)
    # expand each overlap into nu x nv strata (i fastest)
    per = nu * nv
    rep = np.repeat(np.arange(len(per)), per)
    start = np.cumsum(per) - per
    local = np.arange(int(per.sum())) - start[rep]
    i, j = local % nu[rep], local // nu[rep]
    su, sv = (ub - ua) / nu, (vb - va) / nv
    return Strata(
        row[rep],
        col[rep],
        ua[rep] + (i + 0.5) * su[rep],
        va[rep] + (j + 0.5) * sv[rep],
        su[rep],
        sv[rep],
        centres[own[rep]],
        (hx, hy),
        (px_u * px_v)[rep],
    )


def lobe_count(lobe_samples: int, supersample: int, density: NDArray) -> NDArray[np.intp]:
    """Lobe (and diffuse) samples of each screen stratum: the preset's ``lobe_samples`` x
    ``supersample``^2 per pixel spread over the strata a whole pixel would hold at this
    ``density`` (strata per px^2), at least 1 and at most ``lobe_samples``. So the defect term
    costs about what the pixel's own sub-samples do however fine the pitch, and every overlap
    of a neighbourhood takes the same count: the shader's SIMD lanes then run loops of one
    length (a per-overlap count made slivers take 16x more samples than their neighbours).
    Each stratum keeps the look-up boxes of ``lobe_samples`` samples, so fewer samples change
    its noise, not its expectation."""
    budget = float(lobe_samples * supersample * supersample)
    per = np.ceil(budget / np.maximum(np.asarray(density, dtype=np.float64), 1.0) - _CEIL_EPS)
    return np.clip(per, 1, lobe_samples).astype(np.intp)


def directions(scene: Scene, u: NDArray, v: NDArray) -> NDArray:
    """Unit camera rays (N, 3) through image coordinates (col, row) [px]."""
    cam = plate.camera(scene)
    a = (np.asarray(u) - cam.width_px / 2) / cam.focal_px
    b = (cam.height_px / 2 - np.asarray(v)) / cam.focal_px
    d = cam.forward + a[:, None] * cam.right + b[:, None] * cam.up
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def in_own_box(s: Strata, hits_mm: NDArray) -> NDArray:
    """Whether each stratum's plane hit lies in its own defect's box."""
    e = np.abs(hits_mm[:, :2] - s.centre)
    return (e[:, 0] <= s.half[0]) & (e[:, 1] <= s.half[1])
