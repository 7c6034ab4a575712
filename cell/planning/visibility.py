"""What each candidate viewpoint inspects: per face, visible, in the field of view, lit by the
projector, and admissible for the study at the scale the camera reaches there.

Camera model (the camera twin's pinhole conventions): the camera sits at ``standoff_mm`` from the
part frame's origin looking at it, with a constant focal length chosen so that the scale at the
origin, perpendicular to the optical axis, is the recipe's ``px_per_mm``:
``focal_px = px_per_mm * standoff_mm``; the principal point is the sensor centre; pixel (i, j)
has its centre at (i + 0.5, j + 0.5). The camera frame is x right, y down the image, z forward
(the TCP frame of :class:`cell.geometry.layout.CellLayout`). A face at depth z along the axis is seen
at ``focal_px / z`` px/mm: the "scale the camera reaches on that face" looked up in the study.

Lighting: the projector rides on the same tool at ``projector_offset_mm`` in the camera frame,
so the lighting angle of a face is the angle between its normal and the direction from the face
to the projector; it follows from the cell's geometry and is never chosen. The study's light
lies in the plane of incidence opposite the camera; in the cell it may lie off that plane, and the
planner uses the two polar angles (viewing and lighting) as the study defines them. A study run
with lighting angles on the camera's side too (negative ``light_deg``, ``cell study run
--light-deg=-90:90:10``) tells the two apart: there a face whose projector lies on the camera's
side of its normal (the directions to both, projected on the face's plane, point the same way)
is looked up at minus its lighting angle. With the paper's study (0..90 only) every face is
looked up at the opposite-side angle, the near-mirror approximation of docs/planning.md.

A face counts as inspected when all of these hold (each kept as its own mask for diagnosis):
front-facing (view angle < 90 deg), all three vertices project inside the sensor, the centroid
and three interior points see the camera unoccluded by the part (ray casting, embree), the same
points see the projector unoccluded and face it, and the success map at (scale, view, light)
reaches chi.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import trimesh

from cell.planning.admissible import SuccessMap
from cell.planning.parts import Part

PoseFn = Callable[[float, float, float], np.ndarray]
"""(yaw_deg, pitch_deg, standoff_mm) -> 4x4 camera-to-part transform (mm; camera x right, y down,
z forward)."""

# interior sample points of a face: the centroid and half-way from it to each vertex
_SAMPLE_WEIGHTS = np.array(
    [[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]
)
_RAY_EPS_MM = 1e-3


class PairRule(Protocol):
    """A face's admissibility from the physics of its geometry (injected by the composition
    root: :func:`cell.compose.planner.planner_physics`, sim/admissibility.py). Called once with
    every (face, view) pair that is seen and lit: centroids (N, 3), normals (N, 3), the camera
    pose of each pair (N, 4, 4), the focal length [px] and the light's position (N, 3), all in
    the part frame [mm]; returns (admissible (N,) bool, combined success (N,) float)."""

    label: str
    defects: tuple[str, ...]
    aggregate: str

    def __call__(
        self,
        centroid: np.ndarray,
        normal: np.ndarray,
        camera_to_part: np.ndarray,
        focal_px: float,
        light_mm: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Rig:
    """The camera and projector as the planner sees them (lengths in mm). The light rides on the
    tool at ``projector_offset_mm`` in the camera frame, or (``light_in_part_mm`` set) stands
    fixed in the cell at that point of the part frame."""

    standoff_mm: float = 300.0
    px_per_mm: float = 15.0
    sensor_px: tuple[int, int] = (2448, 2048)  # width, height (a 5 MP inspection camera)
    projector_offset_mm: tuple[float, float, float] = (60.0, 0.0, 0.0)  # camera frame
    roi_margin_px: int = 8
    roi_align_px: int = 8
    light_in_part_mm: tuple[float, float, float] | None = None

    def light_position(self, camera_to_part: np.ndarray) -> np.ndarray:
        """Where the light is for a camera pose (part frame, mm)."""
        if self.light_in_part_mm is not None:
            return np.asarray(self.light_in_part_mm, float)
        return camera_to_part[:3, :3] @ np.asarray(self.projector_offset_mm) + camera_to_part[:3, 3]

    @property
    def focal_px(self) -> float:
        return self.px_per_mm * self.standoff_mm

    @property
    def principal_px(self) -> tuple[float, float]:
        return self.sensor_px[0] / 2.0, self.sensor_px[1] / 2.0


@dataclass(frozen=True)
class Viewpoint:
    yaw_deg: float
    pitch_deg: float
    camera_to_part: np.ndarray  # (4, 4)

    @property
    def position_mm(self) -> np.ndarray:
        return self.camera_to_part[:3, 3]


def candidate_grid(step_deg: float = 10.0, limit_deg: float = 80.0) -> list[tuple[float, float]]:
    """(yaw, pitch) on a square grid, yaw-major, -limit..limit inclusive."""
    n = round(limit_deg / step_deg)
    vals = [float(k * step_deg) for k in range(-n, n + 1)]
    return [(y, p) for y in vals for p in vals]


def viewpoints(
    grid: Sequence[tuple[float, float]], pose_fn: PoseFn, standoff_mm: float
) -> list[Viewpoint]:
    return [Viewpoint(y, p, np.asarray(pose_fn(y, p, standoff_mm), float)) for y, p in grid]


@dataclass
class Visibility:
    """Per candidate (rows) and face (columns). ``inspected`` is what the planner covers."""

    viewpoints: list[Viewpoint]
    front: np.ndarray
    in_fov: np.ndarray
    visible: np.ndarray
    lit: np.ndarray
    admissible: np.ndarray
    inspected: np.ndarray
    scale_px_per_mm: np.ndarray  # float32
    view_deg: np.ndarray  # float32
    light_deg: np.ndarray  # float32
    stats: dict[str, float] = field(default_factory=dict)
    success: np.ndarray | None = None  # float32 (C, F): the physics rule's combined rate


def project(rig: Rig, camera_to_part: np.ndarray, points_mm: np.ndarray) -> np.ndarray:
    """(N, 3) part-frame points -> (N, 3) of pixel u, v and depth z (mm)."""
    part_to_cam = np.linalg.inv(camera_to_part)
    p = points_mm @ part_to_cam[:3, :3].T + part_to_cam[:3, 3]
    z = p[:, 2]
    cx, cy = rig.principal_px
    with np.errstate(divide="ignore", invalid="ignore"):
        u = rig.focal_px * p[:, 0] / z + cx
        v = rig.focal_px * p[:, 1] / z + cy
    return np.column_stack([u, v, z])


def _signed_light(
    normals: np.ndarray, to_cam: np.ndarray, to_proj: np.ndarray, light_deg: np.ndarray
) -> np.ndarray:
    """The study's lighting angle of each face: negative where the projector is on the camera's
    side of the normal (their directions' components in the face's plane point the same way)."""
    tc = to_cam - np.einsum("ij,ij->i", to_cam, normals)[:, None] * normals
    tp = to_proj - np.einsum("ij,ij->i", to_proj, normals)[:, None] * normals
    same = np.einsum("ij,ij->i", tc, tp) > 0.0
    return np.where(same, -light_deg, light_deg)


def _angle_deg(normals: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals, dirs), -1.0, 1.0)))


def _unoccluded(
    rays: trimesh.ray.ray_pyembree.RayMeshIntersector,
    points: np.ndarray,  # (K, S, 3)
    normals: np.ndarray,  # (K, 3)
    target: np.ndarray,  # (3,)
) -> np.ndarray:
    """(K,) True where every sample point of a face sees ``target`` without hitting the part."""
    k, s = points.shape[:2]
    if k == 0:
        return np.zeros(0, bool)
    origins = points + normals[:, None, :] * _RAY_EPS_MM
    d = target[None, None, :] - origins
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    # the target is outside the part, so any hit along the ray lies between the face and it
    hit = rays.intersects_any(origins.reshape(-1, 3), d.reshape(-1, 3))
    return np.asarray(~np.asarray(hit).reshape(k, s).any(axis=1))


def evaluate(
    part: Part,
    views: Sequence[Viewpoint],
    rig: Rig,
    success: SuccessMap | None,
    chi: float,
    physics: PairRule | None = None,
    *,
    need_lit: bool = True,
) -> Visibility:
    """The masks of every candidate. Admissible by ``physics`` where given (every seen and lit
    pair in one call), else by the success map. ``need_lit=False`` (the paper's rule: a face is
    admissible by its viewing angle and scale alone) does not ask that the light reach it."""
    mesh = part.mesh
    tri = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    centroids = tri.mean(axis=1)
    samples = np.einsum("sk,fkd->fsd", _SAMPLE_WEIGHTS, tri)  # (F, 4, 3)
    rays = trimesh.ray.ray_pyembree.RayMeshIntersector(mesh)
    c, f = len(views), len(tri)
    masks = {k: np.zeros((c, f), bool) for k in ("front", "fov", "vis", "lit", "adm")}
    scale = np.full((c, f), np.nan, np.float32)
    view_a = np.full((c, f), np.nan, np.float32)
    light_a = np.full((c, f), np.nan, np.float32)
    w, h = rig.sensor_px
    if success is None and physics is None:
        raise ValueError("evaluate needs a success map or a physics rule")
    same_side = bool(
        success is not None and len(success.light_deg) and float(np.min(success.light_deg)) < 0.0
    )
    for i, vp in enumerate(views):
        cam = vp.position_mm
        proj_pos = rig.light_position(vp.camera_to_part)
        to_cam = cam - centroids
        to_cam /= np.linalg.norm(to_cam, axis=1, keepdims=True)
        va = _angle_deg(normals, to_cam)
        front = va < 90.0
        uvz = project(rig, vp.camera_to_part, tri.reshape(-1, 3)).reshape(f, 3, 3)
        inside = (uvz[..., 2] > 0) & (uvz[..., 0] >= 0) & (uvz[..., 0] <= w)
        inside &= (uvz[..., 1] >= 0) & (uvz[..., 1] <= h)
        fov = inside.all(axis=1)
        vis = np.zeros(f, bool)
        cand = np.flatnonzero(front & fov & part.inspectable)
        vis[cand] = _unoccluded(rays, samples[cand], normals[cand], cam)
        to_proj = proj_pos - centroids
        to_proj /= np.linalg.norm(to_proj, axis=1, keepdims=True)
        la = _angle_deg(normals, to_proj)
        lookup = _signed_light(normals, to_cam, to_proj, la) if same_side else la
        lit = np.zeros(f, bool)
        if need_lit:
            cand = np.flatnonzero(vis & (la < 90.0))
            lit[cand] = _unoccluded(rays, samples[cand], normals[cand], proj_pos)
        else:
            lit = vis.copy()
        depth = project(rig, vp.camera_to_part, centroids)[:, 2]
        sc = rig.focal_px / np.where(depth > 0, depth, np.inf)
        if success is not None and physics is None:
            adm = success.admissible(sc, va, lookup, chi) & front
        else:
            adm = np.zeros(f, bool)  # filled below, for the seen and lit pairs at once
        masks["front"][i], masks["fov"][i], masks["vis"][i] = front, fov, vis
        masks["lit"][i], masks["adm"][i] = lit, adm
        scale[i], view_a[i], light_a[i] = sc, va, la
    rate = None
    if physics is not None:
        rate = _physics(physics, views, rig, centroids, normals, masks)
    inspected = masks["vis"] & masks["lit"] & masks["adm"] & masks["fov"]
    inspected &= part.inspectable[None, :]
    return Visibility(
        list(views), masks["front"], masks["fov"], masks["vis"], masks["lit"], masks["adm"],
        inspected, scale, view_a, light_a, success=rate,
    )  # fmt: skip


def _physics(
    rule: PairRule,
    views: Sequence[Viewpoint],
    rig: Rig,
    centroids: np.ndarray,
    normals: np.ndarray,
    masks: dict[str, np.ndarray],
) -> np.ndarray:
    """Fill ``masks["adm"]`` from the physics rule for every seen and lit pair; the combined
    success rate (C, F), NaN where not evaluated."""
    todo = masks["vis"] & masks["lit"] & masks["fov"]
    ci, fi = np.nonzero(todo)
    rate = np.full(todo.shape, np.nan, np.float32)
    if len(ci):
        poses = np.stack([v.camera_to_part for v in views])[ci]
        lights = np.stack([rig.light_position(v.camera_to_part) for v in views])[ci]
        adm, comb = rule(centroids[fi], normals[fi], poses, rig.focal_px, lights)
        masks["adm"][ci, fi] = adm
        rate[ci, fi] = comb
    return rate


def roi_for(rig: Rig, vp: Viewpoint, part: Part, faces: np.ndarray) -> tuple[int, int, int, int]:
    """The sensor region (x, y, width, height px) holding ``faces`` in this capture, with the
    rig's margin, aligned to ``roi_align_px`` and clipped to the sensor."""
    w, h = rig.sensor_px
    if len(faces) == 0:
        return 0, 0, 0, 0
    tri = np.asarray(part.mesh.triangles)[faces].reshape(-1, 3)
    uv = project(rig, vp.camera_to_part, tri)[:, :2]
    a = rig.roi_align_px
    x0 = max(0, int(np.floor((uv[:, 0].min() - rig.roi_margin_px) / a)) * a)
    y0 = max(0, int(np.floor((uv[:, 1].min() - rig.roi_margin_px) / a)) * a)
    x1 = min(w, int(np.ceil((uv[:, 0].max() + rig.roi_margin_px) / a)) * a)
    y1 = min(h, int(np.ceil((uv[:, 1].max() + rig.roi_margin_px) / a)) * a)
    return x0, y0, x1 - x0, y1 - y0
