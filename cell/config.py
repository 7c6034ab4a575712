"""The cell's config file: which backend each device uses and where it is.

A config is YAML (see cell/data/sim-cell.yaml, the all-simulated cell). Loading validates it and
names the offending field in every error, before anything connects or moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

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


@dataclass(frozen=True)
class CellConfig:
    source: str
    cell: CellSettings
    devices: dict[str, DeviceConfig]
    recipes_dir: Path


def _fail(source: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {msg}")


def _number(source: str, where: str, value: Any, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(source, where, f"expected a number, got {value!r}")
    if positive and value <= 0:
        raise _fail(source, where, f"must be > 0, got {value!r}")
    return float(value)


def parse(data: Any, source: str = "<config>", base_dir: Path | None = None) -> CellConfig:
    """Validate a config mapping (as loaded from YAML)."""
    if not isinstance(data, dict):
        raise _fail(source, "top level", "expected a mapping with 'cell' and 'devices'")
    unknown = set(data) - {"cell", "devices", "recipes_dir"}
    if unknown:
        raise _fail(source, "top level", f"unknown keys {sorted(unknown)}")

    raw_cell = data.get("cell", {}) or {}
    if not isinstance(raw_cell, dict):
        raise _fail(source, "cell", "expected a mapping")
    defaults = CellSettings()
    settings: dict[str, Any] = {}
    for key, value in raw_cell.items():
        if not hasattr(defaults, key):
            raise _fail(source, f"cell.{key}", f"unknown setting; known: {sorted(vars(defaults))}")
        settings[key] = str(value) if key == "name" else _number(source, f"cell.{key}", value)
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
        args = twin_raw.get("args", [])
        if not isinstance(args, list):
            raise _fail(source, f"{where}.twin.args", "expected a list of strings")
        twin = TwinSpec(spawn=bool(twin_raw.get("spawn", False)), args=tuple(str(a) for a in args))
        options = {k: v for k, v in raw.items() if k not in ("backend", "twin")}
        devices[name] = DeviceConfig(name, str(backend), options, twin)
    extra = set(raw_devices) - set(DEVICES)
    if extra:
        raise _fail(source, "devices", f"unknown devices {sorted(extra)}; known: {DEVICES}")

    recipes = Path(str(data.get("recipes_dir", "recipes")))
    if not recipes.is_absolute() and base_dir is not None:
        recipes = base_dir / recipes
    return CellConfig(source=source, cell=cell, devices=devices, recipes_dir=recipes)


def load(path: str | Path | None = None) -> CellConfig:
    """Load a config file; ``None`` loads the built-in all-simulated cell."""
    if path is None:
        text = resources.files("cell").joinpath("data/sim-cell.yaml").read_text()
        source, base = "sim-cell.yaml (built in)", Path.cwd()
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read config: {exc}") from exc
        source, base = str(p), p.parent
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from exc
    return parse(data, source, base)
