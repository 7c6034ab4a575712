"""The composition root: the one package that knows both the real drivers and the twins.

It builds the whole cell from a config file (:mod:`cell.config`): per device a real driver, a
twin in its own process behind the same driver and wire, or (the camera, for speed and lossless
frames) the camera twin in this process. ``cell run``, ``cell teach``, ``cell line``, ``cell
demo`` and the HIL tests all go through :func:`build_cell` / :func:`open_cell`. Driver and twin
modules are imported only when a config or command names them.

- :mod:`cell.compose.build`: the cell from its config (devices, data folder, inspector).
- :mod:`cell.compose.devices`: one device's driver and twin command line.
- :mod:`cell.compose.sim_camera`: the in-process camera twin wired to the other devices.
- :mod:`cell.compose.teach`: the golden teach on the cell.
- :mod:`cell.compose.check`: the commissioning check (``cell run --check``).
- :mod:`cell.compose.shift`, :mod:`cell.compose.shift_world`: ``cell line``.
- :mod:`cell.compose.planner`: the planner's robot and face-id hooks.
- :mod:`cell.compose.diag`: the shift diagnostics that render (``cell diag``).
- :mod:`cell.compose.twins`: twin processes and the ``cell twin`` table.
"""

from __future__ import annotations

from cell.compose.build import Cell, build_cell, open_cell
from cell.compose.planner import (
    COLLIDING_MOVE_S,
    planner_face_id_renderer,
    planner_robot,
)
from cell.compose.twins import TWINS, TwinProcess
from cell.planning.rig import planner_geometry, planner_pose_fn

__all__ = [
    "COLLIDING_MOVE_S",
    "COMMAND_MODULES",
    "TWINS",
    "Cell",
    "TwinProcess",
    "build_cell",
    "open_cell",
    "planner_face_id_renderer",
    "planner_geometry",
    "planner_pose_fn",
    "planner_robot",
]

# Subcommands of ``cell``: modules exposing ``register(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = (
    "cell.cli.twin",
    "cell.cli.demo",
    "cell.cli.run",
    "cell.cli.users",
    "cell.cli.teach",
    "cell.cli.results",
    "cell.cli.line",
    "cell.cli.diag",
    "sim.study.cli",
    "sim.study.bench",
    "sim.camera.cli_render",
    "cell.cli.plan",
    "cell.cli.design",
    "cell.cli.recipe",
    "sim.robot.cli",
)
