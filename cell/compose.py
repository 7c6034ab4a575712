"""The composition root: the one module that knows both the real drivers and the twins.

It builds a cell from a config file (see :mod:`cell.config`), starting the twins a config asks
for as their own processes, and names the entry points of the ``cell`` command and of the
standalone twins. Driver and twin modules are imported only when a config or command uses them.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import logging
import os
import signal
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from cell.clock import Clock, MonotonicClock
from cell.config import CellConfig, ConfigError, DeviceConfig
from cell.controller import CellController
from cell.hal import Camera, PatternScreen, Plc, Robot
from cell.inspection import PatternsOnlyInspector, RecipeBook
from cell.status import CellStatus

log = logging.getLogger(__name__)

# Subcommands of ``cell``: modules exposing ``register(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = (
    "cell.cli.twin",
    "cell.cli.demo",
    "cell.cli.run",
    "cell.cli.results",
    "cell.cli.line",
    "sim.study.cli",
    "sim.study.bench",
)
COMMAND_MODULES += ("sim.camera.cli_render",)
COMMAND_MODULES += ("cell.cli.plan",)
COMMAND_MODULES += ("sim.robot.cli",)

# ``cell twin NAME``: modules exposing ``add_arguments(parser)`` and ``run(args) -> int``.
TWINS: dict[str, tuple[str, str]] = {}
TWINS["screen"] = ("sim.screen.standalone", "pattern screen firmware on a pty and socket://")
TWINS["plc"] = ("sim.plc.standalone", "line PLC (conveyor, gate, handshake) on Modbus TCP")
TWINS["robot"] = ("sim.robot.standalone", "UR5e controller emulator (ur-rtde ports) on MuJoCo")
TWINS["camera"] = ("sim.camera.stream_standalone", "camera twin: network camera, MJPEG over HTTP")


# ------------------------------------------------------------------------------ twin processes


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> Any:
    """A ``preexec_fn``: the twin gets SIGTERM when the controller dies, however it dies (a
    SIGKILLed controller ran no ``finally``, and its twins kept the robot's ports and the PLC's
    line running). Linux only; elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None, use_errno=True)  # loaded here: the child only makes the call

    def bind() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent_pid:  # the controller died before the call
            os._exit(1)

    return bind


@dataclass
class TwinProcess:
    """A twin started as ``python -m cell twin NAME ...``; ``info`` is its first JSON line."""

    name: str
    process: asyncio.subprocess.Process
    info: dict[str, Any]

    @classmethod
    async def start(
        cls, name: str, args: tuple[str, ...] = (), timeout_s: float = 60.0
    ) -> TwinProcess:
        if name not in TWINS:
            raise ConfigError(f"no twin named {name!r}; known: {sorted(TWINS)}")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "cell",
            "twin",
            name,
            *args,
            stdout=asyncio.subprocess.PIPE,
            stderr=None,
            env=env,
            preexec_fn=_die_with_parent(os.getpid()),
        )
        assert process.stdout is not None
        try:
            line = await asyncio.wait_for(process.stdout.readline(), timeout_s)
            info = json.loads(line)
        except (TimeoutError, ValueError) as exc:
            process.kill()
            await process.wait()
            raise RuntimeError(f"twin {name!r} did not print its address: {exc!r}") from exc
        log.info("twin %s started (pid %d): %s", name, process.pid, info)
        return cls(name, process, info)

    async def stop(self, timeout_s: float = 10.0) -> int:
        if self.process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(self.process.wait(), timeout_s)
            except TimeoutError:
                self.process.kill()
                await self.process.wait()
        return self.process.returncode or 0


# ------------------------------------------------------------------------------ the cell


@dataclass
class Cell:
    config: CellConfig
    status: CellStatus
    controller: CellController
    plc: Plc
    screen: PatternScreen | None = None
    camera: Camera | None = None
    robot: Robot | None = None
    twins: dict[str, TwinProcess] = field(default_factory=dict)

    async def close(self) -> None:
        for device in (self.robot, self.camera, self.screen, self.plc):
            if device is not None:
                with contextlib.suppress(Exception):
                    await device.close()
        for twin in self.twins.values():
            await twin.stop()


def _plc(dev: DeviceConfig, twin: TwinProcess | None) -> Plc:
    from drivers.plc_modbus import ModbusPlc

    host, port = str(dev.options.get("host", "127.0.0.1")), int(dev.options.get("port", 502))
    if twin is not None:
        host, port_text = str(twin.info["address"]).rsplit(":", 1)
        port = int(port_text)
    return ModbusPlc(host, port, timeout_s=float(dev.options.get("timeout_s", 1.0)))


def _screen(dev: DeviceConfig, twin: TwinProcess | None) -> PatternScreen | None:
    if dev.backend == "none":
        return None
    from drivers.screen_serial import SerialPatternScreen

    url = str(twin.info["url"]) if twin is not None else str(dev.options.get("url", ""))
    if not url:
        raise ConfigError(f"devices.screen.url: empty and no twin spawned ({dev})")
    return SerialPatternScreen(url, timeout_s=float(dev.options.get("timeout_s", 1.0)))


async def build_cell(
    config: CellConfig,
    *,
    twin_args: Mapping[str, tuple[str, ...]] | None = None,
    clock: Clock | None = None,
    auto_start: bool = False,
) -> Cell:
    """Start the configured twins, connect the drivers, and assemble the controller.

    ``twin_args`` adds command-line arguments per twin (e.g. how many parts the PLC twin feeds).
    On any failure everything started so far is stopped again.
    """
    clock = clock or MonotonicClock()
    twins: dict[str, TwinProcess] = {}
    connected: list[Any] = []
    try:
        for name, dev in config.devices.items():
            if dev.twin.spawn and dev.backend != "none":
                extra = (twin_args or {}).get(name, ())
                twins[name] = await TwinProcess.start(name, ("--port", "0", *dev.twin.args, *extra))
        if config.devices["plc"].backend == "none":
            raise ConfigError(f"{config.source}: devices.plc: a cell needs its PLC")
        plc = _plc(config.devices["plc"], twins.get("plc"))
        screen = _screen(config.devices["screen"], twins.get("screen"))
        for name, dev in config.devices.items():
            if name in ("camera", "robot") and dev.backend != "none":
                raise ConfigError(
                    f"{config.source}: devices.{name}.backend {dev.backend!r}: not available yet"
                )
        for device in (plc, screen):
            if device is not None:
                await device.connect()
                connected.append(device)
        recipes = RecipeBook.from_dir(config.recipes_dir)
        status = CellStatus()
        inspector = PatternsOnlyInspector(screen, recipes, clock)
        controller = CellController(
            plc, inspector, status, clock, config.cell, auto_start=auto_start
        )
        return Cell(config, status, controller, plc, screen, twins=twins)
    except BaseException:
        for device in connected:
            with contextlib.suppress(Exception):
                await device.close()
        for twin in twins.values():
            await twin.stop()
        raise


# planner hooks: `cell plan` (cell/cli/plan.py) reaches the robot twin's geometry and the face-id
# renderer only through these; the imports stay lazy so planning loads no MuJoCo or GL unless used.


def planner_geometry() -> dict[str, Any]:
    """The cell's camera geometry for the planner, in mm: the standoff from the robot twin's
    CellLayout, the projector's place on the tool from the camera twin's default mount."""
    from sim.camera.twin_wiring import DEFAULT_PROJECTOR_OFFSET
    from sim.robot.layout import DEFAULT_LAYOUT

    offset = tuple(float(v) for v in DEFAULT_PROJECTOR_OFFSET[:3, 3])
    return {"standoff_mm": DEFAULT_LAYOUT.standoff_m * 1000.0, "projector_offset_mm": offset}


def planner_pose_fn() -> Any:
    """(yaw_deg, pitch_deg, standoff_mm) -> camera-to-part 4x4 in mm (sim.robot.viewpoints)."""
    from sim.robot.viewpoints import camera_in_part

    def pose(yaw_deg: float, pitch_deg: float, standoff_mm: float) -> Any:
        t = camera_in_part(yaw_deg, pitch_deg, standoff_mm / 1000.0)
        t[:3, 3] *= 1000.0
        return t

    return pose


# The travel cost of a move whose straight joint path collides (a tour shows it as >= this).
COLLIDING_MOVE_S = 1000.0


def planner_robot(step_deg: float, limit_deg: float, standoff_mm: float) -> tuple[Any, Any]:
    """(reach_fn, travel_fn) from the robot twin's reachability map: viewpoints reachable without
    collision, and moveJ time between the joint configurations the map chose."""
    from dataclasses import replace

    import numpy as np

    from sim.robot.collision import CollisionChecker
    from sim.robot.layout import DEFAULT_LAYOUT
    from sim.robot.motion import movej_time_s
    from sim.robot.reach import reach_map

    layout = replace(DEFAULT_LAYOUT, standoff_m=standoff_mm / 1000.0)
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
