"""The fast method for a screen seen in reflection (split sum), the counterpart of
:func:`sim.screen_reflection.reflected_radiance` (the reference, the screen's geometry and the
conventions live there). The GL renderer (sim/camera/shaders/mesh_screen_frag.glsl and
mesh_screen_share.glsl) is a float32 port of :func:`prefiltered_radiance`; the planner's screen
rule uses its BRDF table and footprint.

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
- The lobe's share on the screen (``tail="share"``, the default: :func:`lobe_share`) is computed
  in slope space, each edge linearised where it passes nearest the lobe: 0.06 % rms, at most
  0.2 % of a white mirror (400 normals tilted up to 28 deg under the 13.3 inch tool screen at
  300 mm; where only the tail reaches the screen -0.3 % in the mean). The taps' own mass
  (``tail="taps"``, before) was +6.4 % there, rms 0.8 %, and nothing where the taps (+-2 sigma)
  miss the screen. The pattern's mean over the lobe's part on the screen is still the taps'.
- Diffuse: a cell's form factor is exact, its radiance is the cell mean (the pattern inside a
  cell is not weighted by cos/r^2); cells reaching below a point's horizon are clamped, not
  clipped (0.5-1.4 % of the diffuse term in the tests).
- The stack's base is the padded image box-resampled to at most ``STACK_MAX_PX`` (256) texels a
  side (the screen itself 128): screen detail finer than ~2 base texels (about 5 mm on a 300 mm
  screen) is lost, which matters only where the lobe's footprint is that small (the screen
  within ~30 mm at m = 0.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim import optics
from sim.screen_blur import (
    MAX_TAPS,
    STACK_SIGMA0,
    ScreenMips,
    _box_resample,
    _eig2,
    tap_layout,
    tap_weights,
)
from sim.screen_reflection import (
    GKind,
    MaterialLike,
    ScreenSource,
    _albedo,
    _dot,
    _lobe_weights,
    _ray_screen,
    _unit,
    _xy_to_uv,
    hammersley,
    mirror_dirs,
    tangent_frame,
)

BRDF_TABLE_BINS = 64
DIFFUSE_GRID = 4
# The camera twin's screen pass's cells (the GL pass interpolates one vector irradiance a cell).
# Under the recipe's 160 mm regions 4 x 4 cells' means are 0.8-0.9 % off the exact diffuse term
# on the emblem's hub and upper windows, 6 x 6 0.2 % (bench windows against Mitsuba, draft + MSAA:
# hub 0.88 -> 0.46 %, upper 1.32 -> 1.02 %), but 6 x 6 costs ~45 % more GL time on llvmpipe
# (the varyings: draft 1.6 -> 2.35 s, MSAA 1.9 -> 3.6 s at load ~9), against the 1 s target;
# so 4 x 4 until the pass runs where that cost is small (docs/camera-twin.md, render times)
RENDER_GRID = 4
_JACOBIAN_STEP = 0.5  # finite-difference step in slope, as a fraction of m (a secant over the lobe)
TailKind = Literal["share", "taps"]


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


# ------------------------------------------------------------- the lobe's share on the screen

SHARE_FAR = 6.0  # an edge this many sigma inside (to first order) is kept at first order
SHARE_ITERS = 1  # steps along each edge's curve (3: the same to 1e-5 of a white mirror)
SHARE_RHO_MAX = 0.95  # |correlation| of two edges' normals the bivariate normal is taken to
SHARE_KAPPA = 1e-3  # weight of the centroid's look-up beside the taps' (where the taps see nothing)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def edge_planes(points: NDArray, screen: ScreenSource) -> list[NDArray]:
    """Unit normals (N, 3) of the planes through each point and the screen's right, left, top and
    bottom edges, pointing inwards: a direction L from a point in front of the screen meets the
    rectangle exactly where L . e > 0 for all four (the cone over the rectangle; it implies that
    L runs towards the emitting face)."""
    ex, ey, ez = screen.axes
    q = points - screen.centre
    pz, px, py = _dot(q, ez)[:, None], _dot(q, ex)[:, None], _dot(q, ey)[:, None]
    w2, h2 = screen.size_mm[0] / 2, screen.size_mm[1] / 2
    es = (-pz * ex - (w2 - px) * ez, pz * ex - (w2 + px) * ez,
          -pz * ey - (h2 - py) * ez, pz * ey - (h2 + py) * ez)  # fmt: skip
    return [_unit(e) for e in es]


def _edge_cos(s, n, v, t1, t2, e) -> tuple[NDArray, NDArray]:
    """g = L . e for the view mirrored about the microfacet of slope s (N, 2), and its gradient
    (N, 2) in slope (analytic): g > 0 on the screen's side of the edge."""
    h = n + s[:, :1] * t1 + s[:, 1:] * t2
    hl = np.linalg.norm(h, axis=-1, keepdims=True)
    hh = h / hl
    vh, eh = _dot(v, hh), _dot(e, hh)
    grad = []
    for t in (t1, t2):
        dh = (t - hh * _dot(hh, t)[:, None]) / hl
        grad.append(2 * _dot(v, dh) * eh + 2 * vh * _dot(e, dh))
    return 2 * vh * eh - _dot(v, e), np.stack(grad, axis=-1)


def edge_bounds(
    points: NDArray, normals: NDArray, view_dirs: NDArray, screen: ScreenSource, m: float
) -> tuple[NDArray, NDArray]:
    """Each screen edge (right, left, top, bottom) as a half-plane of the lobe's standardised
    slope z = slope / (m / sqrt 2) (the lobe is exactly the standard normal there): unit normals
    nu (4, N, 2) and offsets c (4, N), the screen's side being nu . z > -c (c > 0: the lobe's
    centre on it, c standard deviations in). In slope space an edge's plane is a conic (L . e = 0
    with L quadratic in the microfacet normal) of two branches, the rays towards the edge and
    those away from it; the edge is the first. It is linearised at its point nearest the lobe's
    centre: from the slope that mirrors the view onto the edge beside the mirror hit (on that
    branch), steps to the tangent line's foot and back onto the curve (Newton along the
    gradient), so the share is exact to first order in the edge's curvature over the lobe. An
    edge far on the screen's side to first order (SHARE_FAR) keeps its first-order half-plane."""
    p, n, v = points, normals, view_dirs
    t1, t2 = tangent_frame(n)
    sig = m / math.sqrt(2.0)
    ex, ey, ez = screen.axes
    q = p - screen.centre
    half = np.array(screen.size_mm) / 2
    xy0, _, f0 = _ray_screen(p, mirror_dirs(n, v), screen)
    anchor = np.where(f0[:, None], xy0, np.stack([_dot(q, ex), _dot(q, ey)], axis=-1))
    zero = np.zeros((len(p), 2))
    nus, cs = [], []
    for i, e in enumerate(edge_planes(p, screen)):
        g0, gr0 = _edge_cos(zero, n, v, t1, t2, e)
        gn0 = np.maximum(np.linalg.norm(gr0, axis=-1), 1e-30)
        c0 = g0 / gn0 / sig  # the first-order distance
        axis, other = i // 2, 1 - i // 2
        xy = np.empty_like(anchor)
        xy[:, axis] = half[axis] * (1.0 if i % 2 == 0 else -1.0)
        xy[:, other] = np.clip(anchor[:, other], -half[other], half[other])
        to_l = _unit(screen.centre + xy[:, :1] * ex + xy[:, 1:] * ey - p)
        hh = _unit(to_l + v)
        hn = _dot(hh, n)
        reach = (hn > 1e-6) & (_dot(hh, v) > 0)
        s0 = np.stack([_dot(hh, t1), _dot(hh, t2)], axis=-1) / np.where(reach, hn, 1.0)[:, None]
        s0 = np.where(reach[:, None], s0, 0.0)
        s = s0
        for _ in range(SHARE_ITERS):
            _, gr = _edge_cos(s, n, v, t1, t2, e)
            u = gr / np.maximum(np.linalg.norm(gr, axis=-1, keepdims=True), 1e-30)
            s = _dot(u, s)[:, None] * u  # the tangent line's point nearest the centre
            g, gr = _edge_cos(s, n, v, t1, t2, e)
            s = s - (g / np.maximum(_dot(gr, gr), 1e-30))[:, None] * gr  # back onto the curve
        # still on the edge's branch (the ray towards the screen's plane), else the start
        hs = _unit(n + s[:, :1] * t1 + s[:, 1:] * t2)
        s = np.where((_dot(mirror_dirs(hs, v), ez) < 0)[:, None], s, s0)
        g, gr = _edge_cos(s, n, v, t1, t2, e)
        gn = np.maximum(np.linalg.norm(gr, axis=-1), 1e-30)
        nu = gr / gn[:, None]
        c = np.nan_to_num((g / gn - _dot(nu, s)) / sig, nan=-40.0)
        # an edge the lobe cannot mirror onto: all of the lobe on the side its centre is
        c = np.where(reach, c, np.where(g0 > 0, 40.0, -40.0))
        far = c0 > SHARE_FAR
        nus.append(np.where(far[:, None], gr0 / gn0[:, None], nu))
        cs.append(np.clip(np.where(far, c0, c), -40.0, 40.0))
    return np.stack(nus), np.stack(cs)


def _ndtr(x: NDArray) -> NDArray:
    """The standard normal's CDF from Numerical Recipes' Chebyshev erfc (relative error under
    1.2e-7 everywhere, the tail included), the same formula the shader uses."""
    z = np.abs(np.asarray(x, dtype=np.float64)) / math.sqrt(2.0)
    t = 1.0 / (1.0 + 0.5 * z)
    poly: Any = 0.17087277
    for c in (-0.82215223, 1.48851587, -1.13520398, 0.27886807, -0.18628806, 0.09678418,
              0.37409196, 1.00002368, -1.26551223):  # fmt: skip
        poly = c + t * poly
    half_erfc = 0.5 * t * np.exp(-z * z + poly)
    return np.where(np.asarray(x) >= 0, 1.0 - half_erfc, half_erfc)


def bivariate_below(a: NDArray, b: NDArray, rho: NDArray) -> NDArray:
    """P(X < a, Y < b) for standard normals of correlation rho (Drezner and Wesolowsky's
    integral over the correlation, 8 Gauss-Legendre nodes; |rho| <= SHARE_RHO_MAX)."""
    rho = np.clip(rho, -SHARE_RHO_MAX, SHARE_RHO_MAX)
    r = 0.5 * rho[..., None] * (_GL_X + 1)
    q = 1 - r * r
    aa, bb = a[..., None], b[..., None]
    f = np.exp(-(aa * aa - 2 * r * aa * bb + bb * bb) / (2 * q)) / np.sqrt(q)
    return _ndtr(a) * _ndtr(b) + 0.5 * rho * (f @ _GL_W) / (2 * math.pi)


def lobe_share(
    points: NDArray, normals: NDArray, view_dirs: NDArray, screen: ScreenSource, m: float
) -> tuple[NDArray, NDArray]:
    """The share (N,) of the Beckmann lobe (its microfacet normals, D cos) whose mirrored view
    ray meets the screen, and the lobe's centroid on it in slope (N, 2, along the
    :func:`tangent_frame` tangents). Computed in slope space, where the lobe is a Gaussian: the
    screen is the intersection of its four edges' half-planes (:func:`edge_bounds`), its mass by
    inclusion-exclusion, 1 - sum P(beyond an edge) + sum over adjacent edges P(beyond both) (the
    bivariate normal; beyond two opposite edges at once is empty, and a lobe centred there sees
    nothing). The centroid: each edge moves
    it by E[nu . z | the screen's side] = pdf(c) / cdf(c) along its normal. 0 for a point behind
    the screen's plane."""
    nu, c = edge_bounds(points, normals, view_dirs, screen, m)
    share = 1.0 - _ndtr(-c).sum(axis=0)
    for i, j in ((0, 2), (0, 3), (1, 2), (1, 3)):
        share = share + bivariate_below(-c[i], -c[j], _dot(nu[i], nu[j]))
    # beyond two opposite edges at once: the mirrored ray points away from the screen (the
    # wedge opposite the screen's between their planes), where the linearised edges disagree
    away = ((c[0] < 0) & (c[1] < 0)) | ((c[2] < 0) & (c[3] < 0))
    front = (_dot(points - screen.centre, screen.axes[2]) > 0) & ~away
    share = np.where(front, np.clip(share, 0.0, 1.0), 0.0)
    mills = np.exp(-0.5 * c * c) / math.sqrt(2 * math.pi) / np.maximum(_ndtr(c), 1e-300)
    centroid = (m / math.sqrt(2.0)) * (np.minimum(mills, 40.0)[..., None] * nu).sum(axis=0)
    return share, centroid


@lru_cache(maxsize=4)
def coverage_mips(shape: tuple[int, int]) -> ScreenMips:
    """The blur stack of a white image of ``shape`` (the screen's coverage: 1 on it, dark in the
    margin), the taps' own share of the lobe on the screen (the GL stack's alpha channel)."""
    return ScreenMips(np.ones((*shape, 3)))


def _centroid_lookup(mips, p, n, v, screen, m, slope) -> tuple[NDArray, NDArray]:
    """The stack (rgb, coverage) where the lobe's centroid on the screen mirrors the view: the
    centroid's slope traced to the screen, kept on it, blurred as the lobe at normal incidence
    (sigma 2 x m / sqrt 2 in angle)."""
    t1, t2 = tangent_frame(n)
    h = _unit(n + slope[:, :1] * t1 + slope[:, 1:] * t2)
    xy, dist, f = _ray_screen(p, mirror_dirs(h, v), screen)
    half = np.array(screen.size_mm) / 2
    xy = np.clip(np.where(f[:, None], xy, 0.0), -half, half)
    dist = np.where(f, dist, np.linalg.norm(p - screen.centre, axis=-1))
    tpm = float(np.mean(mips.texels_per_mm(screen.size_mm)))
    blur = math.sqrt(2.0) * m * dist * tpm
    uv = mips.texture_uv(_xy_to_uv(xy, screen))
    cover = coverage_mips(screen.image.shape[:2])
    layer = mips.layer_for(blur**2)
    return mips.sample(uv, layer), cover.sample(uv, layer)[:, 0]


def shared_lookup(
    mips: ScreenMips,
    points: NDArray,
    normals: NDArray,
    view_dirs: NDArray,
    screen: ScreenSource,
    m: float,
    taps: int = MAX_TAPS,
) -> tuple[NDArray, NDArray]:
    """The screen's radiance (white = 1) under the specular lobe, as :func:`traced_lookup` but
    its share of the lobe on the screen from :func:`lobe_share` (in slope space, exact to first
    order in the edges' curvature) instead of the taps' own mass (their Gaussians on the screen
    put too much of the tail back on it beyond an edge, and they miss a screen beyond +-2 sigma
    of the major axis). The taps give the pattern's mean over the screen's part of the lobe: their
    look-ups of the image divided by theirs of the coverage (:func:`coverage_mips`), with the
    centroid's look-up weighted SHARE_KAPPA beside them, which takes over where the taps see
    nothing. Second value: where the share is positive."""
    p, n, v = points, normals, view_dirs
    share, centroid = lobe_share(p, n, v, screen, m)
    rgb, front = traced_lookup(mips, p, n, v, screen, m, taps)
    cov, _ = traced_lookup(coverage_mips(screen.image.shape[:2]), p, n, v, screen, m, taps)
    c_rgb, c_cov = _centroid_lookup(mips, p, n, v, screen, m, centroid)
    num = np.where(front[:, None], rgb, 0.0) + SHARE_KAPPA * c_rgb
    den = np.where(front, cov[:, 0], 0.0) + SHARE_KAPPA * c_cov
    mean = num / np.maximum(den, 1e-12)[:, None]
    return np.where((share > 0)[:, None], share[:, None] * mean, 0.0), share > 0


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
    tail: TailKind = "share",
) -> Any:
    """Fast radiance (N, 3) towards the viewer (the module docstring says how, and where it
    departs from :func:`reflected_radiance`). ``mips``: a prebuilt blur stack of the screen's image
    (the screen's own, built once, otherwise). ``vectors``: the cells' vector irradiance at the
    points (:func:`cell_vectors`; the GL renderer's are interpolated from the mesh's vertices),
    computed at the points otherwise. ``parts=True`` returns (specular, diffuse) separately.
    ``tail``: "share" (the lobe's share on the screen from :func:`lobe_share`, the taps giving
    the pattern's mean over it: :func:`shared_lookup`) or "taps" (the taps' own mass, the
    method before; it overestimates the lobe's tail beyond the screen's edges)."""
    p, n, v = (np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in (points, normals, view_dirs))
    alb = _albedo(material, albedo, (len(p),)).reshape(-1)
    mips = screen.mips() if mips is None else mips
    nv = _dot(n, v)
    if tail == "share":
        mean, front = shared_lookup(mips, p, n, v, screen, float(material.m), taps)
    else:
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
