"""What the mesh renderer's GL passes are fed, computed in numpy: clip matrices from OpenCV
intrinsics, depth ranges, per-face vertex data, the projector image's tables, the shadow map's
optics; and the EGL clean-up that spares other users of the display."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from sim.camera.mesh_scene import Intrinsics, MeshPart

SHADOW_MAP_PX = 2048


def release_context(platform: Any) -> None:
    """Destroy our EGL context only. pyrender's ``EGLPlatform.delete_context`` also calls
    eglTerminate on the display, which is shared by every EGL user of the process (the plate
    engine, the planner's face-id renderer, another camera), so it would end their contexts."""
    from OpenGL import EGL

    display, ctx = platform._egl_display, platform._egl_context
    if display is None:
        return
    with contextlib.suppress(Exception):
        EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        if ctx is not None:
            EGL.eglDestroyContext(display, ctx)
    platform._egl_context = None
    platform._egl_display = None


def clip_matrix(intr: Intrinsics, pose: np.ndarray, near_mm: float, far_mm: float) -> np.ndarray:
    """Part frame to OpenGL clip space for a device with OpenCV intrinsics at ``pose``: image
    row 0 (top) maps to NDC y = +1, so the framebuffer's bottom row is the image's last row."""
    w, h, f = intr.width_px, intr.height_px, intr.focal_px
    n, fa = near_mm, far_mm
    proj = np.array(
        [
            [2 * f / w, 0, 2 * intr.cx_px / w - 1, 0],
            [0, -2 * f / h, 1 - 2 * intr.cy_px / h, 0],
            [0, 0, (fa + n) / (fa - n), -2 * fa * n / (fa - n)],
            [0, 0, 1, 0],
        ]
    )
    return proj @ np.linalg.inv(pose)


def depth_range(part: MeshPart, pose: np.ndarray) -> tuple[float, float]:
    """Near and far planes that hold the part's bounding sphere, seen from ``pose``."""
    lo, hi = part.vertices_mm.min(0), part.vertices_mm.max(0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2 + 1e-3
    z = float(np.dot(centre - pose[:3, 3], pose[:3, 2]))
    return max(z - radius, 1e-2 * max(radius, 1.0)), max(z + radius, 1.0) * 1.01 + 1.0


def expanded_vertices(part: MeshPart) -> np.ndarray:
    """(3 F, 9) float32: position, shading normal, face normal for each face's three corners."""
    mesh = part.mesh
    tri = part.vertices_mm[part.faces].reshape(-1, 3)
    fn = np.repeat(mesh.face_normals, 3, axis=0)
    sn = mesh.vertex_normals[part.faces].reshape(-1, 3) if part.smooth else fn
    return np.ascontiguousarray(np.hstack([tri, sn, fn]), dtype=np.float32)


def image_tables(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The projector image as RGBA, its mean, and the summed-area table of (image - mean)."""
    h, w, _ = image.shape
    rgba = np.zeros((h, w, 4), np.float32)
    rgba[..., :3] = image
    mean = image.reshape(-1, 3).astype(np.float64).mean(0)
    sat = np.zeros((h + 1, w + 1, 4), np.float64)
    sat[1:, 1:, :3] = (image - mean).cumsum(0).cumsum(1)
    return rgba, mean.astype(np.float32), sat.astype(np.float32)


def shadow_intrinsics(proj: Intrinsics, max_px: int = SHADOW_MAP_PX) -> Intrinsics:
    """The projector's optics at the distance map's resolution (at most ``max_px`` a side)."""
    scale = min(1.0, max_px / max(proj.width_px, proj.height_px))
    if scale == 1.0:
        return proj
    w = max(1, round(proj.width_px * scale))
    h = max(1, round(proj.height_px * scale))
    return Intrinsics(w, h, proj.focal_px * w / proj.width_px, proj.cx_px * w / proj.width_px,
                      proj.cy_px * h / proj.height_px)  # fmt: skip
