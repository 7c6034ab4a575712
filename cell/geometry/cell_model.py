"""What the engine needs of the cell's geometry at run time, as functions of a layout: capture
poses, arm configurations, the home retract, and where on the part a blob lies.

Plain numpy (and trimesh's ray caster for the locator). Collision checks come in through
:class:`CollisionModel`; the composition root passes the robot's collision model (for the
simulated and the real cell alike, the cell's MuJoCo model), so this module loads no simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from cell.geometry import kinematics as kin
from cell.geometry.frames import tcp_in_part_mm
from cell.geometry.layout import HOME_Q, CellLayout
from cell.geometry.viewpoints import capture_pose
from cell.hal import Pose


class CollisionModel(Protocol):
    """The robot's collision model: a configuration in collision, and the first contact along a
    straight joint path (fraction of the path, what touched), or None where it is free."""

    def in_collision(self, q: Any) -> bool: ...

    def first_collision(self, path: np.ndarray) -> tuple[float, str] | None: ...


def tcp_pose_fn(layout: CellLayout) -> Callable[[float, float, float], Pose]:
    """(yaw, pitch, standoff_mm) -> TCP pose in the base frame (cell.geometry.viewpoints)."""

    def pose(yaw: float, pitch: float, standoff_mm: float) -> Pose:
        return capture_pose(yaw, pitch, standoff_mm, layout=layout)

    return pose


def retract_for(layout: CellLayout) -> tuple[Pose, tuple[float, ...]]:
    """The cell's home: where the arm waits while the line exchanges the part, and where every
    cycle starts (joints_for_fn chooses the first configuration from it)."""
    return kin.fk_pose(HOME_Q, layout.tcp_offset), tuple(float(v) for v in HOME_Q)


def path_check_fn(collision: CollisionModel) -> Callable[[Any, Any], str | None]:
    """moveJ's straight joint path against the collision model, for the dry run."""

    def check(a: Any, b: Any) -> str | None:
        hit = collision.first_collision(np.stack([np.asarray(a, float), np.asarray(b, float)]))
        if hit is None:
            return None
        s, contact = hit
        return f"collides {s:.0%} along the way: {contact}"

    return check


def joints_for_fn(
    layout: CellLayout, collision: CollisionModel
) -> Callable[[list[Pose]], list[tuple[float, ...] | None]]:
    """Arm configurations for a plan's capture poses: per pose the collision-free IK solution
    nearest the previous one (from home), among those whose straight joint path from the
    previous one (moveJ's path) is free too. Where none is, the nearest: the robot then stops on
    the way and the part is INCOMPLETE."""

    def joints_for(poses: list[Pose]) -> list[tuple[float, ...] | None]:
        previous = np.asarray(HOME_Q, float)
        out: list[tuple[float, ...] | None] = []
        for pose in poses:
            free = [
                q
                for q in kin.ik(pose, layout.tcp_offset, q6_singular=float(previous[5]))
                if not collision.in_collision(q)
            ]
            if not free:
                out.append(None)
                continue
            arr = np.asarray(free)
            ranked = arr[np.argsort(np.max(np.abs(arr - previous), axis=1), kind="stable")]
            best = next(
                (q for q in ranked if collision.first_collision(np.stack([previous, q])) is None),
                ranked[0],
            )
            out.append(tuple(float(v) for v in best))
            previous = best
        return out

    return joints_for


class Intrinsics(Protocol):
    @property
    def focal_px(self) -> float: ...

    @property
    def cx_px(self) -> float: ...

    @property
    def cy_px(self) -> float: ...


def locator(
    recipe: Any, mesh: Any, intrinsics: Intrinsics, layout: CellLayout
) -> Callable[[int, Pose, tuple[float, float]], tuple[float, float, float] | None]:
    """Blob centroid (px in the capture's region) -> point on the part [mm]: the pixel's ray from
    the camera at the robot's actual TCP pose, intersected with the part's nominal mesh."""
    import trimesh

    rays = trimesh.ray.ray_pyembree.RayMeshIntersector(mesh)

    def locate(
        index: int, tcp: Sequence[float], px: tuple[float, float]
    ) -> tuple[float, float, float] | None:
        roi = recipe.captures[index].roi
        u = px[0] + (roi.x_px if roi else 0) + 0.5
        v = px[1] + (roi.y_px if roi else 0) + 0.5
        cam = tcp_in_part_mm(tcp, layout.part_centre_base_m, layout.part_yaw_rad)
        d_cam = np.array(
            [
                (u - intrinsics.cx_px) / intrinsics.focal_px,
                (v - intrinsics.cy_px) / intrinsics.focal_px,
                1.0,
            ]
        )
        d = cam[:3, :3] @ (d_cam / np.linalg.norm(d_cam))
        hits, _, _ = rays.intersects_location([cam[:3, 3]], [d], multiple_hits=False)
        if len(hits) == 0:
            return None
        return (float(hits[0][0]), float(hits[0][1]), float(hits[0][2]))

    return locate
