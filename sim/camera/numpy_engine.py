"""The vectorised numpy reference engine: the camera twin's physics written out plainly.

Per pixel: n x n stratified sub-samples (``Quality.supersample``) of the one camera model
(:func:`sim.camera.plate.camera_rays`); each meets the plate (cheap path: the plane z = 0 with
the defects' normal map; full path: the height field, ray-marched, with the light ray's shadow
and parallax), and its radiance is the Cook-Torrance BRDF (:mod:`sim.optics`) times the light:

- projector: collimated light from the lighting direction, irradiance x pattern value x N.L,
  the pattern integrated exactly over the sub-sample's footprint on the plate when
  ``Quality.prefilter`` (summed-area table), else point-sampled;
- screen: an emissive patterned plane at ``light_distance_mm`` seen in reflection; the specular
  lobe is importance-sampled (Beckmann, ``Quality.lobe_samples`` low-discrepancy points per
  sub-sample) and the diffuse term cosine-sampled with as many points.

The pixel's value is the mean of its sub-samples (a box filter over the pixel), times the
scene's exposure. With ``Quality.defect_pitch_mm`` the sub-samples see the flat plate and each
defect's change is added from strata at that pitch (:mod:`sim.camera.defect_sampling`). Outside the plate the background is black. docs/camera-physics.md has the
model, its conventions and what the cheap path omits.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sim import optics
from sim.camera import defect_sampling, plate
from sim.camera.quality import Quality, resolve
from sim.camera.scene import Defects, Scene

PathChoice = Literal["auto", "cheap", "full"]
# Sub-samples (x lobe samples) per chunk: bounds memory to a few hundred MB at most.
_CHUNK_SAMPLES = 1 << 18


def screen_side_mm(scene: Scene) -> float:
    """The screen's side: the plate plus the distance on each side, so that the mirror image of
    the whole plate and its +-45 deg surroundings fall on it."""
    return scene.plate_mm + 2 * scene.light_distance_mm


def screen_frame(scene: Scene) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The screen's centre, its axis (the unit vector from the plate's centre to the screen's,
    i.e. the lighting direction; the screen faces back along it) and its in-plane axes e1 (in
    the plane of incidence) and e2 (+y)."""
    ell = plate.light_direction(scene)
    a = math.radians(scene.light_deg)
    e1 = np.array([math.cos(a), 0.0, -math.sin(a)])
    e2 = np.array([0.0, 1.0, 0.0])
    return scene.light_distance_mm * ell, ell, e1, e2


def screen_pattern(scene: Scene) -> plate.PlatePattern:
    """The pattern the screen shows, regions of rog_mm, region (0, 0) at its (-e1, +e2) corner.
    Its radiance is irradiance x value / pi (a white screen filling the hemisphere would give the
    irradiance ``scene.irradiance``)."""
    lt = scene.lighting
    side = screen_side_mm(scene)
    n = max(1, math.ceil(side / lt.rog_mm - 1e-9))
    values = plate.pattern_values(lt.kind, lt.levels, lt.colour, n, n)
    return plate.PlatePattern(values, lt.rog_mm, -side / 2, side / 2)


def _hammersley(count: int) -> NDArray:
    """(count, 2) low-discrepancy points: (i + 0.5) / count and the base-2 radical inverse."""
    i = np.arange(count, dtype=np.uint64)
    rev = np.zeros(count, dtype=np.float64)
    bit, frac = i.copy(), 0.5
    while bit.any():
        rev += (bit & 1).astype(np.float64) * frac
        bit >>= np.uint64(1)
        frac /= 2
    return np.stack([(np.arange(count) + 0.5) / count, rev], axis=-1)


def _frame(nrm: NDArray) -> tuple[NDArray, NDArray]:
    """Two unit tangents completing the normals (N, 3) to orthonormal frames (Duff et al.)."""
    sign = np.where(nrm[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + nrm[:, 2])
    b = nrm[:, 0] * nrm[:, 1] * a
    t1 = np.stack([1 + sign * nrm[:, 0] ** 2 * a, sign * b, -sign * nrm[:, 0]], axis=-1)
    t2 = np.stack([b, sign + nrm[:, 1] ** 2 * a, -nrm[:, 1]], axis=-1)
    return t1, t2


def _dot(a: NDArray, b: NDArray) -> NDArray:
    return np.sum(a * b, axis=-1)


class NumpyEngine:
    """Reference renderer of :class:`sim.camera.scene.Scene` (implements ``Engine``).

    ``quality``: a preset name or :class:`Quality`. ``g``: the BRDF's G ("v-cavity", or "smith"
    to compare with Mitsuba). ``path``: "auto" (cheap path where
    :func:`sim.camera.plate.needs_parallax` says it suffices), or force "cheap" / "full".
    ``seed`` decorrelates the screen's lobe samples between sub-samples (deterministic).
    """

    def __init__(
        self,
        quality: str | Quality = "standard",
        *,
        g: optics.GKind = "v-cavity",
        path: PathChoice = "auto",
        seed: int = 0,
    ) -> None:
        self.quality = resolve(quality)
        self.g: optics.GKind = g
        self.path: PathChoice = path
        self.seed = seed

    def uses_full_path(self, scene: Scene) -> bool:
        if self.path == "auto":
            return plate.needs_parallax(scene)
        return self.path == "full" and plate.has_relief(scene.defects)

    def render(self, scene: Scene) -> NDArray[np.float32]:
        w, h = plate.image_size(scene)
        q = self.quality
        sub = q.supersample
        per_row = w * sub * sub * (q.lobe_samples if scene.emitter == "screen" else 1)
        step = max(1, _CHUNK_SAMPLES // max(per_row, 1))
        # Defect-footprint supersampling (sim.camera.defect_sampling): the n x n sub-samples
        # see the flat plate, the defects are added at their own pitch.
        split = defect_sampling.active(scene, q.defect_pitch_mm)
        main = scene.with_(defects=Defects("none")) if split else scene
        ctx = _Context(main, self, self.uses_full_path(main))
        out: NDArray = np.zeros((h, w, 3))
        for r0 in range(0, h, step):
            rays = plate.camera_rays(main, sub, rows=slice(r0, min(h, r0 + step)))
            rad = ctx.shade(rays)  # (rows, W, S, 3)
            out[r0 : r0 + rad.shape[0]] = rad.mean(axis=2) * scene.exposure
        if split:
            out = np.maximum(out + self._defect_term(scene, ctx) * scene.exposure, 0.0)
        return np.nan_to_num(out.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)

    def _defect_term(self, scene: Scene, flat: _Context) -> NDArray:
        """(H, W, 3) sum over each pixel's defect strata of (L_def - L_flat) x stratum area."""
        w, h = plate.image_size(scene)
        q = self.quality
        st = defect_sampling.strata(scene, q.supersample, q.defect_pitch_mm)
        ctx = _Context(scene, self, self.uses_full_path(scene))
        out = np.zeros((h, w, 3))
        # screen: each stratum takes its share of the pixel's lobe samples (lobe_count), so
        # strata are shaded in groups of one count; the projector needs no lobe samples
        screen = scene.emitter == "screen"
        counts = (
            defect_sampling.lobe_count(q.lobe_samples, q.supersample, st.density)
            if screen
            else np.zeros(len(st), np.intp)
        )
        for count in np.unique(counts):
            group = np.nonzero(counts == count)[0]
            lobes = int(count) if screen else None
            step = max(1, _CHUNK_SAMPLES // max(int(count), 1))
            for k0 in range(0, len(group), step):
                k = group[k0 : k0 + step]
                d = defect_sampling.directions(scene, st.u[k], st.v[k])
                p0, hit = plate.intersect_plane(plate.camera(scene).origin_mm, d)
                sel = np.nonzero(hit & defect_sampling.in_own_box(_take(st, k), p0))[0]
                if len(sel) == 0:
                    continue
                su, sv = st.su[k][sel], st.sv[k][sel]
                key = _DEFECT_KEY + (int(count) << 24) + k0
                delta = ctx.shade_dirs(d[sel], su, sv, key, lobes) - flat.shade_dirs(
                    d[sel], su, sv, key, lobes
                )
                np.add.at(out, (st.row[k][sel], st.col[k][sel]), delta * (su * sv)[:, None])
        return out


# Seeds of the screen's lobe rotations on the defect strata: apart from the main sub-samples'.
_DEFECT_KEY = 1 << 40


def _take(st: defect_sampling.Strata, k: NDArray) -> defect_sampling.Strata:
    return defect_sampling.Strata(
        st.row[k], st.col[k], st.u[k], st.v[k], st.su[k], st.sv[k], st.centre[k], st.half,
        st.density[k],
    )  # fmt: skip


class _Context:
    """What one render needs beyond the rays, built once per scene."""

    def __init__(self, scene: Scene, engine: NumpyEngine, full: bool) -> None:
        self.scene = scene
        self.engine = engine
        self.full = full
        self.mat = scene.material
        self.ell = plate.light_direction(scene)
        if scene.emitter == "projector":
            self.pattern = plate.plate_pattern(scene)
        else:
            self.pattern = screen_pattern(scene)
            self.points = _hammersley(engine.quality.lobe_samples)
            self._points = {len(self.points): self.points}

    def brdf(self, nrm: NDArray, to_light: NDArray, to_view: NDArray, alb: NDArray) -> NDArray:
        m = self.mat
        return optics.cook_torrance(
            nrm, to_light, to_view, n=m.n, k=m.k, m=m.m, s=m.s, albedo=alb, g=self.engine.g
        )

    def shade(self, rays: plate.Rays) -> NDArray:
        d = rays.directions.reshape(-1, 3)
        rad = self.shade_dirs(d, 1.0 / rays.sub, 1.0 / rays.sub, None)
        return rad.reshape(*rays.directions.shape[:3], 3)

    def shade_dirs(
        self,
        d: NDArray,
        su: NDArray | float,
        sv: NDArray | float,
        key: int | None,
        lobes: int | None = None,
    ) -> NDArray:
        """Radiance (N, 3) along camera rays d (N, 3), each a sample standing for a stratum of
        su x sv pixels (the pattern's box); ``key`` seeds the screen's lobe rotations (None:
        by the first valid ray's index, as the main sub-samples are); ``lobes``: the screen's
        lobe samples per ray (None: the preset's)."""
        scene = self.scene
        p0, hit = plate.intersect_plane(plate.camera(scene).origin_mm, d)
        valid = hit & plate.on_plate(scene, p0[:, 0], p0[:, 1])
        rad = np.zeros((len(d), 3))
        if valid.any():
            idx = np.nonzero(valid)[0]
            di, pi = d[idx], p0[idx]
            if self.full:
                pi = plate.march_view_rays(scene.defects, scene.plate_mm, pi, di)
            nrm = plate.normal(scene.defects, scene.plate_mm, pi[:, 0], pi[:, 1])
            alb = plate.albedo(scene, pi[:, 0], pi[:, 1])
            if scene.emitter == "projector":
                fu = np.broadcast_to(su, d.shape[:1])[idx]
                fv = np.broadcast_to(sv, d.shape[:1])[idx]
                rad[idx] = self._projector(pi, di, nrm, alb, fu, fv)
            else:
                rad[idx] = self._screen(
                    pi, -di, nrm, alb, int(idx[0]) if key is None else key, lobes
                )
        return rad

    def _projector(
        self, p: NDArray, d: NDArray, nrm: NDArray, alb: NDArray, fu: NDArray, fv: NDArray
    ) -> NDArray:
        scene = self.scene
        ell = np.broadcast_to(self.ell, p.shape)
        f = self.brdf(nrm, ell, -d, alb)
        cos_l = np.maximum(_dot(nrm, ell), 0.0)
        q = plate.pattern_point(p, self.ell) if self.full else p[:, :2]
        if self.engine.quality.prefilter:
            wx, wy = plate.footprint_mm(scene, d, 1)
            value = self.pattern.box_mean(q[:, 0], q[:, 1], wx * fu, wy * fv)
        else:
            value = self.pattern.lookup(q[:, 0], q[:, 1])
        lit = f * cos_l * scene.irradiance
        if self.full:
            lit = np.where(plate.shadowed(scene.defects, scene.plate_mm, p, self.ell), 0.0, lit)
        return lit[:, None] * value

    def _screen_radiance(self, p: NDArray, to_light: NDArray, pdf: NDArray | None) -> NDArray:
        """Radiance (N, K, 3) arriving at points p (N, 3) from directions (N, K, 3).

        With ``Quality.prefilter`` each look-up is the mean of the pattern over the sample's
        share of the screen: a square of area r^2 / (cos_screen x K x pdf) (the solid angle one
        of K samples of density ``pdf`` stands for; K is the preset's ``lobe_samples`` also
        where a defect stratum takes fewer), capped at the screen's side. This is the
        filtered (mip-like) look-up that keeps a few dozen lobe samples from aliasing 0.1 mm
        regions; without it, point look-ups.
        """
        centre, ell, e1, e2 = screen_frame(self.scene)
        den = to_light @ ell  # cosine at the screen (it faces back along ell)
        t = np.divide(((centre - p) @ ell)[:, None], den, out=np.zeros(den.shape), where=den > 1e-9)
        x = p[:, None, :] + t[..., None] * to_light - centre
        a, b = x @ e1, x @ e2
        side = screen_side_mm(self.scene)
        seen = (t > 0) & (np.abs(a) <= side / 2) & (np.abs(b) <= side / 2)
        if self.engine.quality.prefilter and pdf is not None:
            k = self.engine.quality.lobe_samples
            area = np.divide(
                t * t, np.maximum(den, 1e-9) * k * pdf, out=np.full(t.shape, side**2), where=pdf > 0
            )
            width = np.minimum(np.sqrt(area), side)
            value = self.pattern.box_mean(a, b, width, width)
        else:
            value = self.pattern.lookup(a, b)
        return np.where(seen[..., None], value, 0.0) * (self.scene.irradiance / math.pi)

    def _screen(
        self, p: NDArray, v: NDArray, nrm: NDArray, alb: NDArray, key: int, lobes: int | None
    ) -> NDArray:
        m = self.mat
        k = len(self.points) if lobes is None else lobes
        if k not in self._points:
            self._points[k] = _hammersley(k)
        points = self._points[k]
        rng = np.random.default_rng([self.engine.seed, key])
        shift = rng.random((len(p), 2, 2))  # Cranley-Patterson rotations: specular, diffuse
        u = (points[None, :, :] + shift[:, None, 0, :]) % 1.0  # (N, K, 2)
        t1, t2 = _frame(nrm)
        basis = np.stack([t1, t2, nrm], axis=1)  # (N, 3, 3), rows are the frame's axes
        nv = _dot(nrm, v)
        # Specular: sample the microfacet normal h ~ D cos, reflect; weight s F G VH / (NV NH).
        hl = optics.sample_beckmann(u[..., 0], u[..., 1], m.m)
        hw = np.einsum("nkj,nji->nki", hl, basis)
        vh = np.einsum("nki,ni->nk", hw, v)
        to_l = 2 * vh[..., None] * hw - v[:, None, :]
        nl = np.einsum("nki,ni->nk", to_l, nrm)
        nh = hl[..., 2]
        fres = optics.fresnel_conductor(vh, m.n, m.k)
        nvk = np.broadcast_to(nv[:, None], nl.shape)
        if self.engine.g == "smith":
            g = optics.g_smith(nvk, nl, m.m)
        else:
            g = optics.g_vcavity(nh, nvk, nl, vh)
        wgt = m.s * fres * g * np.maximum(vh, 0) / (np.maximum(nvk, optics.COS_FLOOR) * nh)
        ok = (nl > 0) & (nvk > 0) & (vh > 0)
        # pdf of the reflected direction: D cos(th_h) / (4 V.h)
        d_h = optics.beckmann_d(nh, optics.tan2_half(np.array([0.0, 0.0, 1.0]), hl), m.m)
        pdf = d_h * nh / (4 * np.maximum(vh, optics.COS_FLOOR))
        spec = np.where(ok[..., None], wgt[..., None] * self._screen_radiance(p, to_l, pdf), 0.0)
        # Diffuse: cosine-weighted directions; the weight (1 - s) albedo cancels the pdf.
        ud = (points[None, :, :] + shift[:, None, 1, :]) % 1.0
        r, phi = np.sqrt(ud[..., 0]), 2 * np.pi * ud[..., 1]
        cl = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - ud[..., 0])], axis=-1)
        dl = np.einsum("nkj,nji->nki", cl, basis)
        diff = self._screen_radiance(p, dl, cl[..., 2] / math.pi) * ((1 - m.s) * alb)[:, None, None]
        total = (spec + diff).sum(axis=1) / k
        return np.where((nv > 0)[:, None], total, 0.0)
