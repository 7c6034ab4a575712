"""Planner hooks of ``cell plan`` (cell/cli/plan.py): the robot's reachability and travel times
from its MuJoCo collision model, and the face-id renderer. The imports stay lazy so planning
loads no MuJoCo or GL unless used; the cell's geometry itself is plain numpy
(:mod:`cell.geometry`)."""

from __future__ import annotations

from typing import Any

# The travel cost of a move whose straight joint path collides (a tour shows it as >= this).
COLLIDING_MOVE_S = 1000.0


def planner_robot(
    step_deg: float, limit_deg: float, standoff_mm: float, tool_extras: tuple[Any, ...] = ()
) -> tuple[Any, Any]:
    """(reach_fn, travel_fn) from the robot twin's reachability map: viewpoints reachable without
    collision, and moveJ time between the joint configurations the map chose."""
    from dataclasses import replace

    import numpy as np

    from cell.geometry.layout import DEFAULT_LAYOUT
    from sim.robot.collision import CollisionChecker
    from sim.robot.motion import movej_time_s
    from sim.robot.reach import reach_map

    # the tool carries what the cell's light adds to it (cell.lighting: its housing)
    layout = replace(DEFAULT_LAYOUT, standoff_m=standoff_mm / 1000.0, tool_extras=tool_extras)
    q = {(p.yaw_deg, p.pitch_deg): p.q for p in reach_map(layout, step_deg, limit_deg)}

    def reach(views: Any, _standoff_mm: float) -> list[bool]:
        return [q.get((float(y), float(p))) is not None for y, p in views]

    checker = CollisionChecker(layout)
    free: dict[tuple[Any, Any], bool] = {}

    def travel(a: tuple[float, float], b: tuple[float, float]) -> float:
        qa, qb = q.get((float(a[0]), float(a[1]))), q.get((float(b[0]), float(b[1])))
        if qa is None or qb is None:
            raise ValueError(f"no joint configuration for viewpoint {a if qa is None else b}")
        # moveJ goes straight in joint space; the map checked that path only between grid
        # neighbours, and a tour may join any two captures: a move whose path collides costs
        # COLLIDING_MOVE_S, so the ordering takes it only where no collision-free tour exists.
        key = (qa, qb) if qa <= qb else (qb, qa)
        if key not in free:
            free[key] = checker.first_collision(np.stack([qa, qb])) is None
        return movej_time_s(qa, qb) + (0.0 if free[key] else COLLIDING_MOVE_S)

    return reach, travel


def planner_face_id_renderer(
    mesh: Any, width_px: int, height_px: int, focal_px: float, principal_px: tuple[float, float]
) -> Any:
    """A face-id renderer (sim.camera.faceid) with the planner's pinhole camera."""
    from sim.camera.faceid import FaceIdRenderer

    return FaceIdRenderer(mesh, width_px, height_px, focal_px, principal_px)
