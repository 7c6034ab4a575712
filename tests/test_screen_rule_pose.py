"""The screen rule rates the screen where the camera twin draws it.

Regression: ScreenRule placed the screen at ``camera @ mount`` (the mount's OpenCV axes) where
the twin places it at ``camera @ mount`` turned about its z (sim.camera.twin.screen_at: the
image reads the right way from the part), so the planner rated every pose under the pattern
turned by 180 deg and, for a screen off the camera's axis, on the wrong side of it."""

from __future__ import annotations

import numpy as np

from cell.compose.planner import planner_screen_physics
from cell.planning.rig import planner_pose_fn
from sim.camera.twin import screen_at
from sim.camera.twin_wiring import ProjectorView

SIZE = (294.0, 165.0)
SETTINGS = dict(
    material="metal", exposure_us=41700.0, pattern="interlaced-xy", levels=20, colour=True,
    brightness_pct=80.0, band_dn=6.0, chi=0.5, size_mm=0.5, defects=None, aggregate="min",
)  # fmt: skip


def _mount() -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = [40.0, -25.0, 10.0]  # off the camera's axis, so a turn about z moves it
    return m


def test_a_tool_screen_is_rated_where_the_twin_draws_it():
    rule = planner_screen_physics(mount=_mount(), fixed=False, screen_mm=SIZE, **SETTINGS)
    cam = planner_pose_fn()(20.0, -10.0, 300.0)
    view = ProjectorView(np.ones((4, 4, 3), np.float32), 1.0, 0, "k")
    twin = screen_at(cam @ _mount(), SIZE, view, 1.0, "k")
    assert np.allclose(rule.screen_pose(cam), twin.pose)


def test_a_fixed_screen_is_rated_where_the_twin_draws_it():
    mount = _mount()
    mount[:3, 3] = [0.0, 0.0, 500.0]
    rule = planner_screen_physics(mount=mount, fixed=True, screen_mm=SIZE, **SETTINGS)
    view = ProjectorView(np.ones((4, 4, 3), np.float32), 1.0, 0, "k")
    twin = screen_at(mount, SIZE, view, 1.0, "k")
    cam = planner_pose_fn()(0.0, 0.0, 300.0)
    assert np.allclose(rule.screen_pose(cam), twin.pose)
