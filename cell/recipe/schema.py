"""The recipe: what the cell does to every part of one kind. Schema ``cell-recipe/1``.

A recipe is YAML (docs/recipes.md has the reference and an example). Loading checks every field
and reports all problems at once, each with its line and field path, so a bad recipe is refused
before anything moves. Values are then held in frozen dataclasses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from cell.hal import PATTERN_KINDS, PatternKind, PixelFormat, Roi
from cell.recipe.yamlnodes import Node, SchemaError, load

SCHEMA = "cell-recipe/1"
MATERIALS = ("metal", "dielectric")
PIXEL_FORMATS = ("rgb8", "rgb12", "mono8", "mono12")
MAX_NAME_BYTES = 200


@dataclass(frozen=True)
class PartSpec:
    mesh: str  # a path relative to the recipe, or "builtin:NAME"
    material: str


@dataclass(frozen=True)
class PatternSettings:
    kind: PatternKind
    rog_mm: float  # side of one region of lighting on the part
    levels: int
    colour: bool = True
    brightness_pct: float = 100.0


@dataclass(frozen=True)
class CameraDefaults:
    exposure_us: float
    gain_db: float = 0.0
    pixel_format: PixelFormat = "rgb8"


@dataclass(frozen=True)
class Capture:
    yaw_deg: float
    pitch_deg: float
    standoff_mm: float
    roi: Roi | None = None
    exposure_us: float | None = None
    settle_s: float = 0.05
    # The pattern's phase for this exposure, (x, y) in regions, each in [0, 1): 0.5 puts region
    # edges where the unshifted pattern has region centres (docs/decisions/0003-second-pattern-phase.md).
    pattern_shift: tuple[float, float] = (0.0, 0.0)
    # Viewpoints (yaw_deg, pitch_deg) at this capture's standoff the robot passes through, in
    # order, on its way here: where the straight joint move from the previous pose collides
    # (cell plan writes them, cell.planning.ordering.ViaRouter). Empty: the straight move.
    via: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Detection:
    abs_bright: float = 12.0
    abs_dark: float = 12.0
    var_bright: float = 4.0
    var_dark: float = 4.0
    edge_px: int = 1
    min_quality: float = 0.3
    max_shift_px: float = 40.0
    min_area_px: int = 3
    strong_dn: float = 20.0
    merge_distance_mm: float = 1.0
    local_shift_px: int = 0
    envelope: bool = False  # bands also hold the taught range (cell.vision.variation)
    envelope_dn: float = 3.0
    # a frame the camera did not see the lit part in is a device fault (cell.vision.frame_check)
    frame_clip_fraction: float = 0.98
    frame_mean_ratio: float = 4.0
    frame_mean_floor: float = 0.02


@dataclass(frozen=True)
class GoldenRef:
    path: str  # folder relative to the recipe
    version: str | None = None


@dataclass(frozen=True)
class Motion:
    """How the robot moves between captures: moveJ's leading-joint speed and acceleration
    (default URScript's movej defaults; the UR5e's joints are rated for 180 deg/s, which the
    UR driver takes as 3.14 rad/s)."""

    joint_speed_rad_s: float = 1.05
    joint_accel_rad_s2: float = 1.4
    # viewpoints (as Capture.via, at the last capture's standoff) on the way from the last
    # capture back to the cell's home
    retract_via: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Recipe:
    id: int
    name: str
    version: int
    part: PartSpec
    pattern: PatternSettings
    camera: CameraDefaults
    captures: tuple[Capture, ...]
    detection: Detection
    golden: GoldenRef
    source: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    motion: Motion = field(default_factory=Motion)

    def golden_dir(self) -> Path:
        base = self.source.parent if self.source else Path.cwd()
        return (base / self.golden.path).resolve()


class _Checker:
    """Collects problems while reading a Node tree."""

    def __init__(self) -> None:
        self.errors: list[str] = []

    def fail(self, node: Node | None, path: str, msg: str) -> None:
        where = f"line {node.line}: " if node is not None else ""
        self.errors.append(f"{where}{path}: {msg}")

    def mapping(self, node: Node | None, path: str, known: set[str]) -> dict[str, Node]:
        if node is None or not isinstance(node.value, dict):
            self.fail(node, path, "expected a mapping")
            return {}
        for key in sorted(set(node.value) - known):
            self.fail(node.value[key], f"{path}.{key}", f"unknown field; known: {sorted(known)}")
        return node.value

    def number(
        self,
        m: dict[str, Node],
        key: str,
        path: str,
        lo: float,
        hi: float,
        default: float | None = None,
        integer: bool = False,
    ) -> Any:
        node = m.get(key)
        if node is None:
            if default is None:
                self.fail(None, f"{path}.{key}", "required")
                return lo  # a placeholder: parse raises once every field is read
            return default
        v = node.value
        ok = isinstance(v, int | float) and not isinstance(v, bool)
        if ok and integer and (not math.isfinite(v) or int(v) != v):  # int(nan) raises
            ok = False
        if not ok or not (lo <= v <= hi):
            kind = "an integer" if integer else "a number"
            self.fail(node, f"{path}.{key}", f"expected {kind} in [{lo}, {hi}], got {v!r}")
            return default if default is not None else lo
        return int(v) if integer else float(v)

    def choice(
        self,
        m: dict[str, Node],
        key: str,
        path: str,
        options: tuple[str, ...],
        default: str | None = None,
    ) -> str:
        node = m.get(key)
        if node is None:
            if default is None:
                self.fail(None, f"{path}.{key}", f"required, one of {list(options)}")
            return default or options[0]
        if node.value not in options:
            self.fail(node, f"{path}.{key}", f"expected one of {list(options)}, got {node.value!r}")
            return options[0]
        return str(node.value)

    def text(self, m: dict[str, Node], key: str, path: str, default: str | None = None) -> str:
        node = m.get(key)
        if node is None:
            if default is None:
                self.fail(None, f"{path}.{key}", "required")
            return default or ""
        if (
            not isinstance(node.value, str | int)
            or isinstance(node.value, bool)
            or node.value == ""
        ):
            self.fail(node, f"{path}.{key}", f"expected text, got {node.value!r}")
            return default or ""
        return str(node.value)

    def flag(self, m: dict[str, Node], key: str, path: str, default: bool) -> bool:
        node = m.get(key)
        if node is None:
            return default
        if not isinstance(node.value, bool):
            self.fail(node, f"{path}.{key}", f"expected true or false, got {node.value!r}")
            return default
        return bool(node.value)


def _roi(c: _Checker, node: Node | None, path: str) -> Roi | None:
    if node is None or node.value is None:
        return None
    m = c.mapping(node, path, {"x_px", "y_px", "width_px", "height_px"})
    big = 1 << 16
    return Roi(
        int(c.number(m, "x_px", path, 0, big, integer=True)),
        int(c.number(m, "y_px", path, 0, big, integer=True)),
        int(c.number(m, "width_px", path, 1, big, integer=True)),
        int(c.number(m, "height_px", path, 1, big, integer=True)),
    )


def _shift(c: _Checker, node: Node | None, path: str) -> tuple[float, float]:
    if node is None or node.value is None:
        return (0.0, 0.0)
    m = c.mapping(node, path, {"x", "y"})
    # below a whole region: a shift of one region is the unshifted pattern again
    top = 0.999
    return (c.number(m, "x", path, 0.0, top, 0.0), c.number(m, "y", path, 0.0, top, 0.0))


MAX_VIA = 4  # via points of one move (the planner writes at most 2)


def _via(c: _Checker, node: Node | None, path: str) -> tuple[tuple[float, float], ...]:
    if node is None or node.value is None:
        return ()
    if not isinstance(node.value, list) or len(node.value) > MAX_VIA:
        c.fail(node, path, f"expected a list of at most {MAX_VIA} viewpoints (yaw_deg, pitch_deg)")
        return ()
    out = []
    for k, item in enumerate(node.value):
        p = f"{path}[{k}]"
        m = c.mapping(item, p, {"yaw_deg", "pitch_deg"})
        out.append(
            (c.number(m, "yaw_deg", p, -90.0, 90.0), c.number(m, "pitch_deg", p, -90.0, 90.0))
        )
    return tuple(out)


def _climbs_out(path: PurePosixPath) -> bool:
    """Whether a relative path leaves the folder it is resolved against (``a/../../b``)."""
    depth = 0
    for part in path.parts:
        depth += -1 if part == ".." else (0 if part == "." else 1)
        if depth < 0:
            return True
    return False


def _check_path(
    c: _Checker, m: dict[str, Node], key: str, path: str, value: str, recipe: Path | None
) -> None:
    """A file the recipe names, resolved against the recipe's folder: ``part.mesh`` (read only)
    must be relative; ``golden.path`` (written by a teach) must stay inside that folder, named
    relative to it or, for a recipe read from a file, absolute inside its folder
    (docs/decisions/0006-paths-stay-in-their-folders.md)."""
    if not value or value.startswith("builtin:"):
        return
    node = m.get(key)
    where = f"{path}.{key}"
    if "\x00" in value:
        c.fail(node, where, "a path cannot hold a NUL character")
    elif any(len(part.encode("utf-8", "surrogatepass")) > 255 for part in value.split("/")):
        c.fail(node, where, "a name in the path is longer than 255 bytes")
    elif PurePosixPath(value).is_absolute():
        folder = recipe.parent.resolve() if recipe is not None else None
        if path != "golden" or folder is None or not Path(value).resolve().is_relative_to(folder):
            c.fail(node, where, f"{value!r} is absolute; name it relative to the recipe's folder")
    elif path == "golden" and _climbs_out(PurePosixPath(value)):
        c.fail(node, where, f"{value!r} leaves the recipe's folder; golden data stays inside it")


def _check_name(c: _Checker, m: dict[str, Node], name: str) -> None:
    """The name is one file name: a cell keeps the golden set in ``DATA/golden/NAME-vVERSION``."""
    odd = any(ch in "/\\" or ord(ch) < 0x20 or ord(ch) == 0x7F for ch in name)
    if name and (odd or name.strip() in ("", ".", "..")):
        c.fail(m.get("name"), "recipe.name", f"{name!r} is not one file name (no /, \\, control)")
    elif len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:  # + "-vVERSION" <= 255
        c.fail(m.get("name"), "recipe.name", f"longer than {MAX_NAME_BYTES} bytes")


def parse(root: Node, source: str, path: Path | None = None) -> Recipe:
    c = _Checker()
    top = c.mapping(
        root,
        "recipe",
        {
            "schema",
            "id",
            "name",
            "version",
            "part",
            "pattern",
            "camera",
            "captures",
            "detection",
            "golden",
            "notes",
            "plan",
            "motion",
        },
    )
    schema = top.get("schema")
    if schema is not None and schema.value != SCHEMA:
        c.fail(schema, "schema", f"this cell reads {SCHEMA!r}, got {schema.value!r}")
    rid = c.number(top, "id", "recipe", 1, 65535, integer=True)
    name = c.text(top, "name", "recipe")
    _check_name(c, top, name)
    version = c.number(top, "version", "recipe", 1, 1 << 31, integer=True)

    pm = c.mapping(top.get("part"), "part", {"mesh", "material"})
    part = PartSpec(c.text(pm, "mesh", "part"), c.choice(pm, "material", "part", MATERIALS))
    _check_path(c, pm, "mesh", "part", part.mesh, path)

    pt = c.mapping(
        top.get("pattern"), "pattern", {"kind", "rog_mm", "levels", "colour", "brightness_pct"}
    )
    kind = c.choice(pt, "kind", "pattern", PATTERN_KINDS)
    pattern = PatternSettings(
        kind=kind,  # type: ignore[arg-type]
        # up to 1 m: a pattern screen's regions are sizes on its face, large in angle there
        rog_mm=c.number(pt, "rog_mm", "pattern", 0.01, 1000.0),
        # eq 30: the reference has one element; every other kind needs a sequence (eq 25)
        levels=c.number(
            pt, "levels", "pattern", 1 if kind == "reference" else 2, 4096, integer=True
        ),
        colour=c.flag(pt, "colour", "pattern", True),
        brightness_pct=c.number(pt, "brightness_pct", "pattern", 0.0, 100.0, default=100.0),
    )

    cm = c.mapping(top.get("camera"), "camera", {"exposure_us", "gain_db", "pixel_format"})
    camera = CameraDefaults(
        exposure_us=c.number(cm, "exposure_us", "camera", 1.0, 10_000_000.0),
        gain_db=c.number(cm, "gain_db", "camera", 0.0, 48.0, default=0.0),
        pixel_format=c.choice(cm, "pixel_format", "camera", PIXEL_FORMATS, "rgb8"),  # type: ignore[arg-type]
    )

    captures: list[Capture] = []
    caps = top.get("captures")
    if caps is None or not isinstance(caps.value, list) or not caps.value:
        c.fail(caps, "captures", "expected a non-empty list of captures")
    else:
        for i, node in enumerate(caps.value):
            p = f"captures[{i}]"
            m = c.mapping(
                node,
                p,
                {
                    "yaw_deg",
                    "pitch_deg",
                    "standoff_mm",
                    "roi",
                    "exposure_us",
                    "settle_s",
                    "pattern_shift",
                    "via",
                    "note",
                },
            )
            exp = m.get("exposure_us")
            captures.append(
                Capture(
                    yaw_deg=c.number(m, "yaw_deg", p, -90.0, 90.0),
                    pitch_deg=c.number(m, "pitch_deg", p, -90.0, 90.0),
                    standoff_mm=c.number(m, "standoff_mm", p, 10.0, 2000.0),
                    roi=_roi(c, m.get("roi"), f"{p}.roi"),
                    exposure_us=None if exp is None else c.number(m, "exposure_us", p, 1.0, 1e7),
                    settle_s=c.number(m, "settle_s", p, 0.0, 10.0, default=0.05),
                    pattern_shift=_shift(c, m.get("pattern_shift"), f"{p}.pattern_shift"),
                    via=_via(c, m.get("via"), f"{p}.via"),
                )
            )

    dm = c.mapping(
        top.get("detection") or Node({}, root.line),
        "detection",
        set(Detection.__dataclass_fields__),
    )
    d0 = Detection()
    detection = Detection(
        abs_bright=c.number(dm, "abs_bright", "detection", 0, 4095, d0.abs_bright),
        abs_dark=c.number(dm, "abs_dark", "detection", 0, 4095, d0.abs_dark),
        var_bright=c.number(dm, "var_bright", "detection", 0, 100, d0.var_bright),
        var_dark=c.number(dm, "var_dark", "detection", 0, 100, d0.var_dark),
        edge_px=c.number(dm, "edge_px", "detection", 0, 5, d0.edge_px, True),
        min_quality=c.number(dm, "min_quality", "detection", 0, 1, d0.min_quality),
        max_shift_px=c.number(dm, "max_shift_px", "detection", 0, 1000, d0.max_shift_px),
        min_area_px=c.number(dm, "min_area_px", "detection", 1, 1 << 20, d0.min_area_px, True),
        strong_dn=c.number(dm, "strong_dn", "detection", 0, 65535, d0.strong_dn),
        merge_distance_mm=c.number(
            dm, "merge_distance_mm", "detection", 0, 100, d0.merge_distance_mm
        ),
        local_shift_px=c.number(dm, "local_shift_px", "detection", 0, 8, d0.local_shift_px, True),
        envelope=c.flag(dm, "envelope", "detection", d0.envelope),
        envelope_dn=c.number(dm, "envelope_dn", "detection", 0, 4095, d0.envelope_dn),
        frame_clip_fraction=c.number(
            dm, "frame_clip_fraction", "detection", 0.5, 1, d0.frame_clip_fraction
        ),
        frame_mean_ratio=c.number(dm, "frame_mean_ratio", "detection", 1, 1e6, d0.frame_mean_ratio),
        frame_mean_floor=c.number(dm, "frame_mean_floor", "detection", 0, 1, d0.frame_mean_floor),
    )

    mm = (
        c.mapping(
            top["motion"], "motion", {"joint_speed_rad_s", "joint_accel_rad_s2", "retract_via"}
        )
        if "motion" in top
        else {}
    )
    m0 = Motion()
    motion = Motion(  # what the UR driver sends (drivers/ur_robot.py: 3.14 rad/s, 40 rad/s^2)
        c.number(mm, "joint_speed_rad_s", "motion", 0.01, 3.14, m0.joint_speed_rad_s),
        c.number(mm, "joint_accel_rad_s2", "motion", 0.01, 40.0, m0.joint_accel_rad_s2),
        _via(c, mm.get("retract_via"), "motion.retract_via"),
    )

    gm = c.mapping(top.get("golden"), "golden", {"path", "version"})
    golden = GoldenRef(c.text(gm, "path", "golden"), c.text(gm, "version", "golden", "") or None)
    _check_path(c, gm, "path", "golden", golden.path, path)
    if c.errors:
        raise SchemaError(source, c.errors)
    extra: dict[str, Any] = {k: top[k].plain() for k in ("notes", "plan") if k in top}
    return Recipe(
        int(rid),
        name,
        int(version),
        part,
        pattern,
        camera,
        tuple(captures),
        detection,
        golden,
        path,
        extra,
        motion,
    )


def load_recipe(path: str | Path) -> Recipe:
    """Read and validate a recipe file; raises :class:`SchemaError` naming line and field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SchemaError(str(p), [f"cannot read: {exc}"]) from exc
    return parse(load(text, str(p)), str(p), p.resolve())
