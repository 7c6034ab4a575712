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
home) of moveJ at the robot twin's speed and acceleration (sim.robot.motion.movej_time_s:
1.05 rad/s, 1.4 rad/s^2), plus each exposure's time and ``EXPOSURE_OVERHEAD_S`` for the
pattern switch and read-out per exposure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from cell.lighting import LightingError, LightSource, parse_lights

# per exposure beyond its own time: the screen's next frame (60 Hz, two frames to settle) and
# the camera's read-out (a 5 MP frame over GigE at ~100 MB/s)
EXPOSURE_OVERHEAD_S = 0.083


class LayoutError(ValueError):
    """A layout file is wrong; the message names the file and field."""


@dataclass(frozen=True)
class Layout:
    name: str
    description: str
    lights: tuple[LightSource, ...]
    exposure_us: float
    source: str


def load_layout(path: str | Path) -> Layout:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise LayoutError(f"{path}: {exc}") from None
    if not isinstance(raw, dict):
        raise LayoutError(f"{path}: expected a mapping with name, lights")
    unknown = set(raw) - {"name", "description", "exposure_us", "lights"}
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
    try:
        lights = parse_lights(raw.get("lights"), f"{path}: lights")
    except LightingError as exc:
        raise LayoutError(str(exc)) from None
    return Layout(name, str(raw.get("description", "")), lights, float(exposure), str(path))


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


def cycle_s(tour_s: float, exposures: int, exposure_us: float) -> float:
    """The simulated cycle: the moveJ tour plus every exposure and its overhead."""
    return tour_s + exposures * (exposure_us * 1e-6 + EXPOSURE_OVERHEAD_S)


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
    colliding_moves: int | None = None
    limits: str = ""
    picture: str | None = None
    seconds: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _f(x: float | None, fmt: str = "{:.1f}") -> str:
    return "-" if x is None else fmt.format(x)


def table_markdown(rows: list[Row], settings: str) -> str:
    head = (
        "| layout | sources | poses | exposures | claimed coverage | render-confirmed | "
        "reachable (any candidate) | cycle | what limits the rest |\n"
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
            f"{_f(r.cycle_s)} s | {r.limits} |"
        )
    return "\n".join(lines) + "\n"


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
