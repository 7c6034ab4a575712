"""The cell's light sources, as its config describes them (``lights:``): what each is, how many
pixels it has, and where it is mounted. The camera twin renders from these, the planner plans with
them, and the robot's collision model carries any source the tool carries.

A source is a ``projector`` (a pattern projected onto the part; its throw ratio is the distance
over the image's width there) or a ``screen`` (an LCD pattern screen the camera sees in
reflection). It is mounted ``at: tool`` at an offset in the camera frame, aimed back at the optical
axis at ``aim_mm`` (or tilted by ``tilt_deg``), or ``at: cell`` at a fixed pose in the robot's base
frame. Plain numpy; no simulator.

What the cell can run today (docs/decisions/0007-lighting-in-the-config.md): one source, a
projector or a pattern screen seen in reflection, on the tool or fixed in the cell. More than one
source is described and validated here but refused by the composition with that reason: the
engine drives one pattern screen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from cell.hal import Pose

SourceKind = Literal["projector", "screen"]
KINDS: tuple[SourceKind, ...] = ("projector", "screen")


class LightingError(ValueError):
    """A light source's description is wrong; the message names the field."""


@dataclass(frozen=True)
class ToolMount:
    """On the tool: the source's centre at ``offset_mm`` in the camera frame (x right, y down,
    z along the optical axis), turned by ``tilt_deg`` about the camera's x, y, z axes (in that
    order). ``aim_mm`` instead turns it about the camera's y so its axis meets the optical axis
    at that distance (the tool-mounted projector's usual set-up)."""

    offset_mm: tuple[float, float, float] = (60.0, 0.0, 0.0)
    tilt_deg: tuple[float, float, float] | None = None
    aim_mm: float | None = 300.0

    def camera_to_source(self) -> np.ndarray:
        """The source's pose in the camera frame (4 x 4, mm)."""
        if self.tilt_deg is not None:
            rot = _rotation_xyz(*(math.radians(a) for a in self.tilt_deg))
        else:
            aim = 300.0 if self.aim_mm is None else self.aim_mm
            a = math.atan2(self.offset_mm[0], aim - self.offset_mm[2])
            c, s = math.cos(a), math.sin(a)
            rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        t = np.eye(4)
        t[:3, :3] = rot
        t[:3, 3] = self.offset_mm
        return t


@dataclass(frozen=True)
class CellMount:
    """Fixed in the cell: the source's pose in the robot's base frame (UR form: metres and a
    rotation vector), its optical axis along the pose's z."""

    pose_base: Pose


@dataclass(frozen=True)
class LightSource:
    name: str
    kind: SourceKind
    resolution_px: tuple[int, int]
    mount: ToolMount | CellMount
    throw: float | None = None  # projector: the throw ratio, distance / image width
    pixel_pitch_mm: float | None = None  # screen
    body_mm: tuple[float, float, float] = (60.0, 40.0, 80.0)  # the housing, for collisions

    @property
    def on_tool(self) -> bool:
        return isinstance(self.mount, ToolMount)

    def px_per_mm_at(self, distance_mm: float) -> float:
        """A projector's pixels per mm on a surface ``distance_mm`` away; a screen's pixels per
        mm on its own face (a recipe's pattern region is then that size on the screen: what a
        screen seen in reflection shows is set on the source, not on the part)."""
        if self.throw is None:
            assert self.pixel_pitch_mm is not None
            return 1.0 / self.pixel_pitch_mm
        return self.resolution_px[0] * self.throw / distance_mm

    @property
    def size_mm(self) -> tuple[float, float]:
        """A screen's active area (resolution x pitch) [mm]."""
        if self.pixel_pitch_mm is None:
            raise LightingError(f"lights.{self.name}: only a screen has a pixel pitch")
        return (
            self.resolution_px[0] * self.pixel_pitch_mm,
            self.resolution_px[1] * self.pixel_pitch_mm,
        )

    def tool_box(
        self, tcp_offset_m: float
    ) -> tuple[str, tuple[float, float, float], tuple[float, float, float]]:
        """The housing for the robot's collision model, as a box on the flange (name, centre
        [m], full size [m]): the housing lies behind the source's face along its axis, and the
        box bounds it as turned (the flange frame is the camera frame moved ``tcp_offset_m``
        back along z, not turned)."""
        assert isinstance(self.mount, ToolMount)
        t = self.mount.camera_to_source()
        half = np.asarray(self.body_mm, float) / 2.0
        centre_cam = t[:3, 3] - t[:3, 2] * half[2]  # the face looks along the source's z
        extent = np.abs(t[:3, :3]) @ half  # half-size of the turned housing's bounds
        c = centre_cam / 1000.0 + np.array([0.0, 0.0, tcp_offset_m])
        size = 2.0 * extent / 1000.0
        return (
            f"light_{self.name}",
            (float(c[0]), float(c[1]), float(c[2])),
            (float(size[0]), float(size[1]), float(size[2])),
        )


DEFAULT_LIGHTS: tuple[LightSource, ...] = (
    LightSource("projector", "projector", (1920, 1080), ToolMount(), throw=1.875),
)
"""The cell's light when its config names none: the projector riding 60 mm beside the camera,
aimed at the 300 mm working distance (the geometry every recipe so far was planned with)."""


def _rotation_xyz(ax: float, ay: float, az: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = (math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay),
                              math.cos(az), math.sin(az))  # fmt: skip
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _fail(where: str, msg: str) -> LightingError:
    return LightingError(f"{where}: {msg}")


def _numbers(where: str, value: Any, n: int, *, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise _fail(where, f"expected {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _fail(where, f"expected {n} numbers, got {value!r}")
        if positive and v <= 0:
            raise _fail(where, f"must be > 0, got {value!r}")
        out.append(float(v))
    return tuple(out)


def _positive(where: str, value: Any) -> float:
    (v,) = _numbers(where, [value], 1, positive=True)
    return v


def _mount(where: str, raw: Any) -> ToolMount | CellMount:
    if not isinstance(raw, dict):
        raise _fail(where, "expected a mapping with 'at: tool' or 'at: cell'")
    # "at", not "on": YAML 1.1 reads an unquoted on as true
    at = raw.get("at")
    if at == "tool":
        unknown = set(raw) - {"at", "offset_mm", "tilt_deg", "aim_mm"}
        if unknown:
            raise _fail(where, f"unknown keys {sorted(map(str, unknown))}")
        if "tilt_deg" in raw and "aim_mm" in raw:
            raise _fail(where, "give tilt_deg or aim_mm, not both")
        offset = _numbers(f"{where}.offset_mm", raw.get("offset_mm", [60, 0, 0]), 3)
        tilt = _numbers(f"{where}.tilt_deg", raw["tilt_deg"], 3) if "tilt_deg" in raw else None
        aim = None if tilt is not None else _positive(f"{where}.aim_mm", raw.get("aim_mm", 300))
        return ToolMount(offset, tilt, aim)  # type: ignore[arg-type]
    if at == "cell":
        unknown = set(raw) - {"at", "pose_base"}
        if unknown:
            raise _fail(where, f"unknown keys {sorted(map(str, unknown))}")
        pose = _numbers(f"{where}.pose_base", raw.get("pose_base"), 6)
        return CellMount(pose)  # type: ignore[arg-type]
    raise _fail(f"{where}.at", f"expected 'tool' or 'cell', got {at!r}")


def parse_lights(raw: Any, where: str = "lights") -> tuple[LightSource, ...]:
    """The ``lights:`` list of a cell config (None: :data:`DEFAULT_LIGHTS`)."""
    if raw is None:
        return DEFAULT_LIGHTS
    if not isinstance(raw, list) or not raw:
        raise _fail(where, "expected a non-empty list of light sources")
    out: list[LightSource] = []
    for i, item in enumerate(raw):
        at = f"{where}[{i}]"
        if not isinstance(item, dict):
            raise _fail(at, "expected a mapping (name, kind, resolution_px, mount, ...)")
        unknown = set(item) - {
            "name",
            "kind",
            "resolution_px",
            "mount",
            "throw",
            "pixel_pitch_mm",
            "body_mm",
        }
        if unknown:
            raise _fail(at, f"unknown keys {sorted(map(str, unknown))}")
        name = item.get("name", f"light{i}")
        if not isinstance(name, str) or not name.isidentifier():
            raise _fail(f"{at}.name", f"expected a plain name, got {name!r}")
        kind = item.get("kind")
        if kind not in KINDS:
            raise _fail(f"{at}.kind", f"{kind!r} is not one of {', '.join(KINDS)}")
        res = _numbers(f"{at}.resolution_px", item.get("resolution_px"), 2, positive=True)
        if any(v != int(v) for v in res):
            raise _fail(f"{at}.resolution_px", f"expected whole pixels, got {res!r}")
        throw = pitch = None
        if kind == "projector":
            throw = _positive(f"{at}.throw", item.get("throw", 1.875))
            if "pixel_pitch_mm" in item:
                raise _fail(f"{at}.pixel_pitch_mm", "a projector has a throw, not a pitch")
        else:
            pitch = _positive(f"{at}.pixel_pitch_mm", item.get("pixel_pitch_mm"))
            if "throw" in item:
                raise _fail(f"{at}.throw", "a screen has a pixel pitch, not a throw")
        body = _numbers(f"{at}.body_mm", item.get("body_mm", [60, 40, 80]), 3, positive=True)
        mount = _mount(f"{at}.mount", item.get("mount", {"at": "tool"}))
        out.append(
            LightSource(
                name,
                kind,
                (int(res[0]), int(res[1])),
                mount,
                throw=throw,
                pixel_pitch_mm=pitch,
                body_mm=body,  # type: ignore[arg-type]
            )
        )
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise _fail(where, f"names must differ, got {names}")
    return tuple(out)


def runnable_light(lights: tuple[LightSource, ...]) -> LightSource:
    """The one source this cell can run, or a clear refusal saying what is not modelled yet."""
    if len(lights) != 1:
        raise LightingError(
            f"lights: {len(lights)} sources; the engine drives one pattern screen and the camera "
            "twin renders one source so far (docs/decisions/0007-lighting-in-the-config.md)"
        )
    return lights[0]
