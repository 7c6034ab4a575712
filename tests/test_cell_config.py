"""The cell's config: the built-in cells, the real-cell example, the data folder and the recipe
list, with errors that name the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell import config

ROOT = Path(__file__).resolve().parents[1]


def test_the_sim_cell_has_all_four_devices_behind_twins():
    cfg = config.load(None)
    assert {n: d.backend for n, d in cfg.devices.items()} == {
        "plc": "modbus",
        "screen": "serial",
        "camera": "sim",
        "robot": "ur-rtde",
    }
    assert all(cfg.is_simulated(n) for n in cfg.devices)
    assert [p.name for p in cfg.recipes] == ["emblem-interlaced-xy.yaml"]
    assert all(p.is_file() for p in cfg.recipes)
    assert cfg.data_dir == Path("runs/sim-cell")
    assert config.load(ROOT / "cell" / "data" / "sim-cell.yaml").recipes[0].is_file()


def test_the_real_cell_example_spawns_nothing():
    cfg = config.load("real-cell.example")
    assert not any(cfg.is_simulated(n) for n in cfg.devices)
    assert cfg.devices["robot"].options["host"] == "192.0.2.20"
    assert cfg.devices["camera"].backend == "opencv"


def test_data_dir_override():
    cfg = config.load("backbone-cell")
    assert cfg.with_data_dir(None) is cfg
    assert cfg.with_data_dir("/tmp/x").data_dir == Path("/tmp/x")


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"devices": {}, "recipes": ["nope.yaml"]}, "recipes"),
        ({"devices": {}, "recipes": "one.yaml"}, "recipes"),
        ({"devices": {"robot": {"backend": "kuka"}}}, "devices.robot.backend"),
        ({"devices": {}, "datadir": "x"}, "top level"),
        # a count of parts, not a duration: 2.5 or 0 parts in a row mean nothing
        (
            {"cell": {"device_fault_abort_after": 2.5}, "devices": {}},
            "cell.device_fault_abort_after",
        ),
        ({"cell": {"device_fault_abort_after": 0}, "devices": {}}, "cell.device_fault_abort_after"),
        (
            {"cell": {"device_fault_abort_after": True}, "devices": {}},
            "cell.device_fault_abort_after",
        ),
    ],
)
def test_bad_configs_name_the_field(data, field):
    with pytest.raises(config.ConfigError, match=field):
        config.parse(data, "my.yaml")


def test_device_fault_abort_after_is_a_count():
    cfg = config.parse({"cell": {"device_fault_abort_after": 1}, "devices": {}}, "my.yaml")
    assert cfg.cell.device_fault_abort_after == 1 and isinstance(
        cfg.cell.device_fault_abort_after, int
    )
