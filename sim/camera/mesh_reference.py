"""The vectorised numpy reference of the mesh renderer, for small images (tests, checks).

Same rays, same physics as shaders/mesh_camera_frag.glsl, computed independently: camera rays
cast against the mesh with embree (trimesh), the BRDF from :func:`sim.optics.cook_torrance`,
defect profiles from :func:`sim.camera.plate.height_and_gradient` in each defect's tangent
frame, the projector image integrated exactly (float64 summed-area table) over each
sub-sample's footprint, and shadows by a ray from the point to the projector (the GL renderer
uses a distance map instead, so the two differ only along shadow edges). float64 throughout.

A scene lit by a pattern screen (``scene.screen``) is shaded by :mod:`sim.screen_reflection`:
the reference integral (``screen_method="reference"``: ``Quality.lobe_samples`` x 4 lobe samples
and as many points on the screen per sub-sample) or the fast prefiltered method
(``screen_method="fast"``, what the GL renderer ports). The defects perturb the normal (and so
the mirrored ray) and change the albedo exactly as under the projector. Neither renderer lets
the part hide the screen from itself (no occlusion of reflected rays; Mitsuba has it, and
``sim.camera.screen_bench`` measures what that costs on the emblem).
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import NDArray
from trimesh.ray.ray_pyembree import RayMeshIntersector

from sim import optics
from sim import screen_prefilter as sp
from sim import screen_reflection as sr
from sim.camera import plate
from sim.camera.mesh_scene import (
    SAME_SURFACE_COS,
    SAME_SURFACE_MM,
    Intrinsics,
    MeshPart,
    MeshScene,
    defect_frame,
)
from sim.camera.quality import Quality, resolve
from sim.camera.scene import Defects

_SHADOW_EPS_MM = 1e-3  # shadow rays start this far off the surface (no self-hits)


def _dot(a: NDArray, b: NDArray) -> NDArray:
    return np.sum(a * b, axis=-1)


def _unit(a: NDArray) -> NDArray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def camera_rays(scene: MeshScene, n: int) -> tuple[NDArray, NDArray]:
    """Unit ray directions (H n, W n, 3) through the sub-sample centres, and the image points
    (H n, W n, 2) in supersampled pixels: sub-sample (a, b) of pixel (i, j) is the point
    (n i + a + 0.5, n j + b + 0.5) of the n-times-finer image."""
    k = scene.intrinsics.scaled(n)
    xs = np.arange(k.width_px) + 0.5
    ys = np.arange(k.height_px) + 0.5
    ij = np.stack(np.meshgrid(xs, ys), axis=-1)
    return _directions(scene.camera_pose, k, ij), ij


def _directions(pose: NDArray, k: Intrinsics, ij: NDArray) -> NDArray:
    d = np.concatenate([(ij - [k.cx_px, k.cy_px]) / k.focal_px, np.ones((*ij.shape[:-1], 1))], -1)
    return _unit(d @ pose[:3, :3].T)


def to_projector(scene: MeshScene, p: NDArray) -> tuple[NDArray, NDArray]:
    """Projector image coordinates (..., 2) of part-frame points, and their depth z."""
    proj = scene.the_projector()
    pose = proj.pose
    k = proj.intrinsics
    q = (p - pose[:3, 3]) @ pose[:3, :3]
    z = q[..., 2]
    zs = np.where(z > 1e-9, z, 1e-9)[..., None]
    return k.focal_px * q[..., :2] / zs + [k.cx_px, k.cy_px], z


class ProjectorImage:
    """The projector's image as light: point look-ups and exact box means (float64)."""

    def __init__(self, image: NDArray) -> None:
        self.values = np.asarray(image, dtype=np.float64)
        self.h, self.w = self.values.shape[:2]
        sat = np.zeros((self.h + 1, self.w + 1, 3))
        sat[1:, 1:] = self.values.cumsum(0).cumsum(1)
        self.sat = sat

    def point(self, uv: NDArray) -> NDArray:
        u, v = uv[..., 0], uv[..., 1]
        inside = (u >= 0) & (v >= 0) & (u < self.w) & (v < self.h)
        c = np.clip(np.floor(u), 0, self.w - 1).astype(np.intp)
        r = np.clip(np.floor(v), 0, self.h - 1).astype(np.intp)
        return np.where(inside[..., None], self.values[r, c], 0.0)

    def _integral(self, x: NDArray, y: NDArray) -> NDArray:
        c0 = np.minimum(np.floor(x), self.w - 1).astype(np.intp)
        r0 = np.minimum(np.floor(y), self.h - 1).astype(np.intp)
        fx, fy = (x - c0)[..., None], (y - r0)[..., None]
        s = self.sat
        top = s[r0, c0] * (1 - fx) + s[r0, c0 + 1] * fx
        bot = s[r0 + 1, c0] * (1 - fx) + s[r0 + 1, c0 + 1] * fx
        return top * (1 - fy) + bot * fy

    def box(self, uv: NDArray, hw: NDArray) -> NDArray:
        """Mean over the box uv +- hw; the part outside the image contributes no light."""
        thin = (hw[..., 0] < 1e-6) | (hw[..., 1] < 1e-6)
        x0 = np.clip(uv[..., 0] - hw[..., 0], 0, self.w)
        x1 = np.clip(uv[..., 0] + hw[..., 0], 0, self.w)
        y0 = np.clip(uv[..., 1] - hw[..., 1], 0, self.h)
        y1 = np.clip(uv[..., 1] + hw[..., 1], 0, self.h)
        total = (
            self._integral(x1, y1)
            - self._integral(x0, y1)
            - self._integral(x1, y0)
            + self._integral(x0, y0)
        )
        area = np.maximum(4 * hw[..., 0] * hw[..., 1], 1e-300)[..., None]
        empty = ((x1 <= x0) | (y1 <= y0))[..., None]
        mean = np.where(empty, 0.0, np.clip(total, 0, None) / area)
        return np.where(thin[..., None], self.point(uv), mean)


def perturbed_normals(
    part: MeshPart, p: NDArray, ng: NDArray, ns: NDArray
) -> tuple[NDArray, NDArray]:
    """Shading normals with every defect's analytic gradient applied, and the colour mask."""
    g = np.zeros_like(p)
    colour = np.zeros(p.shape[:-1], dtype=bool)
    for d in part.defects:
        t1, t2, n = defect_frame(part, d)
        e = p - np.asarray(d.centre_mm)
        same = (_dot(ng, n) >= SAME_SURFACE_COS) & (np.abs(e @ n) <= SAME_SURFACE_MM)
        along, across = e @ t1, e @ t2
        if d.kind == "colour":
            colour |= same & (np.maximum(np.abs(along), np.abs(across)) < d.size_mm / 2)
            continue
        one = Defects(kind=d.kind, size_mm=d.size_mm, positions_mm=((0.0, 0.0),))
        _, g_across, g_along = plate.height_and_gradient(one, 0.0, across, along)
        g += np.where(same[..., None], g_across[..., None] * t2 + g_along[..., None] * t1, 0.0)
    g -= _dot(g, ns)[..., None] * ns
    return _unit(ns - g), colour


class NumpyMeshRenderer:
    """The reference: ``render(scene)`` -> float32 (H, W, 3), ``face_ids(scene)`` -> int32."""

    def __init__(
        self,
        quality: str | Quality = "standard",
        screen_method: str = "reference",
        screen_samples: int | None = None,
        seed: int = 0,
    ) -> None:
        self.quality = resolve(quality)
        if screen_method not in ("reference", "fast"):
            raise ValueError(f"screen_method: 'reference' or 'fast', got {screen_method!r}")
        self.screen_method = screen_method
        self.screen_samples = screen_samples or 4 * self.quality.lobe_samples
        self.seed = seed

    @staticmethod
    def _cast(part: MeshPart, origin: NDArray, dirs: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """(ray index, face index, hit point) of the first hit of each ray that hits."""
        flat = dirs.reshape(-1, 3)
        origins = np.broadcast_to(origin, flat.shape)
        rmi = RayMeshIntersector(part.mesh)
        loc, ray, tri = rmi.intersects_location(origins, flat, multiple_hits=False)
        return ray, tri, loc

    def face_ids(self, scene: MeshScene) -> NDArray:
        dirs, _ = camera_rays(scene, 1)
        ray, tri, _ = self._cast(scene.part, scene.camera_pose[:3, 3], dirs)
        out = np.full(dirs.shape[:2], -1, np.int32).reshape(-1)
        out[ray] = tri
        return out.reshape(dirs.shape[:2])

    def render(self, scene: MeshScene) -> NDArray:
        n = self.quality.supersample
        part = scene.part
        mesh: trimesh.Trimesh = part.mesh
        dirs, ij = camera_rays(scene, n)
        hs, ws = dirs.shape[:2]
        cam = scene.camera_pose[:3, 3]
        ray, tri, p = self._cast(part, cam, dirs)
        rad = np.zeros((hs * ws, 3))
        if len(ray):
            rad[ray] = self._shade(scene, mesh, p, tri, ij.reshape(-1, 2)[ray], n)
        img = rad.reshape(hs // n, n, ws // n, n, 3).mean(axis=(1, 3))
        return np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)

    def _shade(
        self, scene: MeshScene, mesh: trimesh.Trimesh, p: NDArray, tri: NDArray, ij: NDArray, n: int
    ) -> NDArray:
        part = scene.part
        ng = np.asarray(mesh.face_normals)[tri]
        if part.smooth:
            bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], p)
            vn = np.asarray(mesh.vertex_normals)[part.faces[tri]]
            ns = _unit(np.einsum("ij,ijk->ik", bary, vn))
        else:
            ns = ng
        if scene.screen is not None:
            return self._shade_screen(scene, p, tri, ng, ns)
        proj = scene.the_projector()
        cam = scene.camera_pose[:3, 3]
        proj_pos = proj.pose[:3, 3]
        view = _unit(cam - p)
        to_p = proj_pos - p
        dist = np.linalg.norm(to_p, axis=-1)
        light_dir = to_p / dist[:, None]
        uv, z = to_projector(scene, p)
        ok = (_dot(ng, view) > 0) & (_dot(ng, light_dir) > 0) & (z > 0)
        ok &= ~self._shadowed(part, p, ng, light_dir, dist)
        normal, colour = perturbed_normals(part, p, ng, ns)
        pimg = ProjectorImage(proj.image)
        if self.quality.prefilter:
            light = pimg.box(uv, self._footprint(scene, p, ng, ij, n))
        else:
            light = pimg.point(uv)
        m = part.material
        albedo = np.where(colour, m.defect_albedo, m.albedo)
        f = optics.cook_torrance(
            normal, light_dir, view, n=m.n, k=m.k, m=m.m, s=m.s, albedo=albedo, g=scene.g
        )
        cos = np.maximum(_dot(normal, light_dir), 0)
        gain = scene.irradiance * proj.brightness * scene.exposure
        e = gain * (scene.reference_mm / dist) ** 2
        return np.where(ok[:, None], (f * cos * e)[:, None] * light, 0.0)

    def _shade_screen(
        self, scene: MeshScene, p: NDArray, tri: NDArray, ng: NDArray, ns: NDArray
    ) -> NDArray:
        """Radiance x exposure of sub-samples lit by the scene's screen (seen in reflection)."""
        part, screen = scene.part, scene.screen
        assert screen is not None
        view = _unit(scene.camera_pose[:3, 3] - p)
        normal, colour = perturbed_normals(part, p, ng, ns)
        m = part.material
        albedo = np.where(colour, m.defect_albedo, m.albedo)
        if self.screen_method == "fast":
            # the cells' vector irradiance interpolated from the face's corners, as in GL
            mesh = part.mesh
            bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], p)
            grid = sp.RENDER_GRID
            corners = sp.cell_vectors(
                part.vertices_mm[part.faces[tri]].reshape(-1, 3), screen, grid
            )
            phi = np.einsum("nk,nkci->nci", bary, corners.reshape(len(p), 3, *corners.shape[1:]))
            rad = sp.prefiltered_radiance(
                p, normal, view, screen, m, albedo=albedo, g=scene.g, vectors=phi, grid=grid
            )
        else:
            rad = sr.reflected_radiance(
                p, normal, view, screen, m, self.screen_samples, albedo=albedo, g=scene.g,
                seed=self.seed,
            )  # fmt: skip
        seen = (_dot(ng, view) > 0)[:, None]
        return np.where(seen, rad * scene.exposure, 0.0)

    @staticmethod
    def _shadowed(part: MeshPart, p: NDArray, ng: NDArray, to_l: NDArray, dist: NDArray):
        rmi = RayMeshIntersector(part.mesh)
        start = p + _SHADOW_EPS_MM * ng
        loc, ray, _ = rmi.intersects_location(start, to_l, multiple_hits=False)
        out = np.zeros(len(p), dtype=bool)
        if len(ray):
            t = np.linalg.norm(loc - start[ray], axis=-1)
            out[ray] = t < dist[ray] - _SHADOW_EPS_MM
        return out

    @staticmethod
    def _footprint(scene: MeshScene, p: NDArray, ng: NDArray, ij: NDArray, n: int) -> NDArray:
        """Half extents (..., 2) in projector pixels of each sub-sample's footprint: its edge
        midpoints (+- half a sub-sample in x and y) on the tangent plane, mapped into the
        projector image; the axis-aligned hull of the parallelogram they span."""
        k = scene.intrinsics.scaled(n)
        cam = scene.camera_pose[:3, 3]
        ends = []
        for off in ((-0.5, 0.0), (0.5, 0.0), (0.0, -0.5), (0.0, 0.5)):
            d = _directions(scene.camera_pose, k, ij + off)
            dn = _dot(d, ng)
            safe = np.where(np.abs(dn) < 1e-12, 1e-12, dn)
            t = _dot(p - cam, ng) / safe
            ends.append(cam + t[:, None] * d)
        uv = [to_projector(scene, e)[0] for e in ends]
        dx, dy = uv[1] - uv[0], uv[3] - uv[2]
        return 0.5 * (np.abs(dx) + np.abs(dy))
