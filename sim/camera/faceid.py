"""Face-id images: which face of a mesh each pixel of a pinhole camera sees.

The planner's coverage is checked against these, independently of its own ray casting. The
render uses pyrender's standard pipeline (headless EGL; set ``PYOPENGL_PLATFORM=egl``) with
flat, unlit per-face colours and the camera twin's conventions (sim/camera/mesh_scene.py):
poses are camera-to-part 4x4 transforms in mm, the camera frame is OpenCV's (x right, y down,
z forward), ``u = f x / z + cx`` with pixel centres at (col + 0.5, row + 0.5).

Ids are coded in 24-bit RGB as ``id + 1`` in the low 13 bits plus an 11-bit check word. pyrender
resolves its 4x multisampled buffer by averaging, so pixels on a face border hold mixtures of two
colours; the check word makes such mixtures decode as "no face" (-1) instead of as a third face.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np
import trimesh

ID_BITS = 13
MAX_FACES = (1 << ID_BITS) - 2  # ids 0..MAX_FACES; code 0 is the background
_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera axes -> OpenGL camera axes


def _check(code: np.ndarray) -> np.ndarray:
    return ((code * 2654435761) >> 7) & 0x7FF


def encode_ids(n: int) -> np.ndarray:
    """(n, 3) uint8 colours for face ids 0..n-1."""
    if n > MAX_FACES:
        raise ValueError(f"face-id coding holds {MAX_FACES} faces, the mesh has {n}")
    code = np.arange(1, n + 1, dtype=np.int64)
    word = code | (_check(code) << ID_BITS)
    return np.stack([(word >> 16) & 255, (word >> 8) & 255, word & 255], -1).astype(np.uint8)


def decode_ids(rgb: np.ndarray, n: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (H, W) int32 face ids, -1 for background or mixed border pixels."""
    rgb = rgb.astype(np.int64)
    word = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    code = word & ((1 << ID_BITS) - 1)
    ok = (code >= 1) & (code <= n) & ((word >> ID_BITS) == _check(code))
    return np.where(ok, code - 1, -1).astype(np.int32)


class FaceIdRenderer:
    """Renders face ids of one mesh for many camera poses (one GL context, reused).

    Construction does no GL work; the context opens on the first render and ``close`` frees it.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        width_px: int,
        height_px: int,
        focal_px: float,
        principal_px: tuple[float, float] | None = None,
        znear_mm: float = 1.0,
        zfar_mm: float = 10_000.0,
    ) -> None:
        self.mesh = mesh
        self.size = (int(width_px), int(height_px))
        self.focal_px = float(focal_px)
        self.principal_px = principal_px or (width_px / 2.0, height_px / 2.0)
        self.znear_mm, self.zfar_mm = znear_mm, zfar_mm
        self._renderer: Any = None
        self._scene: Any = None
        self._camera_node: Any = None

    def _open(self) -> None:
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        import pyrender

        tri = np.asarray(self.mesh.triangles, dtype=np.float64)
        n = len(tri)
        # every face gets its own three vertices, so a vertex colour is a face colour
        flat = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * n).reshape(n, 3), process=False)
        colours = np.repeat(encode_ids(n), 3, axis=0)
        alpha = np.full((3 * n, 1), 255, np.uint8)
        flat.visual = trimesh.visual.ColorVisuals(flat, vertex_colors=np.hstack([colours, alpha]))
        scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[1.0, 1.0, 1.0])
        scene.add(pyrender.Mesh.from_trimesh(flat, smooth=False))
        cx, cy = self.principal_px
        w, h = self.size
        cam = pyrender.IntrinsicsCamera(
            self.focal_px, self.focal_px, cx, h - cy, znear=self.znear_mm, zfar=self.zfar_mm
        )
        self._camera_node = scene.add(cam, pose=np.eye(4))
        self._scene = scene
        self._renderer = pyrender.OffscreenRenderer(w, h)

    def render(self, camera_to_part: np.ndarray) -> np.ndarray:
        """(H, W) int32 face ids seen from this pose; -1 where no face (or a mixed border)."""
        import pyrender

        if self._renderer is None:
            self._open()
        self._scene.set_pose(self._camera_node, np.asarray(camera_to_part, float) @ _GL_FROM_CV)
        flags = pyrender.RenderFlags.FLAT | pyrender.RenderFlags.SKIP_CULL_FACES
        with warnings.catch_warnings():
            # PyOpenGL 3.1.0 converts 8-bit read-backs with numpy's deprecated tostring()
            warnings.filterwarnings("ignore", r"tostring\(\) is deprecated", DeprecationWarning)
            rgb, _depth = self._renderer.render(self._scene, flags=flags)
        return decode_ids(np.asarray(rgb)[..., :3], len(self.mesh.faces))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.delete()
            self._renderer = None
            self._scene = None

    def __enter__(self) -> FaceIdRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def seen_faces(ids: np.ndarray, n_faces: int, min_pixels: int = 1) -> np.ndarray:
    """(n_faces,) bool: faces with at least ``min_pixels`` pixels in a face-id image."""
    counts = np.bincount(ids[ids >= 0].ravel(), minlength=n_faces)
    return counts >= min_pixels
