"""The cell's config file: which backend each device uses and where it is.

A config is YAML (see cell/data/sim-cell.yaml, the all-simulated cell). Loading validates it and
names the offending field in every error, before anything connects or moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from cell.lighting import DEFAULT_LIGHTS, LightingError, LightSource, parse_lights

DEVICES = ("plc", "screen", "camera", "robot")
BACKENDS: dict[str, tuple[str, ...]] = {
    "plc": ("modbus", "none"),
    "screen": ("serial", "none"),
    "camera": ("opencv", "sim", "none"),
    "robot": ("ur-rtde", "sim", "none"),
}


class ConfigError(ValueError):
    """A config value is wrong; the message names the file and field."""


@dataclass(frozen=True)
class TwinSpec:
    """Start the device's twin as its own process (``cell twin NAME``) and connect to it."""

    spawn: bool = False
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class DeviceConfig:
    name: str
    backend: str
    options: dict[str, Any] = field(default_factory=dict)
    twin: TwinSpec = TwinSpec()


@dataclass(frozen=True)
class CellSettings:
    name: str = "cell"
    scan_period_s: float = 0.05
    heartbeat_period_s: float = 0.5
    result_ack_timeout_s: float = 10.0
    cycle_timeout_s: float = 120.0
    plc_heartbeat_timeout_s: float = 3.0
    # a device fault (screen, camera, robot) in this many parts in a row aborts the cell: a dead
    # device must not reject the line's whole production, one INCOMPLETE part at a time
    device_fault_abort_after: int = 3


@dataclass(frozen=True)
class CellConfig:
    source: str
    cell: CellSettings
    devices: dict[str, DeviceConfig]
    recipes_dir: Path
    # The recipe files the cell runs (``recipes:``); empty = every *.yaml in recipes_dir.
    recipes: tuple[Path, ...] = ()
    # The cell's one data folder: results store, golden sets (``data_dir:``, ``--data DIR``).
    data_dir: Path = Path("runs/cell")
    # The cell's light sources (``lights:``; cell.lighting): kind, pixels, mount.
    lights: tuple[LightSource, ...] = DEFAULT_LIGHTS

    def with_data_dir(self, data_dir: str | Path | None) -> CellConfig:
        """The same cell with its data folder moved (``--data DIR``); None keeps it."""
        return self if data_dir is None else replace(self, data_dir=Path(data_dir))

    def is_simulated(self, name: str) -> bool:
        """Whether a device is served by a twin (spawned, or the in-process camera twin)."""
        dev = self.devices[name]
        return dev.twin.spawn or dev.backend == "sim"


def _fail(source: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {msg}")


def _field(where: str, key: Any) -> str:
    """``where.key``, or ``where['odd key']`` for a key that is not a plain name."""
    return f"{where}.{key}" if isinstance(key, str) and key.isidentifier() else f"{where}[{key!r}]"


def _number(source: str, where: str, value: Any, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(source, where, f"expected a number, got {value!r}")
    if positive and value <= 0:
        raise _fail(source, where, f"must be > 0, got {value!r}")
    return float(value)


def _count(source: str, where: str, value: Any) -> int:
    """A whole number of things, at least one (a count of parts, not a measure)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, where, f"expected a whole number, got {value!r}")
    if value < 1:
        raise _fail(source, where, f"must be >= 1, got {value!r}")
    return value


# CellSettings fields that count things (the others are durations in seconds)
_COUNTS = ("device_fault_abort_after",)


def parse(data: Any, source: str = "<config>", base_dir: Path | None = None) -> CellConfig:
    """Validate a config mapping (as loaded from YAML)."""
    if not isinstance(data, dict):
        raise _fail(source, "top level", "expected a mapping with 'cell' and 'devices'")
    unknown = set(data) - {"cell", "devices", "recipes_dir", "recipes", "data_dir", "lights"}
    if unknown:
        raise _fail(source, "top level", f"unknown keys {sorted(unknown, key=repr)}")

    raw_cell = data.get("cell", {}) or {}
    if not isinstance(raw_cell, dict):
        raise _fail(source, "cell", "expected a mapping")
    defaults = CellSettings()
    settings: dict[str, Any] = {}
    for key, value in raw_cell.items():
        if key not in CellSettings.__dataclass_fields__:
            raise _fail(
                source, _field("cell", key), f"unknown setting; known: {sorted(vars(defaults))}"
            )
        if key == "name":
            settings[key] = _name(source, "cell.name", value)
        elif key in _COUNTS:
            settings[key] = _count(source, f"cell.{key}", value)
        else:
            settings[key] = _number(source, f"cell.{key}", value)
    cell = CellSettings(**settings)

    raw_devices = data.get("devices")
    if not isinstance(raw_devices, dict):
        raise _fail(source, "devices", "expected a mapping of device name to settings")
    devices: dict[str, DeviceConfig] = {}
    for name in DEVICES:
        raw = raw_devices.get(name, {"backend": "none"})
        where = f"devices.{name}"
        if not isinstance(raw, dict):
            raise _fail(source, where, "expected a mapping with 'backend'")
        backend = raw.get("backend")
        if backend not in BACKENDS[name]:
            raise _fail(
                source, f"{where}.backend", f"{backend!r} is not one of {', '.join(BACKENDS[name])}"
            )
        twin_raw = raw.get("twin", {}) or {}
        if not isinstance(twin_raw, dict):
            raise _fail(source, f"{where}.twin", "expected a mapping (spawn, args)")
        if set(twin_raw) - {"spawn", "args"}:
            extra_keys = sorted(set(twin_raw) - {"spawn", "args"}, key=repr)
            raise _fail(source, f"{where}.twin", f"unknown keys {extra_keys}; known: args, spawn")
        spawn = twin_raw.get("spawn", False)
        if not isinstance(spawn, bool):
            raise _fail(source, f"{where}.twin.spawn", f"expected true or false, got {spawn!r}")
        args = twin_raw.get("args", [])
        if not isinstance(args, list) or not all(
            isinstance(a, str | int | float) and not isinstance(a, bool) for a in args
        ):
            raise _fail(source, f"{where}.twin.args", "expected a list of strings")
        twin = TwinSpec(spawn=spawn, args=tuple(str(a) for a in args))
        options = {k: v for k, v in raw.items() if k not in ("backend", "twin")}
        devices[name] = DeviceConfig(name, str(backend), options, twin)
    extra = set(raw_devices) - set(DEVICES)
    if extra:
        raise _fail(
            source, "devices", f"unknown devices {sorted(extra, key=repr)}; known: {DEVICES}"
        )

    recipes = _path(source, "recipes_dir", data.get("recipes_dir", "recipes"), base_dir)
    files_raw = data.get("recipes", []) or []
    if not isinstance(files_raw, list) or not all(isinstance(f, str) for f in files_raw):
        raise _fail(source, "recipes", "expected a list of recipe file paths")
    files = tuple(_path(source, f"recipes[{i}]", f, base_dir) for i, f in enumerate(files_raw))
    for i, f in enumerate(files):
        if not _exists(source, f"recipes[{i}]", f, file=True):
            raise _fail(source, f"recipes[{i}]", f"no recipe file {f}")
    data_dir = _inside(source, "data_dir", data.get("data_dir", f"runs/{cell.name}"))
    return CellConfig(
        source=source,
        cell=cell,
        devices=devices,
        recipes_dir=recipes,
        recipes=files,
        data_dir=data_dir,
        lights=_lights(source, data.get("lights")),
    )


def _name(source: str, where: str, value: Any) -> str:
    """The cell's name: one file name (the default data folder is ``runs/NAME``)."""
    if isinstance(value, bool) or not isinstance(value, str | int):
        raise _fail(source, where, f"expected text, got {value!r}")
    name = str(value)
    odd = any(ch in "/\\" or ord(ch) < 0x20 or ord(ch) == 0x7F for ch in name)
    if odd or name.strip() in ("", ".", ".."):
        raise _fail(source, where, f"{name!r} is not one file name (no /, \\, control)")
    return name


def _inside(source: str, where: str, value: Any) -> Path:
    """A path as written: absolute, or relative without climbing out of its folder."""
    if not isinstance(value, str) or not value or "\x00" in value:
        raise _fail(source, where, f"expected a path, got {value!r}")
    p = Path(value)
    depth = 0
    for part in () if p.is_absolute() else p.parts:
        depth += -1 if part == ".." else 1
        if depth < 0:
            raise _fail(source, where, f"{value!r} leaves its folder; use an absolute path")
    return p


def _lights(source: str, raw: Any) -> tuple[LightSource, ...]:
    try:
        return parse_lights(raw)
    except LightingError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def _path(source: str, where: str, value: Any, base_dir: Path | None) -> Path:
    """A path from the config: absolute as it is (the integrator's choice, such as
    /var/lib/inspection-cell); relative, the first that exists beside the config file, from the
    current folder, or in the repository (the built-in configs live in cell/data/ and name
    repository paths such as recipes/). A relative path stays inside the folder it is resolved
    against: one that climbs out with ``..`` is refused
    (docs/decisions/0006-paths-stay-in-their-folders.md)."""
    p = _inside(source, where, value)
    if p.is_absolute():
        return p
    for base in (base_dir, Path.cwd(), REPOSITORY):
        if base is not None and _exists(source, where, base / p):
            return base / p
    return p


def _exists(source: str, where: str, path: Path, *, file: bool = False) -> bool:
    """``path.exists()`` (or ``is_file()``), with what the OS refuses to look up (a name too
    long, say) as a ConfigError naming the field."""
    try:
        return path.is_file() if file else path.exists()
    except OSError as exc:
        raise _fail(source, where, f"cannot look up {str(path)[:80]!r}: {exc.strerror}") from None


BUILT_IN = ("sim-cell", "backbone-cell", "real-cell.example")
REPOSITORY = Path(__file__).resolve().parents[1]


def load(path: str | Path | None = None) -> CellConfig:
    """Load a config file; ``None`` loads the built-in all-simulated cell, and a built-in name
    (sim-cell, backbone-cell, real-cell.example) that config from cell/data/."""
    if path is None or str(path) in BUILT_IN:
        name = f"{path or 'sim-cell'}.yaml"
        text = resources.files("cell").joinpath(f"data/{name}").read_text()
        source, base = f"{name} (built in)", None
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read config: {exc}") from exc
        source, base = str(p), p.parent
    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise ConfigError(f"{source}: not valid YAML: nested too deeply") from None
    except Exception as exc:  # YAMLError, and what PyYAML's constructors raise on bad tags
        raise ConfigError(f"{source}: not valid YAML: {exc}") from exc
    return parse(data, source, base)
