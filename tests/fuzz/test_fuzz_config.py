"""Fuzzing the cell config (cell.config): the built-in configs mutated one field at a time, and
their texts edited, parse or are refused with a ConfigError that names the file and the field;
relative paths never climb out of their folder."""

from __future__ import annotations

import math
import re
from pathlib import Path, PurePosixPath
from typing import Any

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from cell import config

from .strategies import ESCAPING, INSIDE, mutated, mutated_text

DATA = Path(config.__file__).resolve().parent / "data"
NAMES = ("sim-cell", "backbone-cell", "real-cell.example")
TEXTS = {n: (DATA / f"{n}.yaml").read_text() for n in NAMES}
BASES = {n: yaml.safe_load(t) for n, t in TEXTS.items()}
SOURCE = "fuzz.yaml"
WHERE = re.compile(r"^fuzz\.yaml: (top level|[A-Za-z_]\w*(?:\[[^\n]*?\]|\.\w+)*): \S", re.DOTALL)


def assert_sound(cfg: config.CellConfig) -> None:
    """What a parsed config promises the rest of the cell."""
    assert set(cfg.devices) == set(config.DEVICES)
    for name, dev in cfg.devices.items():
        assert dev.backend in config.BACKENDS[name]
        assert isinstance(dev.twin.spawn, bool)
        assert all(isinstance(a, str) for a in dev.twin.args)
    for key in config.CellSettings.__dataclass_fields__:
        value = getattr(cfg.cell, key)
        if key == "name":
            assert isinstance(value, str) and "/" not in value and value.strip() not in ("", "..")
        elif key == "device_fault_abort_after":  # a count of parts, not a duration
            assert isinstance(value, int) and not isinstance(value, bool) and value >= 1
        else:
            assert isinstance(value, float) and math.isfinite(value) and value > 0
    for path in (cfg.data_dir, cfg.recipes_dir, *cfg.recipes):
        assert isinstance(path, Path)
    assert all(p.is_file() for p in cfg.recipes)


def assert_clear(err: config.ConfigError) -> None:
    assert WHERE.match(str(err)), f"unclear config error: {err}"


def climbs_out(path: str) -> bool:
    depth = 0
    for part in PurePosixPath(path).parts:
        depth += -1 if part == ".." else (0 if part == "." else 1)
        if depth < 0:
            return True
    return False


@given(st.sampled_from(NAMES).flatmap(lambda n: mutated(BASES[n])))
def test_mutated_configs_parse_or_name_the_field(case: tuple[Any, tuple[Any, ...], str]) -> None:
    doc, path, _op = case
    try:
        cfg = config.parse(doc, SOURCE)
    except config.ConfigError as err:
        assert_clear(err)
        head = str(path[0])
        named = str(err).split(": ", 2)[1]
        assert named in ("top level", "devices") or named.startswith(head), (path, str(err))
    else:
        assert_sound(cfg)


@given(st.sampled_from(NAMES).flatmap(lambda n: mutated_text(TEXTS[n])))
def test_edited_config_texts_load_or_fail_clearly(tmp_path_factory, text: str) -> None:
    path = tmp_path_factory.getbasetemp() / "fuzz.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    try:
        cfg = config.load(path)
    except config.ConfigError as err:
        message = str(err)
        assert message.startswith(f"{path}: ") and len(message) > len(f"{path}: ")
    else:
        assert_sound(cfg)


@given(st.sampled_from(["recipes_dir", "recipes", "data_dir"]), ESCAPING | INSIDE)
def test_relative_config_paths_stay_in_their_folder(key: str, path: str) -> None:
    doc = {**BASES["backbone-cell"], key: [path] if key == "recipes" else path}
    where = "recipes[0]" if key == "recipes" else key
    climbs = not PurePosixPath(path).is_absolute() and climbs_out(path)
    try:
        cfg = config.parse(doc, SOURCE)
    except config.ConfigError as err:
        assert_clear(err)
        assert f": {where}: " in str(err)
        assert ("leaves its folder" in str(err)) == climbs, (path, str(err))
    else:
        assert not climbs, path
        assert_sound(cfg)


# ------------------------------------------------------------- what the fuzzing found (plain)


@pytest.mark.parametrize(
    ("data", "where"),
    [
        ({"devices": {}, 1: "x", "b": 2}, "top level"),  # was a TypeError (sorting 1 and "b")
        ({"devices": {1: {}, "arm": {}}}, "devices"),  # the same for devices
        ({"devices": {}, "cell": {1: 2}}, "cell[1]"),  # was hasattr's TypeError
        ({"devices": {}, "cell": {"__class__": 2}}, "cell.__class__"),  # was a TypeError
        ({"devices": {}, "cell": {"scan_period_s": float("nan")}}, "cell.scan_period_s"),
        ({"devices": {}, "cell": {"cycle_timeout_s": float("inf")}}, "cell.cycle_timeout_s"),
        ({"devices": {}, "cell": {"name": None}}, "cell.name"),  # was the name "None"
        ({"devices": {}, "cell": {"name": "../../etc"}}, "cell.name"),  # runs/../../etc
        ({"devices": {"plc": {"backend": "modbus", "twin": {"spawn": "no"}}}}, "twin.spawn"),
        ({"devices": {"plc": {"backend": "modbus", "twin": {"spwan": True}}}}, "devices.plc.twin"),
        ({"devices": {"plc": {"backend": "none", "twin": {"args": [{}]}}}}, "twin.args"),
        ({"devices": {}, "data_dir": None}, "data_dir"),  # was the folder "None"
        ({"devices": {}, "data_dir": "../../elsewhere"}, "data_dir"),
        ({"devices": {}, "recipes_dir": ["recipes"]}, "recipes_dir"),
        ({"devices": {}, "recipes": ["../../etc/passwd"]}, "recipes[0]"),
        ({"devices": {}, "recipes": ["a" * 300]}, "recipes[0]"),  # was OSError ENAMETOOLONG
        ({"devices": {}, "recipes_dir": "a" * 300}, "recipes_dir"),
    ],
)
def test_found_configs_that_crashed_or_passed_are_refused(data: Any, where: str) -> None:
    with pytest.raises(config.ConfigError, match=re.escape(where)):
        config.parse(data, SOURCE)


@pytest.mark.parametrize(
    "content", [b"\xff\xfe\x00cell: {}\n", b"cell: !!timestamp x\n", b"[" * 1500 + b"]" * 1500]
)
def test_found_config_files_that_broke_the_loader(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    with pytest.raises(config.ConfigError, match=r"bad\.yaml: (cannot read|not valid YAML)"):
        config.load(path)


def test_absolute_paths_are_the_integrators_choice() -> None:
    cfg = config.load("real-cell.example")
    assert cfg.data_dir == Path("/var/lib/inspection-cell")
    assert config.parse({"devices": {}, "data_dir": "/srv/cell"}, SOURCE).data_dir == Path(
        "/srv/cell"
    )
