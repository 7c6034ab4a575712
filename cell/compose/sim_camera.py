"""The camera's ``sim`` backend: the camera twin in the controller's process, wired as the real
camera would be to the rest of the cell.

- Pose: the robot's *actual* TCP pose, read through the robot driver (ur-rtde), in the part
  frame of the cell's layout.
- Light: the screen twin's actual framebuffer, read over its control port (``display`` and
  ``frame``), so what the screen was told over the serial wire is what lights the part: cast by
  the projector, or shown by the pattern screen the camera sees in reflection (the light's
  ``kind``), at the light's mount (on the tool: it follows the camera; in the cell: fixed).
- Part: what the PLC line twin has at its station, with its seeded defects
  (:class:`sim.camera.fixture.LineFixture`); with no PLC twin, the golden part.

It renders in-process because a lossless frame is the point of the twin (the network camera
twin's MJPEG wire is lossy; ``backend: opencv`` with a spawned camera twin exercises that wire).
See docs/decisions/0004-one-composition-root.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cell.config import ConfigError, DeviceConfig
from cell.geometry.frames import tcp_in_part_mm
from cell.geometry.layout import CellLayout
from cell.hal import Robot
from cell.lighting import CellMount, LightSource
from cell.protocols.jsonlines import request
from cell.recipe.schema import Recipe

VIEW_CACHE = 4
"""Projector views kept by the pattern source: a recipe that alternates pattern phases
(pattern_shift) shows two patterns a cycle; each is read and tabled once."""

DEFAULT_THROW = 1.875  # projector throw ratio (distance / image width), the twin's default


def display_key(state: dict[str, Any]) -> str:
    """The identity of what the screen shows, from its ``display`` state: a generated pattern is
    its parameters (the firmware renders the same pixels for the same spec), an image its CRC,
    anything else the display sequence. Brightness is not part of it (the view carries it)."""
    pattern = state.get("pattern")
    if state.get("source") == "pattern" and pattern:
        shift = tuple(pattern.get("shift_px") or (0, 0))
        return (
            f"pattern:{pattern['kind']}:{pattern['cell_px']}:{pattern['levels']}:"
            f"{int(bool(pattern['colour']))}:{shift[0]}:{shift[1]}"
        )
    if state.get("image_crc32") is not None:
        return f"image:{state['image_crc32']}"
    return f"{state.get('source')}:{state.get('sequence')}"


def screen_pattern_source(control: str, cache_dir: Path) -> Any:
    """The projector view from the screen twin's actual display (control port ``frame``)."""
    from sim.camera.twin_wiring import ProjectorView, view_from_framebuffer

    cache: dict[str, Any] = {}
    cache_dir.mkdir(parents=True, exist_ok=True)

    async def source() -> Any:
        info = await request(control, "display")
        state = info.get("display", info)
        key = display_key(state)
        brightness = float(state.get("brightness_pct", 100.0))
        view = cache.pop(key, None)
        if view is None:
            path = cache_dir / "frame.npy"
            answer = await request(control, "frame", path=str(path))
            if not answer.get("ok"):
                raise RuntimeError(f"screen twin frame: {answer}")
            fb = np.load(path)
            view = view_from_framebuffer(fb, brightness, int(state.get("sequence", 0)), key)
        view = ProjectorView(view.image, brightness / 100.0, int(state.get("sequence", 0)), key)
        cache[key] = view  # most recent last
        while len(cache) > VIEW_CACHE:
            cache.pop(next(iter(cache)))
        return view

    return source


def part_mesh(dev: DeviceConfig, recipe: Recipe | None) -> tuple[str, str]:
    """The mesh file and material the twin renders: the config's ``part``/``material``, else
    those of the cell's recipe."""
    from cell.planning.rig import mesh_path

    if dev.options.get("part"):
        return str(dev.options["part"]), str(dev.options.get("material", "metal"))
    if recipe is None:
        raise ConfigError("devices.camera: backend sim needs a part mesh (part:) or a recipe")
    return str(mesh_path(recipe)), str(dev.options.get("material", recipe.part.material))


def build(
    dev: DeviceConfig,
    intrinsics: Any,
    recipe: Recipe | None,
    layout: CellLayout,
    light: LightSource,
    robot: Robot | None,
    screen_control: str | None,
    plc_control: str | None,
    frames_dir: Path,
    clock: Any,
) -> Any:
    """A :class:`sim.camera.twin.SimCamera` for the cell (not connected yet)."""
    from sim.camera.fixture import LineFixture
    from sim.camera.mesh_part import load_part
    from sim.camera.mesh_scene import Intrinsics
    from sim.camera.twin import SimCamera

    if robot is None:
        raise ConfigError("devices.camera: backend sim renders from the robot's pose: add a robot")
    if screen_control is None:
        raise ConfigError(
            "devices.camera: backend sim is lit by the screen twin's framebuffer: spawn the "
            "screen's twin (devices.screen.twin.spawn: true)"
        )
    mesh, material = part_mesh(dev, recipe)
    golden = load_part(mesh, material, name=recipe.name if recipe else Path(mesh).stem)

    async def pose_source() -> Any:
        return tcp_in_part_mm(
            await robot.actual_pose(), layout.part_centre_base_m, layout.part_yaw_rad
        )

    o = dev.options
    fixed = offset = None
    if isinstance(light.mount, CellMount):  # fixed in the cell: its pose in the part frame
        fixed = tcp_in_part_mm(
            light.mount.pose_base, layout.part_centre_base_m, layout.part_yaw_rad
        )
    else:
        offset = light.mount.camera_to_source()
    return SimCamera(
        golden,
        Intrinsics(
            intrinsics.width_px,
            intrinsics.height_px,
            intrinsics.focal_px,
            intrinsics.cx_px,
            intrinsics.cy_px,
        ),
        pose_source,
        screen_pattern_source(screen_control, frames_dir),
        clock=clock,
        seed=int(o.get("seed", 1)),
        engine=str(o.get("engine", "gl")),
        quality=str(o.get("quality", "draft")),
        ideal=bool(o.get("ideal", False)),
        projector_throw=float(light.throw or DEFAULT_THROW),
        screen_size_mm=light.size_mm if light.kind == "screen" else None,
        projector_offset=offset,
        projector_pose=fixed,
        placement_jitter_mm=float(o.get("jitter_mm", 0.05)),
        placement_jitter_deg=float(o.get("jitter_deg", 0.05)),
        fixture=None if plc_control is None else LineFixture(golden, plc_control),
    )


def identity(dev: DeviceConfig, intrinsics: Any) -> dict[str, Any]:
    """What golden data taught on this camera depends on (cell.recipe.golden.teach_context)."""
    from sim.camera.version import renderer_version

    o = dev.options
    return {
        "kind": "sim",
        "engine": str(o.get("engine", "gl")),
        "quality": str(o.get("quality", "draft")),
        "renderer": renderer_version(),
        "sensor": f"{intrinsics.width_px}x{intrinsics.height_px}@{intrinsics.focal_px:g}px",
        "ideal": bool(o.get("ideal", False)),
    }
