"""``cell design``: the cell's lighting layout chosen by measurement (issue 16 s3).

A layout is a YAML file naming the cell's light sources as a cell config does (``lights:``,
:mod:`cell.lighting`), plus what the layout implies for the recipe:

    name: tool-projector
    description: the projector riding 60 mm beside the camera (today's cell)
    exposure_us: 41700
    lights:
      - {name: projector, kind: projector, resolution_px: [1920, 1080], throw: 1.875,
         mount: {at: tool, offset_mm: [60, 0, 0], aim_mm: 300}}

Every layout is planned with the same part, candidates and physics rule (sim/admissibility.py);
this module holds what needs no simulator: reading layouts, whether the physics can model
them, the cycle-time model and the table. The planning itself runs in cell/cli/design.py
through the composition root.

Cycle time (simulated, at the robot's real speeds): the planner's tour (home, every pose,
home) of moveJ at the leading joint's speed and acceleration the recipe sends its moves with
(``JOINT_SPEED_RAD_S``, ``JOINT_ACCEL_RAD_S2`` by default; sim.robot.motion.movej_time_s, the
robot twin's timing), plus each pose's own exposures: every exposure's time (the recipe's
exposure x its bracket) and ``EXPOSURE_OVERHEAD_S`` for the settle, pattern switch and read-out
(cell.planning.exposures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from cell.lighting import LightingError, LightSource, parse_lights
from cell.planning.exposures import EXPOSURE_OVERHEAD_S, ExposureSet

# The UR5e's rated joint speed is 180 deg/s on every joint (its datasheet; the robot twin's
# cell.geometry.kinematics.MAX_JOINT_SPEED_RAD_S). URScript's movej defaults (1.05 rad/s,
# 1.4 rad/s^2) are what the recipe engine sends unless a recipe says otherwise; the design
# plans its moves at the rated speed and 4 rad/s^2 (ur-rtde accepts up to 40; UR publishes no
# joint acceleration rating in the datasheet, so this stays well inside what the controller
# takes with the head's ~1.5 kg), which the recipe then states (its motion: section).
MAX_JOINT_SPEED_RAD_S = 3.14  # 180 deg/s as the UR driver takes it (drivers/ur_robot.py)
JOINT_SPEED_RAD_S = MAX_JOINT_SPEED_RAD_S
JOINT_ACCEL_RAD_S2 = 4.0

__all__ = ["EXPOSURE_OVERHEAD_S", "ExposureSet"]


class LayoutError(ValueError):
    """A layout file is wrong; the message names the file and field."""


@dataclass(frozen=True)
class Layout:
    name: str
    description: str
    lights: tuple[LightSource, ...]
    exposure_us: float
    source: str
    # the head's working distance [mm] (camera to the part's centre at every pose, the lens
    # keeping the planner's scale); None: the cell layout's standoff
    standoff_mm: float | None = None


def load_layout(path: str | Path) -> Layout:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise LayoutError(f"{path}: {exc}") from None
    if not isinstance(raw, dict):
        raise LayoutError(f"{path}: expected a mapping with name, lights")
    unknown = set(raw) - {"name", "description", "exposure_us", "standoff_mm", "lights"}
    if unknown:
        raise LayoutError(f"{path}: unknown keys {sorted(map(str, unknown))}")
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise LayoutError(f"{path}: name: expected a plain name, got {name!r}")
    exposure = raw.get("exposure_us", 41700)
    if isinstance(exposure, bool) or not isinstance(exposure, int | float) or not exposure > 0:
        raise LayoutError(f"{path}: exposure_us: expected a positive number, got {exposure!r}")
    if not math.isfinite(float(exposure)):
        raise LayoutError(f"{path}: exposure_us: expected a finite number, got {exposure!r}")
    standoff = raw.get("standoff_mm")
    if standoff is not None and (
        isinstance(standoff, bool)
        or not isinstance(standoff, int | float)
        or not math.isfinite(float(standoff))
        or not 50.0 <= float(standoff) <= 1000.0
    ):
        raise LayoutError(f"{path}: standoff_mm: expected 50-1000 mm, got {standoff!r}")
    try:
        lights = parse_lights(raw.get("lights"), f"{path}: lights")
    except LightingError as exc:
        raise LayoutError(str(exc)) from None
    return Layout(
        name, str(raw.get("description", "")), lights, float(exposure), str(path),
        None if standoff is None else float(standoff),
    )  # fmt: skip


def unmodelled(layout: Layout) -> str | None:
    """Why the planner's physics cannot plan this layout yet, or None. Point sources (a
    projector on the tool or fixed in the cell), any number of them, or one pattern screen seen
    in reflection (sim/admissibility_screen.py) are modelled; a screen beside other sources
    is not (the screen rule evaluates one source)."""
    screens = [s for s in layout.lights if s.kind == "screen"]
    if screens and len(layout.lights) > 1:
        return (
            f"lights: a screen ({screens[0].name}) beside {len(layout.lights) - 1} other "
            "sources: the screen's physics rule evaluates one source per layout"
        )
    return None


def screen_size_mm(light: LightSource) -> tuple[float, float]:
    """A screen's active area: its resolution times its pixel pitch."""
    assert light.pixel_pitch_mm is not None
    return (
        light.resolution_px[0] * light.pixel_pitch_mm,
        light.resolution_px[1] * light.pixel_pitch_mm,
    )


def cycle_s(
    tour_s: float, exposures: int, exposure_us: float, sets: list[ExposureSet] | None = None
) -> float:
    """The simulated cycle: the moveJ tour plus every exposure and its overhead; with ``sets``
    (each pose's own exposures) those, else ``exposures`` at ``exposure_us`` each."""
    if sets:
        return tour_s + sum(e.cycle_s for e in sets)
    return tour_s + exposures * (exposure_us * 1e-6 + EXPOSURE_OVERHEAD_S)


def screen_mount(light: LightSource) -> Any:
    """A screen's pose for the screen rule: in the camera frame (on the tool) or in the part
    frame (fixed) [mm]."""
    from cell.geometry.frames import tcp_in_part_mm
    from cell.geometry.layout import DEFAULT_LAYOUT

    if light.on_tool:
        return light.mount.camera_to_source()  # type: ignore[union-attr]
    return tcp_in_part_mm(
        light.mount.pose_base,  # type: ignore[union-attr]
        DEFAULT_LAYOUT.part_centre_base_m,
        DEFAULT_LAYOUT.part_yaw_rad,
    )


@dataclass
class Row:
    layout: str
    sources: int
    poses: int | None = None
    exposures: int | None = None
    claimed_pct: float | None = None
    rendered_pct: float | None = None
    rendered_se_pct: float | None = None
    reachable_pct: float | None = None
    cycle_s: float | None = None
    tour_s: float | None = None
    exposure_s: float | None = None  # the exposures' part of the cycle (with switch, read-out)
    colliding_moves: int | None = None
    limits: str = ""
    picture: str | None = None
    seconds: float | None = None
    per_pose: list[dict[str, Any]] | None = None  # each pose's exposures (shifts, brackets)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _f(x: float | None, fmt: str = "{:.1f}") -> str:
    return "-" if x is None else fmt.format(x)


def table_markdown(rows: list[Row], settings: str) -> str:
    head = (
        "| layout | sources | poses | exposures | claimed coverage | render-confirmed | "
        "reachable (any candidate) | cycle (tour + exposures) | what limits the rest |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )
    lines = [settings, "", head]
    for r in rows:
        rendered = (
            "-" if r.rendered_pct is None else f"{r.rendered_pct:.1f} % +- {_f(r.rendered_se_pct)}"
        )
        lines.append(
            f"| {r.layout} | {r.sources} | {_f(r.poses, '{:d}')} | {_f(r.exposures, '{:d}')} | "
            f"{_f(r.claimed_pct)} % | {rendered} | {_f(r.reachable_pct)} % | "
            f"{_f(r.cycle_s)} s{_split(r)} | {r.limits} |"
        )
    return "\n".join(lines) + "\n"


def _split(r: Row) -> str:
    if r.tour_s is None or r.exposure_s is None:
        return ""
    return f" ({r.tour_s:.1f} + {r.exposure_s:.1f})"


def limits_text(reasons: dict[str, float], total_mm2: float) -> str:
    """The area left, by the first condition that fails for it (planner.uncovered_reasons), as
    % of the inspectable area, largest first."""
    words = {
        "never_seen": "never seen",
        "seen_never_lit": "seen, never lit",
        "lit_never_admissible": "lit, never admissible",
        "admissible_not_needed": "admissible, left by the target",
    }
    parts = sorted(reasons.items(), key=lambda kv: -kv[1])
    return "; ".join(
        f"{words.get(k, k)} {100 * v / total_mm2:.1f} %" for k, v in parts if v > 0.0005 * total_mm2
    )


def side_by_side(pictures: list[str], out: str | Path) -> None:
    """The layouts' coverage pictures in one row (PIL), each scaled to the same height."""
    from PIL import Image

    imgs = [Image.open(p).convert("RGB") for p in pictures]
    if not imgs:
        return
    h = min(i.height for i in imgs)
    imgs = [i.resize((round(i.width * h / i.height), h)) for i in imgs]
    canvas = Image.new("RGB", (sum(i.width for i in imgs), h), "white")
    x = 0
    for i in imgs:
        canvas.paste(i, (x, 0))
        x += i.width
    canvas.save(out)
