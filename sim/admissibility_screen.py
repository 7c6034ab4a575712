"""A face's admissibility under a pattern screen seen in reflection (issue 16), the extended
source's counterpart of :mod:`sim.admissibility` (same footprints, pixels, band and metric).

The screen shows phase-shifted sinusoidal fringes, the deflectometry pattern: along its x and
along its y, ``phases`` shifts each, so a pose takes ``2 x phases`` exposures, each compared on
its own; a defect pixel counts as changed where some exposure moves it by the band. The period
is ``period_mm`` on the screen (default half its longer side: large in angle, as a pattern seen
in reflection needs to keep its contrast under the lobe).

The radiance is :mod:`sim.screen_reflection`'s split sum, evaluated for these fringes in closed
form: specular = A(N.V) x share x the fringe under the lobe, where the lobe is the Gaussian of
covariance (m^2 / 2) J J^T about the mirror hit (:func:`sim.screen_reflection.lobe_footprint`),
``share`` its mass inside the screen (per axis, erf), and a Gaussian of variance s^2 along the
fringe's axis turns 1/2 + 1/2 cos(2 pi x / P + phi) into 1/2 + 1/2 exp(-2 pi^2 s^2 / P^2)
cos(2 pi x / P + phi) exactly; diffuse = (1 - s) albedo / pi x the screen's form factor
(Lambert's polygon formula) x its mean, 1/2. For a defect's sample the mirror hit is traced
with the sample's normal and the lobe's covariance is the flat face's (the lobe's size changes
slowly with the normal; its place is what moves). Against the fast method on the same fringes
(tests/test_admissibility_screen.py): typically within 2 % of a white screen's reflection, up
to ~8 % where the lobe straddles the screen's edge (share x fringe is not the fringe truncated
by the edge).

Exposure: fixed a priori per layout, so that the flat mirror reflection of a white screen
(A(1) x radiance) is at ``mirror_fs`` (0.9) of full scale: the brightest fringe of a face that
mirrors the screen's middle then stays just below saturation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from sim import screen_reflection as sr
from sim.admissibility import (
    CHUNK,
    KINDS,
    MAX_DN,
    Kind,
    Physics,
    Result,
    camera_geometry,
    footprints,
)


@dataclass(frozen=True)
class Screen:
    """The screen's pose (screen -> part frame, mm; it emits along its z) and size."""

    pose: NDArray
    size_mm: tuple[float, float]
    period_mm: float | None = None
    phases: int = 4
    mirror_fs: float = 0.9
    brackets: tuple[float, ...] = (1.0, 8.0)
    source: sr.ScreenSource = field(init=False, repr=False)

    def __post_init__(self) -> None:
        src = sr.ScreenSource(np.asarray(self.pose, float), self.size_mm, np.ones((2, 2, 3)))
        object.__setattr__(self, "source", src)

    @property
    def period(self) -> float:
        return self.period_mm if self.period_mm is not None else max(self.size_mm) / 2

    @property
    def exposures(self) -> int:
        return 2 * self.phases * len(self.brackets)


def _share(xy: NDArray, cov: NDArray, size: tuple[float, float]) -> NDArray:
    """The lobe's mass inside the screen rectangle (per axis, its marginal Gaussians)."""
    out = np.ones(xy.shape[:-1])
    for a in (0, 1):
        s = np.sqrt(np.maximum(cov[..., a, a], 1e-12)) * math.sqrt(2.0)
        half = size[a] / 2
        out = out * 0.5 * (erf((half - xy[..., a]) / s) - erf((-half - xy[..., a]) / s))
    return out


def _vector_irradiance(p: NDArray, src: sr.ScreenSource) -> NDArray:
    """(N, 3) g with the screen's form factor at p for a normal n equal to max(n . g, 0):
    Lambert's polygon formula (1/2 sum over edges of the edge's angle x its plane's unit
    normal), as sr._form_factor_cells evaluates it for one cell, kept as the vector so that
    every normal of a defect's footprint costs one dot product."""
    w, h = src.size_mm
    ex, ey, ez = src.axes
    corners = [src.centre + sx * w / 2 * ex + sy * h / 2 * ey
               for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1))]  # fmt: skip
    d = [c - p for c in corners]
    d = [v / np.linalg.norm(v, axis=-1, keepdims=True) for v in d]
    g = np.zeros_like(p)
    for a, b in zip(d, d[1:] + d[:1], strict=True):
        cr = np.cross(a, b)
        sn = np.linalg.norm(cr, axis=-1, keepdims=True)
        ang = np.arctan2(sn, np.sum(a * b, -1, keepdims=True))
        g += 0.5 * ang * cr / np.maximum(sn, 1e-300)
    infront = (np.sum((p - src.centre) * ez, -1) > 0)[:, None]
    return np.where(infront, g, 0.0)


def _radiance(
    ph: Physics,
    scr: Screen,
    p: NDArray,  # (N, 3)
    nrm: NDArray,  # (N, K, 3)
    view: NDArray,  # (N, 3)
    cov: NDArray,  # (N, 2, 2) the flat face's lobe
    albedo: float | NDArray,
) -> NDArray:
    """(N, K, E) radiance x exposure [full scale] of each sample under each exposure."""
    m = ph.material
    src = scr.source
    pp = np.broadcast_to(p[:, None], nrm.shape)
    vv = np.broadcast_to(view[:, None], nrm.shape)
    uv, _, _ = sr.mirror_hit(pp, nrm, vv, src)  # uv of the hit even outside the rectangle
    r = sr.mirror_dirs(nrm, vv)
    ez = src.axes[2]
    den = np.sum(r * ez, -1)
    front = (den < -1e-12) & (np.sum((src.centre - pp) * ez, -1) < 0)
    w, h = src.size_mm
    xy = np.stack([(uv[..., 0] - 0.5) * w, (0.5 - uv[..., 1]) * h], -1)
    covk = np.broadcast_to(cov[:, None], (*nrm.shape[:2], 2, 2))
    nv = np.sum(nrm * vv, -1)
    a = sr.table_lookup(sr.brdf_table(m, ph.g), np.clip(nv, 0, 1))
    gain = scr.mirror_fs / float(sr.table_lookup(sr.brdf_table(m, ph.g), np.array([1.0]))[0])
    spec = np.where(front & (nv > 0), a * _share(xy, covk, src.size_mm), 0.0) * gain
    ff = np.maximum(np.einsum("nkj,nj->nk", nrm, _vector_irradiance(p, src)), 0.0)
    diff = np.where(nv > 0, (1 - m.s) * np.asarray(albedo) / math.pi * ff * 0.5, 0.0) * gain
    period = scr.period
    out = []
    for axis in (0, 1):
        contrast = np.exp(-2 * math.pi**2 * covk[..., axis, axis] / period**2)
        for j in range(scr.phases):
            phase = 2 * math.pi * j / scr.phases
            fringe = 0.5 + 0.5 * contrast * np.cos(2 * math.pi * xy[..., axis] / period + phase)
            out.append(spec * fringe + diff)
    return np.stack(out, axis=-1)


def evaluate(
    physics: Physics,
    screen: Screen,
    centroid: NDArray,
    normal: NDArray,
    camera_to_part: NDArray,
    focal_px: float,
) -> Result:
    """Admissibility of N (face, view) pairs under the screen (sim.admissibility.Result)."""
    n_pairs = len(centroid)
    fps = footprints(physics.size_mm, physics.pitch_mm, crack_orientations=2)
    kinds = [k for k in KINDS if k in physics.kinds]
    succ: dict[str, NDArray] = {k: np.full(n_pairs, np.nan) for k in kinds}
    golden = np.zeros(n_pairs)
    for s in range(0, n_pairs, CHUNK // 4):
        sl = slice(s, min(s + CHUNK // 4, n_pairs))
        got, gold = _chunk(physics, screen, fps, kinds, centroid[sl], normal[sl],
                           camera_to_part[sl], focal_px)  # fmt: skip
        for k in kinds:
            succ[k][sl] = got[k]
        golden[sl] = gold
    stack = np.nan_to_num(np.stack([succ[k] for k in kinds]), nan=0.0)
    combined = stack.min(axis=0) if physics.aggregate == "min" else stack.mean(axis=0)
    return Result(succ, combined, combined >= physics.chi, golden)


def _chunk(
    ph: Physics,
    scr: Screen,
    fps: dict[Kind, list],
    kinds: list[Kind],
    c: NDArray,
    n: NDArray,
    cam_pose: NDArray,
    focal_px: float,
) -> tuple[dict[str, NDArray], NDArray]:
    m = ph.material
    view = cam_pose[:, :3, 3] - c
    view /= np.linalg.norm(view, axis=-1, keepdims=True)
    _, _, cov, _, _ = sr.lobe_footprint(c, n, view, scr.source, m.m)
    r0 = _radiance(ph, scr, c, n[:, None], view, cov, m.albedo)[:, 0]  # (N, E)
    golden = r0.max(axis=-1) * MAX_DN  # at the first bracket
    t1, t2, jac, det, scale = camera_geometry(c, n, cam_pose, focal_px)
    thr = (ph.band_dn - 0.5) / MAX_DN
    out: dict[str, NDArray] = {}
    alive = np.ones(len(c), bool)
    total = np.zeros(len(c))
    for j, kind in enumerate(kinds):
        i = np.flatnonzero(alive)
        got = np.full(len(c), np.nan)
        if len(i):
            rates = []
            for fp in fps[kind]:
                if kind == "colour":  # the normal stays: one sample holds the whole spot
                    r = _radiance(ph, scr, c[i], n[i, None], view[i], cov[i], m.defect_albedo)
                    r = np.broadcast_to(r, (len(i), len(fp.offsets), r.shape[-1]))
                else:
                    fn = fp.normals
                    nl = (fn[None, :, 0:1] * t1[i, None] + fn[None, :, 1:2] * t2[i, None]
                          + fn[None, :, 2:3] * n[i, None])  # fmt: skip
                    r = _radiance(ph, scr, c[i], nl, view[i], cov[i], m.albedo)  # (N, K, E)
                dr = (r - r0[i, None, :]) * (fp.sample_mm2 * det[i, None, None])
                d_px = _pixels_e(jac[i], fp.offsets, dr)  # (N, P, E)
                px_any = np.zeros(d_px.shape[:2], bool)
                for b in scr.brackets:  # each bracket its own exposure
                    base = b * r0[i, None, :]
                    step = np.clip(base + b * d_px, 0, 1) - np.clip(base, 0, 1)
                    px_any |= (np.abs(step) >= thr).any(axis=-1)
                changed = px_any.sum(axis=1)
                rates.append(np.clip(changed / (fp.area_mm2 * scale[i] ** 2), 0.0, 1.0))
            got[i] = np.mean(rates, axis=0)
        out[kind] = got
        total += np.nan_to_num(got, nan=0.0)
        if not ph.prune:
            continue
        if ph.aggregate == "min":
            alive &= np.nan_to_num(got, nan=0.0) >= ph.chi
        else:
            alive &= (total + (len(kinds) - j - 1)) / len(kinds) >= ph.chi
    return out, golden


def _pixels_e(jac: NDArray, offsets: NDArray, weight: NDArray) -> NDArray:
    """sim.admissibility._pixels for E exposures at once: (N, K, E) -> (N, P, E)."""
    uv = np.einsum("nij,kj->nki", jac, offsets) + 0.37
    pix = np.floor(uv).astype(np.int64)
    pix -= pix.min(axis=1, keepdims=True)
    w = int(min(pix.max() + 1, 40))
    pix = np.minimum(pix, w - 1)
    n, _, e = weight.shape
    flat = (np.arange(n)[:, None] * w + pix[..., 0]) * w + pix[..., 1]  # (N, K)
    idx = (flat[..., None] * e + np.arange(e)).ravel()
    out = np.bincount(idx, weight.reshape(-1), n * w * w * e)
    return out.reshape(n, w * w, e)
