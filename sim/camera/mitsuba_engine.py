"""Mitsuba 3 reference engine: the same Scene, rendered by an independent path tracer.

Set-up (docs/camera-physics.md, "Mitsuba"):
- Variant ``llvm_ad_rgb`` with Debian's libLLVM 19 (``DRJIT_LIBLLVM_PATH``; bookworm's LLVM 15
  aborts inside Dr.Jit), falling back to ``scalar_rgb``. ``DRJIT_CACHE_DIR`` defaults to the
  repository's .cache/drjit. Both are set only if unset, before the first import of Mitsuba,
  which happens at the first render (construction does no I/O and imports nothing heavy).
- Camera: a perspective sensor with the pose and focal length of :func:`sim.camera.plate.camera`
  (same image size, principal point at the centre), a box pixel filter (the pixel's area, as
  the fast engines integrate it), ``spp`` multi-jittered samples per pixel.
- Plate: a rectangle with ``blendbsdf(weight=s, diffuse, roughconductor(beckmann, alpha=m,
  eta=n, k=k))`` (k = 0 gives the dielectric's Fresnel); Mitsuba's G is Smith's, so compare with
  ``NumpyEngine(g="smith")``. Crater and crack plates add a ``normalmap`` (the analytic normals
  of :mod:`sim.camera.plate` on a fine texel grid): Mitsuba checks the cheap path; the full
  (parallax) path is checked against the numpy engine's own ray marching only.
- Projector: the collimated light is a ``directional`` emitter of the scene's irradiance; the
  pattern, which lies on the plate's plane, multiplies both BSDF lobes as a texture (the
  diffuse reflectance is albedo x pattern, the conductor's specular_reflectance is the pattern),
  which is the same product f x E x pattern as the fast engines compute.
- Screen: a one-sided rectangular ``area`` emitter with the pattern as radiance texture
  (irradiance x value / pi), a ``null`` BSDF so that camera rays pass through its back, and the
  ``path`` integrator (direct light only: max_depth 3 counts the null crossing).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sim.camera import plate
from sim.camera.numpy_engine import screen_frame, screen_pattern, screen_side_mm
from sim.camera.scene import Scene

LLVM_PATH = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
_REPO = Path(__file__).resolve().parents[2]
_VARIANTS = ("llvm_ad_rgb", "scalar_rgb")
# Texels per pattern region for the plate's albedo x pattern texture (nearest look-ups), and
# per mm for the normal map (bilinear; a 0.1 mm crack gets 10 texels across).
_TEXELS_PER_REGION_MIN_MM = 0.05
_NORMAL_TEXELS_PER_MM = 100


def _mitsuba(variant: str | None) -> tuple[Any, str]:
    """Import Mitsuba with the environment it needs; return the module and the variant set."""
    os.environ.setdefault("DRJIT_CACHE_DIR", str(_REPO / ".cache" / "drjit"))
    if Path(LLVM_PATH).exists():
        os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM_PATH)
    import mitsuba as mi

    tried = [variant] if variant else list(_VARIANTS)
    errors = []
    for v in tried:
        try:
            mi.set_variant(v)
            return mi, v
        except (ImportError, AttributeError, RuntimeError) as exc:
            errors.append(f"{v}: {exc}")
    raise RuntimeError("no usable Mitsuba variant: " + "; ".join(errors))


class MitsubaEngine:
    """Renders a :class:`Scene` with Mitsuba 3 (implements ``Engine``); ``spp`` samples per
    pixel, ``variant`` None for llvm_ad_rgb with scalar_rgb fallback. ``seed`` fixes the
    sampler, so a render is reproducible."""

    def __init__(self, spp: int = 256, variant: str | None = None, seed: int = 0) -> None:
        if spp < 1:
            raise ValueError(f"spp must be >= 1, got {spp}")
        self.spp = spp
        self.variant = variant
        self.seed = seed
        self.variant_used: str | None = None

    def render(self, scene: Scene) -> NDArray[np.float32]:
        mi, self.variant_used = _mitsuba(self.variant)
        loaded = mi.load_dict(self.scene_dict(mi, scene))
        img = np.array(mi.render(loaded, seed=self.seed, spp=self.spp), dtype=np.float32)
        img = img[..., :3] * np.float32(scene.exposure)
        return np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)

    # ---------------------------------------------------------------------- scene building

    def scene_dict(self, mi: Any, scene: Scene) -> dict[str, Any]:
        cam = plate.camera(scene)
        T = mi.ScalarTransform4f
        fov_y = math.degrees(2 * math.atan(cam.height_px / 2 / cam.focal_px))
        # Aim at the plate's centre, 300 mm away, not at a point 1 mm ahead: look_at runs in
        # float32, where origin + forward loses ~1e-5 of the direction to rounding (a 0.5 um
        # misaim on the plate, which moved the craters' glints by 0.007 px against the fast
        # engines and cost 3 points of rel RMSE at 15 px/mm off-specular).
        target = cam.origin_mm + scene.camera_distance_mm * cam.forward
        d: dict[str, Any] = {
            "type": "scene",
            "sensor": {
                "type": "perspective",
                "fov": fov_y,
                "fov_axis": "y",
                "near_clip": 1.0,
                "far_clip": 1e5,
                "to_world": T().look_at(
                    origin=cam.origin_mm.tolist(), target=target.tolist(), up=cam.up.tolist()
                ),
                "film": {
                    "type": "hdrfilm",
                    "width": cam.width_px,
                    "height": cam.height_px,
                    "rfilter": {"type": "box"},
                    "pixel_format": "rgb",
                },
                "sampler": {"type": "multijitter", "sample_count": self.spp},
            },
            "plate": {
                "type": "rectangle",
                "to_world": T().scale([scene.plate_mm / 2, scene.plate_mm / 2, 1.0]),
                "bsdf": self._plate_bsdf(mi, scene),
            },
        }
        if scene.emitter == "projector":
            ell = plate.light_direction(scene)
            d["integrator"] = {"type": "direct"}
            d["light"] = {
                "type": "directional",
                "direction": (-ell).tolist(),
                "irradiance": {"type": "rgb", "value": float(scene.irradiance)},
            }
        else:
            d["integrator"] = {"type": "path", "max_depth": 3}
            d["screen"] = self._screen(mi, scene)
        return d

    @staticmethod
    def _bitmap(mi: Any, data: NDArray, filter_type: str) -> dict[str, Any]:
        # Mitsuba's texture row 0 is v = 0, the rectangle's -y edge: flip our top-first rows.
        arr = np.ascontiguousarray(data[::-1], dtype=np.float32)
        return {
            "type": "bitmap",
            "data": mi.TensorXf(arr),
            "raw": True,
            "filter_type": filter_type,
            "wrap_mode": "clamp",
        }

    def _plate_textures(self, scene: Scene) -> tuple[NDArray, NDArray]:
        """Pattern and albedo x pattern on a texel grid over the plate (top row first)."""
        lt = scene.lighting
        per = max(1, round(lt.rog_mm / _TEXELS_PER_REGION_MIN_MM))
        n = max(1, round(scene.plate_mm / (lt.rog_mm / per)))
        c = (np.arange(n) + 0.5) / n * scene.plate_mm - scene.plate_mm / 2
        xx, yy = np.meshgrid(c, -c)  # row 0 at +y
        if scene.emitter == "projector":
            pattern = plate.plate_pattern(scene).lookup(xx, yy)
        else:
            pattern = np.ones((n, n, 3))
        alb = plate.albedo(scene, xx, yy)
        return pattern, pattern * alb[..., None]

    def _plate_bsdf(self, mi: Any, scene: Scene) -> dict[str, Any]:
        m = scene.material
        pattern, diffuse = self._plate_textures(scene)
        bsdf: dict[str, Any] = {
            "type": "blendbsdf",
            "weight": float(m.s),
            "diffuse": {"type": "diffuse", "reflectance": self._bitmap(mi, diffuse, "nearest")},
            "specular": {
                "type": "roughconductor",
                "distribution": "beckmann",
                "alpha": float(m.m),
                "eta": {"type": "rgb", "value": float(m.n)},
                "k": {"type": "rgb", "value": float(m.k)},
                "specular_reflectance": self._bitmap(mi, pattern, "nearest"),
            },
        }
        if not plate.has_relief(scene.defects):
            return bsdf
        n = max(2, round(scene.plate_mm * _NORMAL_TEXELS_PER_MM))
        c = (np.arange(n) + 0.5) / n * scene.plate_mm - scene.plate_mm / 2
        xx, yy = np.meshgrid(c, -c)
        nrm = plate.normal(scene.defects, scene.plate_mm, xx, yy)
        # The rectangle's shading frame is (x, y, z) itself: store (n + 1) / 2.
        return {
            "type": "normalmap",
            "normalmap": self._bitmap(mi, (nrm + 1) / 2, "bilinear"),
            "bsdf": bsdf,
        }

    def _screen(self, mi: Any, scene: Scene) -> dict[str, Any]:
        centre, ell, e1, e2 = screen_frame(scene)
        half = screen_side_mm(scene) / 2
        # Local x -> -e1, y -> e2, so the emitting side (local +z) faces the plate (-ell).
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = -e1 * half, e2 * half, -ell, centre
        n = max(2, min(4096, round(2 * half / scene.lighting.rog_mm) * 4))
        u = (np.arange(n) + 0.5) / n
        a = -(2 * u - 1) * half  # texture column -> screen coordinate along e1
        b = (2 * u - 1) * half  # texture row (v) -> along e2
        aa, bb = np.meshgrid(a, b)
        radiance = screen_pattern(scene).lookup(aa, bb) * (scene.irradiance / math.pi)
        tex = self._bitmap(mi, radiance[::-1], "nearest")  # rows here already run with v
        return {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f(m.tolist()),
            "bsdf": {"type": "null"},
            "emitter": {"type": "area", "radiance": tex},
        }
