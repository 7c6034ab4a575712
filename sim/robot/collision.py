"""Self- and environment-collision of the arm and its tool, with MuJoCo, at a pose or along a path.

A configuration collides when MuJoCo finds a penetrating contact (distance < 0) between two geoms
that may touch: robot links with each other (adjacent links excluded, as MuJoCo does), and robot
links or the tool with the table, the fixture or the part. Paths are checked at samples no more
than ``max_step_rad`` apart in every joint, which bounds how far any point of the arm moves
between two checks (about 1 cm per 0.01 rad at the UR5e's reach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell.geometry.kinematics import Vec
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from sim.robot.model import load_model

DEFAULT_MAX_STEP_RAD = 0.01


@dataclass(frozen=True)
class Contact:
    geom1: str
    geom2: str
    depth_m: float

    def __str__(self) -> str:
        return f"{self.geom1} touches {self.geom2} ({self.depth_m * 1000:.1f} mm deep)"


class CollisionChecker:
    """Collision queries on one compiled model. Not thread-safe (one MjData)."""

    def __init__(self, layout: CellLayout = DEFAULT_LAYOUT) -> None:
        import mujoco

        self._mj = mujoco
        self.layout = layout
        self.model = load_model(layout)
        self.data = mujoco.MjData(self.model)
        self._names = [self.model.geom(i).name for i in range(self.model.ngeom)]
        self._cache: dict[tuple[float, ...], tuple[Contact, ...]] = {}

    def contacts(self, q: Vec) -> tuple[Contact, ...]:
        """The penetrating contacts at joint angles ``q`` (empty when free)."""
        # a joint turned by 2 pi puts every link where it was: cache on the wrapped angles
        key = tuple(round(float((v + np.pi) % (2 * np.pi) - np.pi), 6) for v in q)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        d = self.data
        d.qpos[:6] = q
        self._mj.mj_kinematics(self.model, d)
        self._mj.mj_collision(self.model, d)
        found = tuple(
            Contact(self._names[c.geom1], self._names[c.geom2], float(-c.dist))
            for c in d.contact[: d.ncon]
            if c.dist < 0
        )
        if len(self._cache) > 20000:
            self._cache.clear()
        self._cache[key] = found
        return found

    def in_collision(self, q: Vec) -> bool:
        return bool(self.contacts(q))

    def tcp_pose_matrix(self, q: Vec) -> np.ndarray:
        """MuJoCo's own TCP frame at ``q`` (for checking the analytic kinematics)."""
        d = self.data
        d.qpos[:6] = q
        self._mj.mj_kinematics(self.model, d)
        sid = self.model.site("tcp").id
        t = np.eye(4)
        t[:3, :3] = d.site_xmat[sid].reshape(3, 3)
        t[:3, 3] = d.site_xpos[sid]
        return t

    def first_collision(
        self, path_q: np.ndarray, max_step_rad: float = DEFAULT_MAX_STEP_RAD
    ) -> tuple[float, Contact] | None:
        """Along a piecewise-linear joint path (N, 6) with parameter s in [0, 1] at even steps,
        the parameter of the first colliding sample and its contact, or None when free."""
        path = np.asarray(path_q, dtype=float)
        n = len(path)
        if n == 1:
            c = self.contacts(path[0])
            return (0.0, c[0]) if c else None
        for i in range(n - 1):
            a, b = path[i], path[i + 1]
            steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / max_step_rad)))
            for k in range(0 if i == 0 else 1, steps + 1):
                q = a + (b - a) * (k / steps)
                c = self.contacts(q)
                if c:
                    return ((i + k / steps) / (n - 1), c[0])
        return None
