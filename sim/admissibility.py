"""A face's admissibility from the physics of its real geometry (issue 16): does a defect on
this face, seen from this camera under this light, change enough of its pixels to clear the
compare's band?

For every (face, view) pair, vectorised: the face's 3D viewing and lighting directions (no
plane of incidence assumed), the golden pixel level at the recipe's exposure, and the change
each of the study's defect kinds makes, evaluated over the defect's footprint:

- **Footprint.** A defect is a fixed set of sample points on the face's tangent plane, at
  ``pitch_mm`` apart (crater: the disc of diameter ``size_mm``, its normals tilted by the
  profile of :func:`sim.camera.plate.height_and_gradient`, 0.05 mm deep; crack: a 0.1 mm cosine
  groove of length ``size_mm`` with its taper, at several orientations; colour: a square of
  side ``size_mm`` where the albedo is the material's ``defect_albedo``). The camera's pixel
  grid is mapped onto the tangent plane by the projection's local Jacobian (foreshortening
  included), each sample falls in one pixel, and a pixel's radiance is the flat face's plus the
  samples' change times their share of the pixel's footprint (the engines'
  ``sim/camera/defect_sampling.py`` rule).
- **Light.** A point source (a projector, on the tool or fixed in the cell): irradiance
  ``irradiance x exposure x (reference_mm / d)^2 x cos`` times the pattern value where it lands
  (the projected pattern does not move when the normal tilts), radiance by
  :func:`sim.optics.cook_torrance`.
- **Pattern and sensor.** Each pixel lies under one region of the pattern; the regions' values
  (per channel, brightness included) are a distribution, and a pixel counts as changed under
  a region when any channel moves by at least the band after the sensor's clipping at full
  scale (8 bits): a saturated golden cannot show a brighter defect. With radiance ``r`` (flat)
  and ``r'`` (defect) per unit pattern value, a channel value ``p`` changes the pixel by
  ``255 min(p |r' - r|, 1 - p min(r, r'))`` for ``p min(r, r') < 1``, so the changed values
  are the interval ``[lo, hi]``; :class:`PatternStats` answers the share of regions with a
  channel inside it. ``band_dn - 0.5`` is the threshold on the unrounded difference (the
  mean effect of rounding both levels to whole DN).
- **Success** of one kind: the expected changed pixels over the defect's area in pixels at the
  face's scale (the study's metric, :mod:`sim.study.metric`: not foreshortened, clipped to 1),
  averaged over orientations; the kinds combined by ``mean`` (or ``min``); admissible when it
  reaches ``chi``.

What is not modelled: occlusion inside a defect (the camera twin's mesh renderer perturbs
normals only, so this agrees with it), the pattern's region edges under a defect, noise beyond
the band floor. An extended source (a screen seen in reflection) is not evaluated here yet:
:func:`evaluate` refuses it with that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sim import optics
from sim.camera import plate
from sim.camera.scene import MATERIALS, Defects, Material

Kind = Literal["crater", "crack", "colour"]
KINDS: tuple[Kind, ...] = ("colour", "crater", "crack")  # cheapest first (see _chunk)
MAX_DN = 255
# pairs evaluated at once: (chunk x samples x 3) float32 arrays stay around 10-20 MB
CHUNK = 2048
_WINDOW = 40  # pixels per axis a defect's footprint may span in the binning (bounded below)


@dataclass(frozen=True)
class Footprint:
    """One defect kind's sample points: offsets (K, 2) [mm] along (t1, t2) of the defect frame,
    local normals (K, 3) in (t1, t2, n), whether each sample is a colour spot, each sample's
    area [mm^2], and the defect's area [mm^2] (the metric's denominator)."""

    kind: Kind
    orientation_deg: float
    offsets: NDArray[np.float64]
    normals: NDArray[np.float64]
    colour: NDArray[np.bool_]
    sample_mm2: float
    area_mm2: float


def footprints(
    size_mm: float = 0.45, pitch_mm: float = 0.025, crack_orientations: int = 3
) -> dict[Kind, list[Footprint]]:
    """The sample sets of the three kinds. The crack is taken at ``crack_orientations`` angles
    in its plane (the shift draws its direction uniformly); crater and colour at one (the
    crater is round; the square's turn changes little)."""
    out: dict[Kind, list[Footprint]] = {}
    half = size_mm / 2
    g = np.arange(-half + pitch_mm / 2, half, pitch_mm)
    a, b = np.meshgrid(g, g, indexing="ij")
    a, b = a.ravel(), b.ravel()
    crater = np.hypot(a, b) < half
    _, gx, gy = plate.height_and_gradient(
        Defects("crater", size_mm, positions_mm=((0.0, 0.0),)), 0.0, a[crater], b[crater]
    )
    out["crater"] = [_fp("crater", 0.0, a[crater], b[crater], gx, gy, False, pitch_mm**2, size_mm)]
    # crack: across (plate x) the groove, along (plate y) its length; sampled finer across
    hw = plate.CRACK_WIDTH_MM / 2
    across = np.arange(-hw + pitch_mm / 4, hw, pitch_mm / 2)  # 8 across the groove at 0.025
    along = np.arange(-half + pitch_mm / 2, half, pitch_mm)
    xs, ys = np.meshgrid(across, along, indexing="ij")
    xs, ys = xs.ravel(), ys.ravel()
    _, cx, cy = plate.height_and_gradient(
        Defects("crack", size_mm, positions_mm=((0.0, 0.0),)), 0.0, xs, ys
    )
    cracks = []
    for k in range(crack_orientations):
        turn = math.pi * k / crack_orientations
        c, s = math.cos(turn), math.sin(turn)
        # the crack's along axis at angle `turn` from t1: rotate offsets and gradients alike
        oa, ob = ys * c - xs * s, ys * s + xs * c
        ga, gb = cy * c - cx * s, cy * s + cx * c
        cracks.append(_fp("crack", math.degrees(turn), oa, ob, ga, gb, False,
                          pitch_mm * pitch_mm / 2, size_mm))  # fmt: skip
    out["crack"] = cracks
    zero = np.zeros_like(a)
    out["colour"] = [_fp("colour", 0.0, a, b, zero, zero, True, pitch_mm**2, size_mm)]
    return out


def _fp(kind: Kind, turn: float, a, b, ga, gb, colour: bool, sample: float, size: float):
    n = np.stack([-np.asarray(ga), -np.asarray(gb), np.ones_like(a)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return Footprint(
        kind, turn, np.stack([a, b], axis=-1), n, np.full(len(a), colour), sample,
        plate.defect_area_mm2(kind, size),
    )  # fmt: skip


@dataclass(frozen=True)
class PatternStats:
    """The pattern's regions as light: ``values`` (R, C) per region and channel, in units of
    full light (brightness included). ``share(lo, hi)``: the share of regions with some channel
    in [lo, hi], from a table on a grid of ``bins`` values (exact at the grid's points)."""

    values: NDArray[np.float64]
    bins: int = 256
    table: NDArray[np.float64] = field(init=False, repr=False)
    top: float = field(init=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.values, np.float64).reshape(len(self.values), -1)
        top = max(float(v.max()), 1e-9)
        grid = np.linspace(0.0, top, self.bins)
        # region r has a channel in [grid_i, grid_j] iff some channel's bin index lies in i..j
        idx = np.clip(np.ceil(v / top * (self.bins - 1) - 1e-9).astype(int), 0, self.bins - 1)
        table = np.zeros((self.bins, self.bins))
        for i in range(self.bins):
            inside = (idx[:, :, None] >= i) & (idx[:, :, None] <= np.arange(self.bins))
            table[i] = inside.any(axis=1).mean(axis=0)
        object.__setattr__(self, "table", table)
        object.__setattr__(self, "top", top)
        del grid

    def share(self, lo: NDArray, hi: NDArray) -> NDArray:
        scale = (self.bins - 1) / self.top
        i = np.ceil(np.nan_to_num(lo, nan=np.inf, posinf=1e9) * scale - 1e-9)
        j = np.floor(np.nan_to_num(hi, nan=-1.0, posinf=1e9, neginf=-1.0) * scale + 1e-9)
        ok = (i <= j) & (i < self.bins) & (j >= 0)
        ii = np.clip(i, 0, self.bins - 1).astype(np.intp)
        jj = np.clip(j, 0, self.bins - 1).astype(np.intp)
        return np.where(ok, self.table[ii, jj], 0.0)


def pattern_stats(kind: str, levels: int, colour: bool, brightness: float) -> PatternStats:
    """The regions of one period of a screen pattern (cell.patterns), as the screen codes them
    (whole 8-bit codes), times the brightness."""
    from cell.patterns import grey_grid, rgb_grid

    n = max(int(levels), 1) if kind != "reference" else 1
    vals = rgb_grid(kind, n, n, n) if colour else grey_grid(kind, n, n, n)[..., None]
    codes = np.round(np.asarray(vals) * 255.0) / 255.0
    return PatternStats(codes.reshape(-1, codes.shape[-1]) * brightness)


@dataclass(frozen=True)
class Physics:
    """What decides the signal: the material, the sensor exposure as the camera twin sets it
    (``exposure`` in sensor units of radiance, ``irradiance`` at ``reference_mm``), the
    pattern, the band, chi, the defect size and the kinds combined."""

    material: Material
    exposure: float
    pattern: PatternStats
    irradiance: float = 1.0
    reference_mm: float = 300.0
    band_dn: float = 6.0
    chi: float = 0.8
    size_mm: float = 0.45
    kinds: tuple[Kind, ...] = KINDS
    aggregate: Literal["mean", "min"] = "mean"
    g: Literal["v-cavity", "smith"] = "v-cavity"
    pitch_mm: float = 0.025
    prune: bool = True  # leave out kinds that cannot change a pair's decision


@dataclass
class Result:
    """Per (face, view) pair: success per kind (NaN where the pair was decided without it),
    combined, admissible, and the golden level."""

    success: dict[str, NDArray[np.float64]]
    combined: NDArray[np.float64]
    admissible: NDArray[np.bool_]
    golden_dn: NDArray[np.float64]  # the flat face under the brightest region (unclipped)


def _unit(v: NDArray) -> NDArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frames(normals: NDArray, ref: NDArray) -> tuple[NDArray, NDArray]:
    """A tangent t1 per pair (``ref`` projected on the face, any tangent where it is normal)."""
    t = ref - np.sum(ref * normals, axis=-1, keepdims=True) * normals
    bad = np.linalg.norm(t, axis=-1) < 1e-9
    if bad.any():
        alt = np.where(np.abs(normals[bad, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        t[bad] = np.cross(normals[bad], alt)
    t1 = _unit(t)
    return t1, np.cross(normals, t1)


def evaluate(
    physics: Physics,
    centroid: NDArray,  # (N, 3) part frame, mm
    normal: NDArray,  # (N, 3) unit
    camera_to_part: NDArray,  # (N, 4, 4) the camera's pose for each pair
    focal_px: float,
    light_pos: NDArray,  # (N, 3) the point source's position
) -> Result:
    """Admissibility of N (face, view) pairs under a point source."""
    n_pairs = len(centroid)
    fps = footprints(physics.size_mm, physics.pitch_mm)
    kinds = [k for k in KINDS if k in physics.kinds]
    succ: dict[str, NDArray] = {k: np.zeros(n_pairs) for k in kinds}
    golden = np.zeros(n_pairs)
    for s in range(0, n_pairs, CHUNK):
        sl = slice(s, min(s + CHUNK, n_pairs))
        out = _chunk(physics, fps, kinds, centroid[sl], normal[sl], camera_to_part[sl],
                     focal_px, light_pos[sl])  # fmt: skip
        for k in kinds:
            succ[k][sl] = out[0][k]
        golden[sl] = out[1]
    # kinds left unevaluated (NaN) count 0: ``combined`` is exact where all were evaluated and
    # a lower bound below chi elsewhere; the decision is exact either way
    stack = np.nan_to_num(np.stack([succ[k] for k in kinds]), nan=0.0)
    combined = stack.min(axis=0) if physics.aggregate == "min" else stack.mean(axis=0)
    return Result(succ, combined, combined >= physics.chi, golden)


def camera_geometry(
    c: NDArray, n: NDArray, cam_pose: NDArray, focal_px: float
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Per pair: the defect frame's tangents (t1 along the image's x as far as the face
    allows), the camera's local projection of the tangent plane J (N, 2, 2) [px per mm along
    t1, t2], |det J| [px^2 per mm^2 of the face] and the study's nominal scale at the face."""
    t1, t2 = _frames(n, cam_pose[:, :3, 0])
    cam = cam_pose[:, :3, 3]
    rot = cam_pose[:, :3, :3]
    q = np.einsum("nji,nj->ni", rot, c - cam)  # centroid in the camera frame
    z = q[:, 2]
    du = focal_px / z[:, None] * (rot[:, :, 0] - (q[:, :1] / z[:, None]) * rot[:, :, 2])
    dv = focal_px / z[:, None] * (rot[:, :, 1] - (q[:, 1:2] / z[:, None]) * rot[:, :, 2])
    jac = np.stack(
        [np.stack([np.sum(du * t1, -1), np.sum(du * t2, -1)], -1),
         np.stack([np.sum(dv * t1, -1), np.sum(dv * t2, -1)], -1)], axis=1,
    )  # fmt: skip
    det = np.abs(np.linalg.det(jac))
    scale = focal_px / np.where(z > 0, z, np.inf)
    return t1, t2, jac, det, scale


def _chunk(
    ph: Physics,
    fps: dict[Kind, list[Footprint]],
    kinds: list[Kind],
    c: NDArray,
    n: NDArray,
    cam_pose: NDArray,
    focal_px: float,
    light: NDArray,
) -> tuple[dict[str, NDArray], NDArray]:
    m = ph.material
    cam = cam_pose[:, :3, 3]
    view = _unit(cam - c)
    to_l = light - c
    dist = np.linalg.norm(to_l, axis=-1)
    ldir = to_l / dist[:, None]
    e = ph.irradiance * ph.exposure * (ph.reference_mm / dist) ** 2  # (N,)
    # the flat face per unit pattern value: f cos E
    f0 = optics.cook_torrance(n, ldir, view, n=m.n, k=m.k, m=m.m, s=m.s, albedo=m.albedo, g=ph.g)
    r0 = f0 * np.maximum(np.sum(n * ldir, -1), 0.0) * e
    golden = r0 * ph.pattern.top * MAX_DN
    t1, t2, jac, det, scale = camera_geometry(c, n, cam_pose, focal_px)
    thr = (ph.band_dn - 0.5) / MAX_DN
    diffuse = (1 - m.s) * (m.defect_albedo - m.albedo) / np.pi  # a colour spot's change of f
    cos0 = np.maximum(np.sum(n * ldir, -1), 0.0)
    out: dict[str, NDArray] = {}
    alive = np.ones(len(c), bool)
    total = np.zeros(len(c))
    for j, kind in enumerate(kinds):
        rates = []
        i = np.flatnonzero(alive)
        if not len(i):
            out[kind] = np.full(len(c), np.nan)
            continue
        for fp in fps[kind]:
            if kind == "colour":  # the normal stays: only the diffuse albedo changes
                dr = np.broadcast_to((diffuse * cos0[i] * e[i])[:, None], (len(i), len(fp.offsets)))
            else:
                dr = _relief_change(ph, fp, n[i], t1[i], t2[i], ldir[i], view[i], e[i])
                dr = dr - r0[i, None]
            # each sample's change, as a share of its pixel's footprint
            d_px = _pixels(jac[i], fp.offsets, dr * fp.sample_mm2 * det[i, None])
            r_px = r0[i, None] + d_px
            with np.errstate(divide="ignore", invalid="ignore"):
                lo = thr / np.abs(d_px)
                hi = (1.0 - thr) / np.maximum(np.minimum(r_px, r0[i, None]), 1e-300)
            changed = ph.pattern.share(lo, hi).sum(axis=1)
            expected = fp.area_mm2 * scale[i] ** 2
            rates.append(np.clip(np.nan_to_num(changed / expected), 0.0, 1.0))
        got = np.full(len(c), np.nan)
        got[i] = np.mean(rates, axis=0)
        out[kind] = got
        total[i] += got[i]
        # a pair that cannot reach chi whatever the kinds left give is decided: they are not
        # evaluated (NaN), the cheapest kinds come first
        if not ph.prune:
            continue
        if ph.aggregate == "min":
            alive &= np.nan_to_num(got, nan=0.0) >= ph.chi
        else:
            alive &= (total + (len(kinds) - j - 1)) / len(kinds) >= ph.chi
    return out, golden


def _relief_change(
    ph: Physics,
    fp: Footprint,
    n: NDArray,
    t1: NDArray,
    t2: NDArray,
    ldir: NDArray,
    view: NDArray,
    e: NDArray,
) -> NDArray:
    """(N, K) radiance per unit pattern value at each sample of a relief defect."""
    m = ph.material
    fn = fp.normals.astype(np.float32)
    nl = (fn[None, :, 0:1] * t1[:, None].astype(np.float32)
          + fn[None, :, 1:2] * t2[:, None].astype(np.float32)
          + fn[None, :, 2:3] * n[:, None].astype(np.float32))  # fmt: skip
    lf, vf = ldir[:, None].astype(np.float32), view[:, None].astype(np.float32)
    f = optics.cook_torrance(nl, lf, vf, n=m.n, k=m.k, m=m.m, s=m.s, albedo=m.albedo, g=ph.g)
    cos = np.maximum(np.sum(nl * lf, -1), 0.0)
    front = np.sum(nl * vf, -1) > 0  # a wall turned from the camera shows nothing
    return np.where(front, f * cos, 0.0).astype(np.float64) * e[:, None]


def _pixels(jac: NDArray, offsets: NDArray, weight: NDArray) -> NDArray:
    """(N, P) sums of each pair's sample weights by the camera pixel they fall in: the
    footprint's offsets mapped by the local projection, on a grid at a fixed sub-pixel phase
    (0.37 px: no grid point on the defect's centre lines)."""
    uv = np.einsum("nij,kj->nki", jac, offsets) + 0.37
    pix = np.floor(uv).astype(np.int64)
    pix -= pix.min(axis=1, keepdims=True)
    w = int(min(pix.max() + 1, _WINDOW))
    pix = np.minimum(pix, w - 1)
    flat = (np.arange(len(jac))[:, None] * w + pix[..., 0]) * w + pix[..., 1]
    return np.bincount(flat.ravel(), weight.ravel(), len(jac) * w * w).reshape(len(jac), -1)


def physics_for(
    material: str | Material,
    exposure_us: float,
    pattern_kind: str,
    levels: int,
    colour: bool,
    brightness_pct: float,
    **kw: object,
) -> Physics:
    """A :class:`Physics` from a recipe's settings, at the camera twin's exposure scale
    (sim.camera.twin: ``STUDY_EXPOSURE x exposure_us / REFERENCE_EXPOSURE_US``)."""
    from sim.camera.sensor import STUDY_EXPOSURE
    from sim.camera.twin import REFERENCE_EXPOSURE_US

    mat = MATERIALS[material] if isinstance(material, str) else material
    exposure = STUDY_EXPOSURE * exposure_us / REFERENCE_EXPOSURE_US
    stats = pattern_stats(pattern_kind, levels, colour, brightness_pct / 100.0)
    return Physics(mat, exposure, stats, **kw)  # type: ignore[arg-type]
