"""A rectangular emissive pattern screen seen in reflection by a Cook-Torrance surface.

The physics of an LCD pattern screen as a light source (issue 16): what a surface point sends
towards the viewer when the only light is the screen. One module, plain numpy, float64, vectorised
over points; the GL renderer (sim/camera/shaders/mesh_screen.glsl) is a float32 port of
:func:`prefiltered_radiance`, and the planner evaluates layouts with the same functions.

Conventions
- :class:`ScreenSource` has a pose (4 x 4, screen frame -> part frame, mm). The screen frame has
  its origin at the screen's centre, x to the right and y up as a viewer in front of it sees the
  image, and z out of the emitting face (the screen emits only into z > 0: one-sided, as an LCD).
  Image column 0 is at x = -w/2, row 0 (the top) at y = +h/2: ``u = x / w + 1/2``,
  ``v = 1/2 - y / h``, and texel (row, col) = (floor(v H), floor(u W)).
- A pixel of value ``c`` (linear RGB) emits radiance ``radiance x c`` (uniform in direction).
- ``view_dirs`` are unit vectors from each point towards the viewer (V of :mod:`sim.optics`).
- Radiance out = s-weighted specular lobe + (1 - s) albedo / pi x irradiance from the screen; the
  BRDF is :func:`sim.optics.cook_torrance` (Beckmann D, exact Fresnel, V-cavity or Smith G).
  Nothing occludes the screen here (local physics); the mesh renderers decide occlusion.

Two evaluations
- :func:`reflected_radiance`, the reference: the specular lobe importance-sampled (microfacet
  normals ~ D cos, Hammersley points with a per-point Cranley-Patterson rotation), each direction
  looked up at the texel it hits; the diffuse term by area sampling of the screen (cos cos / r^2).
  Converges to the integral; no approximation besides Monte-Carlo noise.
- :func:`prefiltered_radiance`, the fast method (split sum):
  specular = A(N.V) x mean. A is the lobe's directional albedo E[s F G (V.H)/((N.V)(N.H))]
  tabled over N.V for the material (:func:`brdf_table`). The lobe is Gaussian in slope space
  (exact for Beckmann: D cos dw_h = exp(-|slope|^2/m^2)/(pi m^2) d^2slope); the mirrored ray's
  hit on the screen and its Jacobian with respect to the slope (central differences) map it to an
  anisotropic Gaussian on the screen, covariance (m^2 / 2) J J^T. ``mean`` is the screen's
  radiance under that Gaussian, dark beyond the screen's edges, so it already holds the share
  of the lobe that falls on the screen: up to ``taps`` look-ups of a stack of Gaussian blurs
  of the image padded with darkness (:class:`ScreenMips`), spread along the major axis with
  Gaussian weights, each tap a microfacet slope traced to the screen exactly and blurred as the
  minor axis (:func:`traced_lookup`). Diffuse: the screen cut into ``grid`` x ``grid`` cells,
  each cell's exact form factor (Lambert's polygon formula, as a vector irradiance linear in the
  normal: :func:`cell_vectors`) times its mean radiance.

Where the fast method departs from the reference (tests/test_screen_reflection.py measures it,
m = 0.1, screen 300 x 200 mm at 80-200 mm, 4096 reference samples)
- The BRDF factor is taken out of the integral at the mirror direction (split sum), and the lobe
  is linearised (a Gaussian on the screen); both are exact for m -> 0. A uniform screen: 0.1-0.6 %
  relative RMSE; stripes of 20-60 mm and a 50 mm checker, head-on, at 45 deg and grazing, over the
  screen's edges, metal and dielectric: 0.6-1.7 % relative RMSE, at most 2.1 % of a white
  screen's reflection at any point (part of it the reference's own noise; 400 points each).
- The blur stack blends Gaussians half an octave apart (variance-matched): a sinusoid's
  contrast within ~0.02 of the Gaussian's (of 1).
- Where the lobe is more than ~2.5 times longer than wide, ``taps`` run out and the minor axis is
  blurred more than the lobe is (grazing views of the screen).
- A mirrored ray that does not reach the screen's plane (moving away from it) gives no specular
  light, although a lobe's edge may still reach the screen (a thin band near the plane). Where
  the mirrored ray passes far outside the screen the lobe's tail on the screen is still
  overestimated: on a 12 mm sphere under a 300 x 200 mm screen 150 mm away, 1-2 % of a white
  screen's reflection where the reference has 0-0.4 % (the sphere's whole image: 1.7 %).
- Diffuse: a cell's form factor is exact, its radiance is the cell mean (the pattern inside a
  cell is not weighted by cos/r^2); cells reaching below a point's horizon are clamped, not
  clipped (0.5-1.4 % of the diffuse term in the tests).
- The stack's base is the padded image box-resampled to at most ``STACK_MAX_PX`` (256) texels a
  side (the screen itself 128): screen detail finer than ~2 base texels (about 5 mm on a 300 mm
  screen) is lost, which matters only where the lobe's footprint is that small (the screen
  within ~30 mm at m = 0.1).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim import optics
from sim.screen_blur import (
    MAX_TAPS,
    STACK_MAX_PX,
    STACK_RATIO,
    STACK_SIGMA0,
    TAP_GAP,
    ScreenMips,
    _box_resample,
    _eig2,
    filtered_lookup,
    tap_layout,
    tap_weights,
)

__all__ = [
    "BRDF_TABLE_BINS",
    "DIFFUSE_GRID",
    "MAX_TAPS",
    "STACK_MAX_PX",
    "STACK_RATIO",
    "STACK_SIGMA0",
    "TAP_GAP",
    "ScreenMips",
    "ScreenSource",
    "brdf_table",
    "cell_vectors",
    "filtered_lookup",
    "grid_means",
    "hammersley",
    "lobe_footprint",
    "mirror_dirs",
    "mirror_hit",
    "prefiltered_radiance",
    "reflected_radiance",
    "table_lookup",
    "tangent_frame",
    "tap_layout",
    "tap_weights",
    "traced_lookup",
]

GKind = Literal["v-cavity", "smith"]
BRDF_TABLE_BINS = 64
DIFFUSE_GRID = 4
_JACOBIAN_STEP = 0.5  # finite-difference step in slope, as a fraction of m (a secant over the lobe)


class MaterialLike(Protocol):
    """What the physics needs of a material (sim.camera.scene.Material fits)."""

    @property
    def n(self) -> float: ...
    @property
    def k(self) -> float: ...
    @property
    def m(self) -> float: ...
    @property
    def s(self) -> float: ...
    @property
    def albedo(self) -> float: ...


# ---------------------------------------------------------------------------------- the screen


@dataclass(frozen=True, eq=False)
class ScreenSource:
    """An emissive rectangle: ``pose`` screen -> part frame (mm), ``size_mm`` (w, h), ``image``
    (H, W, 3) linear values (row 0 at the top), ``radiance`` of a pixel of value 1 (the screen's
    brightness folded in). ``image_key`` names the image when the caller knows it (the screen's
    display state), else a hash of the pixels is its identity."""

    pose: NDArray
    size_mm: tuple[float, float]
    image: NDArray
    radiance: float = 1.0
    image_key: str | None = None

    def __post_init__(self) -> None:
        pose = np.array(self.pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"screen pose: a finite 4x4 matrix expected, got {pose.shape}")
        r = pose[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError("screen pose: the rotation part is not a proper rotation")
        pose.setflags(write=False)
        img = np.asarray(self.image, dtype=np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        if img.ndim != 3 or img.shape[2] != 3 or not np.all(np.isfinite(img)):
            raise ValueError(f"screen image must be finite (H, W, 3), got {img.shape}")
        img = np.ascontiguousarray(np.clip(img, 0, None))
        img.setflags(write=False)
        w, h = (float(v) for v in self.size_mm)
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise ValueError(f"screen size_mm must be two positive numbers, got {self.size_mm}")
        if not (self.radiance >= 0 and math.isfinite(self.radiance)):
            raise ValueError(f"screen radiance must be finite and >= 0, got {self.radiance}")
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "image", img)
        object.__setattr__(self, "size_mm", (w, h))

    @property
    def centre(self) -> NDArray:
        return self.pose[:3, 3]

    @property
    def axes(self) -> tuple[NDArray, NDArray, NDArray]:
        """x (image right), y (image up), z (the emitting side) in the part frame."""
        return self.pose[:3, 0], self.pose[:3, 1], self.pose[:3, 2]

    def image_hash(self) -> str:
        if self.image_key is not None:
            return self.image_key
        cached = self.__dict__.get("_image_hash")
        if cached is None:
            cached = hashlib.sha256(self.image.tobytes()).hexdigest()[:16]
            object.__setattr__(self, "_image_hash", cached)
        return cached

    def mips(self) -> ScreenMips:
        """The image's blur stack (:class:`ScreenMips`), built once per screen object."""
        cached = self.__dict__.get("_mips")
        if cached is None:
            cached = ScreenMips(self.image)
            object.__setattr__(self, "_mips", cached)
        return cached

    def texel(self, uv: NDArray) -> NDArray:
        """Radiance (..., 3) of the texel at uv (0 outside [0, 1)^2): the LCD's sharp pixels."""
        h, w = self.image.shape[:2]
        u, v = uv[..., 0], uv[..., 1]
        inside = (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        c = np.clip(np.floor(u * w), 0, w - 1).astype(np.intp)
        r = np.clip(np.floor(v * h), 0, h - 1).astype(np.intp)
        return np.where(inside[..., None], self.image[r, c] * self.radiance, 0.0)


def _dot(a: NDArray, b: NDArray) -> NDArray:
    return np.sum(a * b, axis=-1)


def _unit(a: NDArray) -> NDArray:
    return a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)


def _ray_screen(p: NDArray, d: NDArray, screen: ScreenSource) -> tuple[NDArray, NDArray, NDArray]:
    """Screen-plane coordinates (..., 2) in mm, distance t, and whether the ray p + t d (t > 0)
    meets the emitting side of the screen's plane (inside the rectangle or not)."""
    ex, ey, ez = screen.axes
    den = _dot(d, ez)
    num = _dot(screen.centre - p, ez)  # < 0 when p is in front of the screen
    front = (den < -1e-12) & (num < 0)
    t = np.where(front, num / np.where(front, den, -1.0), 0.0)
    x = p + t[..., None] * d - screen.centre
    return np.stack([_dot(x, ex), _dot(x, ey)], axis=-1), t, front


def _xy_to_uv(xy: NDArray, screen: ScreenSource) -> NDArray:
    w, h = screen.size_mm
    return np.stack([xy[..., 0] / w + 0.5, 0.5 - xy[..., 1] / h], axis=-1)


def mirror_dirs(normals: NDArray, view_dirs: NDArray) -> NDArray:
    """The mirror reflection R = 2 (N.V) N - V of the view directions."""
    return 2 * _dot(normals, view_dirs)[..., None] * normals - view_dirs


def mirror_hit(
    points: ArrayLike, normals: ArrayLike, view_dirs: ArrayLike, screen: ScreenSource
) -> tuple[NDArray, NDArray, NDArray]:
    """Where the mirrored view ray meets the screen: uv (..., 2) (see the module's conventions),
    the distance along the ray [mm], and ``valid`` (the point sees its own front side, N.V > 0,
    and the ray reaches the emitting face inside the rectangle)."""
    p, n, v = (np.asarray(a, dtype=np.float64) for a in (points, normals, view_dirs))
    r = mirror_dirs(n, v)
    xy, t, front = _ray_screen(p, r, screen)
    uv = _xy_to_uv(xy, screen)
    inside = (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
    return uv, t, front & inside & (_dot(n, v) > 0)


# ------------------------------------------------------------------------------- the reference


def hammersley(count: int) -> NDArray:
    """(count, 2) low-discrepancy points: (i + 0.5) / count and the base-2 radical inverse."""
    i = np.arange(count, dtype=np.uint64)
    rev = np.zeros(count, dtype=np.float64)
    bit, frac = i.copy(), 0.5
    while bit.any():
        rev += (bit & 1).astype(np.float64) * frac
        bit >>= np.uint64(1)
        frac /= 2
    return np.stack([(np.arange(count) + 0.5) / count, rev], axis=-1)


def tangent_frame(nrm: NDArray) -> tuple[NDArray, NDArray]:
    """Two unit tangents completing unit normals (..., 3) to orthonormal frames (Duff et al.)."""
    sign = np.where(nrm[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + nrm[..., 2])
    b = nrm[..., 0] * nrm[..., 1] * a
    t1 = np.stack([1 + sign * nrm[..., 0] ** 2 * a, sign * b, -sign * nrm[..., 0]], axis=-1)
    t2 = np.stack([b, sign + nrm[..., 1] ** 2 * a, -nrm[..., 1]], axis=-1)
    return t1, t2


def _albedo(material: MaterialLike, albedo: ArrayLike | None, shape: tuple[int, ...]) -> NDArray:
    a = material.albedo if albedo is None else albedo
    return np.broadcast_to(np.asarray(a, dtype=np.float64), shape)


def _lobe_weights(
    nrm: NDArray, v: NDArray, hl: NDArray, material: MaterialLike, g: GKind
) -> tuple[NDArray, NDArray]:
    """Directions L (N, K, 3) reflected about microfacet normals hl (N, K, 3, local frame) and
    their weights s F G (V.H) / ((N.V)(N.H)) (the BRDF x cos / pdf of sampling h ~ D cos)."""
    t1, t2 = tangent_frame(nrm)
    basis = np.stack([t1, t2, nrm], axis=-2)  # (N, 3, 3), rows are the frame's axes
    hw = np.einsum("nkj,nji->nki", hl, basis)
    vh = np.einsum("nki,ni->nk", hw, v)
    to_l = 2 * vh[..., None] * hw - v[:, None, :]
    nl = np.einsum("nki,ni->nk", to_l, nrm)
    nh = hl[..., 2]
    nv = np.broadcast_to(_dot(nrm, v)[:, None], nl.shape)
    fres = optics.fresnel_conductor(vh, material.n, material.k)
    smith = g == "smith"
    gg = optics.g_smith(nv, nl, material.m) if smith else optics.g_vcavity(nh, nv, nl, vh)
    wgt = material.s * fres * gg * np.maximum(vh, 0) / (np.maximum(nv, optics.COS_FLOOR) * nh)
    ok = (nl > 0) & (nv > 0) & (vh > 0)
    return to_l, np.where(ok, wgt, 0.0)


def reflected_radiance(
    points: ArrayLike,
    normals: ArrayLike,
    view_dirs: ArrayLike,
    screen: ScreenSource,
    material: MaterialLike,
    samples: int = 256,
    *,
    albedo: ArrayLike | None = None,
    g: GKind = "v-cavity",
    seed: int = 0,
    diffuse_samples: int | None = None,
    chunk: int = 4096,
) -> NDArray:
    """Reference radiance (N, 3) towards the viewer, for points (N, 3) with unit normals and
    unit view directions: ``samples`` lobe samples and ``diffuse_samples`` (default: as many)
    points on the screen per point. ``albedo`` overrides the material's (per point: colour
    defects). Zero where N.V <= 0."""
    p, n, v = (np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in (points, normals, view_dirs))
    alb = _albedo(material, albedo, (len(p),)).reshape(-1)
    kd = samples if diffuse_samples is None else diffuse_samples
    if samples < 1 or kd < 1:
        raise ValueError("samples and diffuse_samples must be >= 1")
    hs, hd = hammersley(samples), hammersley(kd)
    out = np.zeros((len(p), 3))
    rng = np.random.default_rng(seed)
    shifts = rng.random((len(p), 2, 2))
    step = max(1, chunk * 64 // max(samples, kd))
    for a in range(0, len(p), step):
        sl = slice(a, a + step)
        out[sl] = _reference_chunk(
            p[sl], n[sl], v[sl], alb[sl], shifts[sl], hs, hd, screen, material, g
        )
    return out


def _reference_chunk(p, n, v, alb, shift, hs, hd, screen, material, g) -> NDArray:
    u = (hs[None, :, :] + shift[:, None, 0, :]) % 1.0
    hl = optics.sample_beckmann(u[..., 0], u[..., 1], material.m)
    to_l, wgt = _lobe_weights(n, v, hl, material, g)
    pk = np.broadcast_to(p[:, None, :], to_l.shape)
    xy, _, front = _ray_screen(pk, to_l, screen)
    le = np.where(front[..., None], screen.texel(_xy_to_uv(xy, screen)), 0.0)
    spec = (wgt[..., None] * le).mean(axis=1)
    # Diffuse: uniform points on the screen; E = sum L cos_p cos_s / r^2 x area / K.
    w, h = screen.size_mm
    ud = (hd[None, :, :] + shift[:, None, 1, :]) % 1.0
    ex, ey, ez = screen.axes
    q = (
        screen.centre
        + ((ud[..., 0] - 0.5) * w)[..., None] * ex
        + ((0.5 - ud[..., 1]) * h)[..., None] * ey
    )
    d = q - p[:, None, :]
    r2 = np.maximum(_dot(d, d), 1e-300)
    dn = d / np.sqrt(r2)[..., None]
    cos_p = np.maximum(np.einsum("nki,ni->nk", dn, n), 0)
    cos_s = np.maximum(-_dot(dn, ez), 0)
    le_d = screen.texel(ud)
    irr = (le_d * (cos_p * cos_s / r2)[..., None]).mean(axis=1) * (w * h)
    diff = ((1 - material.s) * alb / math.pi)[:, None] * irr
    ok = (_dot(n, v) > 0)[:, None]
    return np.where(ok, spec + diff, 0.0)


# ------------------------------------------------------------------------- the fast method


@lru_cache(maxsize=16)
def _brdf_table_cached(n: float, k: float, m: float, s: float, g: str, bins: int) -> NDArray:
    mu = (np.arange(bins) + 0.5) / bins
    h = hammersley(2048)
    hl = optics.sample_beckmann(h[:, 0], h[:, 1], m)
    sin = np.sqrt(1 - mu * mu)
    v = np.stack([sin, np.zeros_like(mu), mu], axis=-1)  # views in the x-z plane
    nrm = np.broadcast_to(np.array([0.0, 0.0, 1.0]), v.shape)
    mat = _Mat(n, k, m, s, 0.0)
    hlk = np.broadcast_to(hl, (bins, *hl.shape))
    _, wgt = _lobe_weights(np.ascontiguousarray(nrm), v, hlk, mat, g)  # type: ignore[arg-type]
    table = wgt.mean(axis=1)
    table.setflags(write=False)
    return table


@dataclass(frozen=True)
class _Mat:
    n: float
    k: float
    m: float
    s: float
    albedo: float


def brdf_table(material: MaterialLike, g: GKind = "v-cavity", bins: int = BRDF_TABLE_BINS):
    """The specular lobe's directional albedo A(N.V) = E[s F G (V.H)/((N.V)(N.H))] (the share of
    a uniform white sky it reflects), at N.V = (i + 0.5) / bins; linear interpolation between."""
    return _brdf_table_cached(
        float(material.n), float(material.k), float(material.m), float(material.s), g, bins
    )


def table_lookup(table: NDArray, mu: NDArray) -> NDArray:
    """Linear interpolation of a :func:`brdf_table` at N.V = mu (clamped to its bin centres)."""
    bins = len(table)
    x = np.clip(mu * bins - 0.5, 0, bins - 1)
    i0 = np.minimum(np.floor(x).astype(np.intp), bins - 2) if bins > 1 else np.zeros_like(x, int)
    f = x - i0
    return table[i0] * (1 - f) + table[np.minimum(i0 + 1, bins - 1)] * f


def grid_means(image: NDArray, grid: int = DIFFUSE_GRID) -> NDArray:
    """(grid, grid, 3) mean of the image over a grid x grid split (row 0 at the top)."""
    return _box_resample(np.asarray(image, dtype=np.float64), grid, grid)


def lobe_footprint(
    points: NDArray, normals: NDArray, view_dirs: NDArray, screen: ScreenSource, m: float
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """The specular lobe on the screen, linearised at the mirror direction: the mirror hit
    (..., 2) [mm, screen x-y], the hit's Jacobian (..., 2, 2) with respect to the microfacet
    slope along the :func:`tangent_frame` tangents [mm per unit slope] (central differences of
    +-``_JACOBIAN_STEP`` m), the covariance (m^2 / 2) J J^T [mm^2], the distance [mm] and
    whether the mirrored ray (and its four neighbours) reach the emitting plane."""
    p, n, v = points, normals, view_dirs
    t1, t2 = tangent_frame(n)
    xy0, dist, front = _ray_screen(p, mirror_dirs(n, v), screen)
    eps = _JACOBIAN_STEP * m
    cols = []
    for t in (t1, t2):
        hits = []
        for sgn in (1.0, -1.0):
            hn = _unit(n + sgn * eps * t)
            xy, _, f = _ray_screen(p, mirror_dirs(hn, v), screen)
            front = front & f
            hits.append(xy)
        cols.append((hits[0] - hits[1]) / (2 * eps))
    jac = np.stack(cols, axis=-1)  # (..., 2 screen, 2 slope)
    cov = 0.5 * m * m * np.einsum("...ik,...jk->...ij", jac, jac)
    return xy0, jac, cov, dist, front


def traced_lookup(
    mips: ScreenMips,
    points: NDArray,
    normals: NDArray,
    view_dirs: NDArray,
    screen: ScreenSource,
    m: float,
    taps: int = MAX_TAPS,
) -> tuple[NDArray, NDArray]:
    """The screen's radiance (white = 1) under the specular lobe, and whether the mirrored ray
    reaches the screen's plane. As :func:`filtered_lookup`, but each tap along the major axis is
    a microfacet slope traced to the screen exactly (not a linear step on the screen): where the
    mirrored ray meets the plane obliquely, far from the screen, the plane stretches the lobe
    unevenly and a Gaussian on the plane would put ~5 x too much of it back on the screen
    (measured on a sphere). Each tap is blurred as the minor axis, scaled by its distance."""
    p, n, v = points, normals, view_dirs
    xy0, jac, _, dist, front = lobe_footprint(p, n, v, screen, m)
    tpm = mips.texels_per_mm(screen.size_mm)
    jt = jac * np.array([tpm[0], -tpm[1]])[:, None]  # texels per unit slope (v runs down)
    c1, c2 = jt[..., 0], jt[..., 1]
    l1s, l2s, s1 = _eig2(_dot(c1, c1), _dot(c1, c2), _dot(c2, c2))  # slope-space axes
    l1, l2 = 0.5 * m * m * l1s, 0.5 * m * m * l2s
    s2 = np.sqrt(np.maximum(l2, STACK_SIGMA0**2))
    spread = np.sqrt(np.maximum(l1 - s2 * s2, 0))
    count, spacing, st = tap_layout(spread, s2, taps)
    g1 = np.sqrt(np.maximum(l1s, 1e-300))  # texels per unit slope along s1
    t1, t2 = tangent_frame(n)
    out = np.zeros((len(p), 3))
    for kk in np.unique(count):
        sel = count == kk
        layer0 = mips.layer_for(st[sel] ** 2)
        uv0 = mips.texture_uv(_xy_to_uv(xy0[sel], screen))
        sp = np.sqrt(np.maximum(l1[sel] - st[sel] ** 2, 0))
        if kk == 1:
            out[sel] = mips.sample(uv0, layer0)
            continue
        t, wt = tap_weights(int(kk), spacing[sel], sp)
        acc = np.zeros((int(sel.sum()), 3))
        for j in range(int(kk)):
            slope = (t[j] / g1[sel])[:, None] * s1[sel]
            h = _unit(n[sel] + slope[:, :1] * t1[sel] + slope[:, 1:] * t2[sel])
            xy, dj, fj = _ray_screen(p[sel], mirror_dirs(h, v[sel]), screen)
            blur = st[sel] * dj / np.maximum(dist[sel], 1e-9)
            val = mips.sample(mips.texture_uv(_xy_to_uv(xy, screen)), mips.layer_for(blur**2))
            acc += np.where(fj[:, None], wt[j][:, None] * val, 0.0)
        flat = (sp < 1e-6)[:, None]
        out[sel] = np.where(flat, mips.sample(uv0, layer0), acc)
    return out, front


def cell_vectors(points: ArrayLike, screen: ScreenSource, grid: int = DIFFUSE_GRID) -> NDArray:
    """(N, grid^2, 3) vector irradiance of each screen cell at the points (cells row by row, row
    0 at the top): Lambert's polygon formula 1/2 sum over the cell's edges of the edge's angle x
    its plane's unit normal, so that the integral of cos over the cell's solid angle, seen from
    a point with normal N, is N . vector (exact while the cell is above the point's horizon; a
    negative dot is clamped to 0). It does not depend on N, so the GL renderer forms it at the
    mesh's vertices and interpolates it over each face. 0 for a point behind the screen."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    w, h = screen.size_mm
    ex, ey, ez = screen.axes
    xs = (np.arange(grid + 1) / grid - 0.5) * w
    ys = (0.5 - np.arange(grid + 1) / grid) * h  # row 0 at the top
    corners = screen.centre + xs[None, :, None] * ex + ys[:, None, None] * ey  # (G+1, G+1, 3)
    d = _unit(corners[None] - p[:, None, None, :])  # (N, G+1, G+1, 3)

    def edge(a: NDArray, b: NDArray) -> NDArray:
        cr = np.cross(a, b)
        s = np.linalg.norm(cr, axis=-1)
        return (np.arctan2(s, _dot(a, b)) / np.maximum(s, 1e-300))[..., None] * cr

    hor = edge(d[:, :, :-1], d[:, :, 1:])  # (N, G+1, G, 3): along x, left to right
    ver = edge(d[:, :-1, :], d[:, 1:, :])  # (N, G, G+1, 3): along -y, top to bottom
    # cell (r, c) clockwise as seen from the front (x right, y up): top edge left to right,
    # right edge top to bottom, bottom edge right to left, left edge bottom to top
    cell = 0.5 * (hor[:, :-1] + ver[:, :, 1:] - hor[:, 1:] - ver[:, :, :-1])
    infront = (_dot(p - screen.centre, ez) > 0)[:, None, None, None]
    return np.where(infront, cell, 0.0).reshape(len(p), grid * grid, 3)


def _form_factor_cells(p: NDArray, n: NDArray, screen: ScreenSource, grid: int) -> NDArray:
    """(N, grid, grid) integral of cos over each cell's solid angle, clamped at 0 (kept for the
    planner's tests, which import it; :func:`cell_vectors` is the public form)."""
    phi = cell_vectors(p, screen, grid)
    ff = np.maximum(np.einsum("nci,ni->nc", phi, np.asarray(n, dtype=np.float64)), 0)
    return ff.reshape(len(phi), grid, grid)


def prefiltered_radiance(
    points: ArrayLike,
    normals: ArrayLike,
    view_dirs: ArrayLike,
    screen: ScreenSource,
    material: MaterialLike,
    *,
    albedo: ArrayLike | None = None,
    g: GKind = "v-cavity",
    taps: int = MAX_TAPS,
    grid: int = DIFFUSE_GRID,
    mips: ScreenMips | None = None,
    vectors: NDArray | None = None,
    parts: bool = False,
) -> Any:
    """Fast radiance (N, 3) towards the viewer (the module docstring says how, and where it
    departs from :func:`reflected_radiance`). ``mips``: a prebuilt blur stack of the screen's image
    (the screen's own, built once, otherwise). ``vectors``: the cells' vector irradiance at the
    points (:func:`cell_vectors`; the GL renderer's are interpolated from the mesh's vertices),
    computed at the points otherwise. ``parts=True`` returns (specular, diffuse) separately."""
    p, n, v = (np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in (points, normals, view_dirs))
    alb = _albedo(material, albedo, (len(p),)).reshape(-1)
    mips = screen.mips() if mips is None else mips
    nv = _dot(n, v)
    mean, front = traced_lookup(mips, p, n, v, screen, float(material.m), taps)
    a = table_lookup(brdf_table(material, g), np.clip(nv, 0, 1))
    ok = front & (nv > 0)
    spec = np.where(ok[:, None], a[:, None] * mean, 0.0) * screen.radiance
    phi = cell_vectors(p, screen, grid) if vectors is None else vectors
    ff = np.maximum(np.einsum("nci,ni->nc", phi, n), 0)
    means = grid_means(screen.image, grid).reshape(-1, 3)
    irr = ff @ means * screen.radiance
    diff = np.where((nv > 0)[:, None], ((1 - material.s) * alb / math.pi)[:, None] * irr, 0.0)
    if parts:
        return spec, diff
    return spec + diff
