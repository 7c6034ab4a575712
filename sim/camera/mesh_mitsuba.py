"""Mitsuba 3 as the reference for a mesh scene lit by a pattern screen seen in reflection.

The same :class:`sim.camera.mesh_scene.MeshScene`, rendered by an independent path tracer (the
set-up of :mod:`sim.camera.mitsuba_engine`, docs/camera-physics.md "Mitsuba"):
- ``llvm_ad_rgb`` with Debian's libLLVM 19 (``DRJIT_LIBLLVM_PATH``), else ``scalar_rgb``.
- Camera: a perspective sensor at the scene's camera pose, its focal length and image size
  (principal point at the centre: other principal points are refused), box pixel filter.
- Part: the mesh as a PLY with face normals (or vertex normals where the part is smooth), a
  ``blendbsdf(weight=s, diffuse(albedo), roughconductor(beckmann, alpha=m, eta=n, k=k))``;
  Mitsuba's G is Smith's, so compare scenes with ``g="smith"``. Defects are not modelled here
  (no normal map on a mesh): compare defect-free parts.
- Screen: a one-sided rectangle with an ``area`` emitter whose radiance is the image x the
  screen's radiance (a bitmap, nearest: the LCD's sharp pixels), a ``null`` BSDF.
- ``path`` integrator with ``max_depth`` 2: the camera ray's hit and one reflection to the
  screen, as the twin's renderers compute (no interreflection), but with the part hiding the
  screen from itself where it does, which the twin's renderers do not model.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from sim.camera.mesh_scene import MeshScene
from sim.camera.mitsuba_engine import MitsubaEngine, _mitsuba


class MeshScreenMitsuba:
    """Renders a screen-lit :class:`MeshScene` with Mitsuba 3: ``spp`` samples per pixel."""

    def __init__(
        self,
        spp: int = 256,
        variant: str | None = None,
        seed: int = 0,
        crop: tuple[int, int, int, int] | None = None,
    ) -> None:
        """``crop`` (x, y, width, height): render only that window of the sensor (the film's
        crop), at the full image's pixel scale."""
        if spp < 1:
            raise ValueError(f"spp must be >= 1, got {spp}")
        self.crop = crop
        self.spp = spp
        self.variant = variant
        self.seed = seed
        self.variant_used: str | None = None

    def render(self, scene: MeshScene) -> NDArray[np.float32]:
        mi, self.variant_used = _mitsuba(self.variant)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "part.ply"
            trimesh.Trimesh(scene.part.vertices_mm, scene.part.faces, process=False).export(path)
            loaded = mi.load_dict(self.scene_dict(mi, scene, path))
        img = np.array(mi.render(loaded, seed=self.seed, spp=self.spp), dtype=np.float32)
        img = img[..., :3] * np.float32(scene.exposure)
        return np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)

    def scene_dict(self, mi: Any, scene: MeshScene, ply: Path) -> dict[str, Any]:
        if scene.screen is None:
            raise ValueError("MeshScreenMitsuba renders screen-lit scenes only")
        k = scene.intrinsics
        if abs(k.cx_px - k.width_px / 2) > 1e-6 or abs(k.cy_px - k.height_px / 2) > 1e-6:
            raise ValueError("Mitsuba's perspective sensor needs a centred principal point")
        pose = scene.camera_pose
        origin, forward, down = pose[:3, 3], pose[:3, 2], pose[:3, 1]
        fov_y = math.degrees(2 * math.atan(k.height_px / 2 / k.focal_px))
        T = mi.ScalarTransform4f
        m = scene.part.material
        film: dict[str, Any] = {
            "type": "hdrfilm",
            "width": k.width_px,
            "height": k.height_px,
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
        }
        if self.crop is not None:
            x, y, w, h = self.crop
            film.update(crop_offset_x=x, crop_offset_y=y, crop_width=w, crop_height=h)
        return {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": 2},
            "sensor": {
                "type": "perspective",
                "fov": fov_y,
                "fov_axis": "y",
                "near_clip": 1.0,
                "far_clip": 1e5,
                "to_world": T().look_at(
                    origin=origin.tolist(),
                    target=(origin + 300.0 * forward).tolist(),
                    up=(-down).tolist(),
                ),
                "film": film,
                "sampler": {"type": "multijitter", "sample_count": self.spp},
            },
            "part": {
                "type": "ply",
                "filename": str(ply),
                "face_normals": not scene.part.smooth,
                "bsdf": {
                    "type": "blendbsdf",
                    "weight": float(m.s),
                    "diffuse": {
                        "type": "diffuse",
                        "reflectance": {"type": "rgb", "value": m.albedo},
                    },
                    "specular": {
                        "type": "roughconductor",
                        "distribution": "beckmann",
                        "alpha": float(m.m),
                        "eta": {"type": "rgb", "value": float(m.n)},
                        "k": {"type": "rgb", "value": float(m.k)},
                    },
                },
            },
            "screen": self._screen(mi, scene),
        }

    @staticmethod
    def _screen(mi: Any, scene: MeshScene) -> dict[str, Any]:
        s = scene.screen
        assert s is not None
        w, h = s.size_mm
        ex, ey, ez = s.axes
        # the rectangle's local x, y span [-1, 1]: to the screen's x, y; its normal (local +z,
        # the side a one-sided area emitter lights) to the emitting side
        mat = np.eye(4)
        mat[:3, 0], mat[:3, 1], mat[:3, 2], mat[:3, 3] = ex * w / 2, ey * h / 2, ez, s.centre
        radiance = np.asarray(s.image, dtype=np.float64) * s.radiance
        # rows: Mitsuba's v = 0 is the rectangle's -y edge (the image's bottom); _bitmap flips
        tex = MitsubaEngine._bitmap(mi, radiance, "nearest")
        return {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f(mat.tolist()),
            "bsdf": {"type": "null"},
            "emitter": {"type": "area", "radiance": tex},
        }
