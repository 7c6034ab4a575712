"""docs/plc-register-map.md agrees with cell/protocols/plc_map.py (and the PackML and result
numbering with cell.hal / cell.packml)."""

from __future__ import annotations

import re
from enum import IntEnum
from pathlib import Path

import pytest

from cell.hal import PlcResult
from cell.protocols import plc_map

DOC = Path(__file__).resolve().parents[1] / "docs" / "plc-register-map.md"

PACKML = {
    0: "Undefined",
    1: "Clearing",
    2: "Stopped",
    3: "Starting",
    4: "Idle",
    5: "Suspended",
    6: "Execute",
    7: "Stopping",
    8: "Aborting",
    9: "Aborted",
    10: "Holding",
    11: "Held",
    12: "Unholding",
    13: "Suspending",
    14: "Unsuspending",
    15: "Resetting",
    16: "Completing",
    17: "Complete",
}


def _sections() -> dict[str, list[list[str]]]:
    """Heading -> the rows (cells stripped, backticks removed) of the tables under it."""
    sections: dict[str, list[list[str]]] = {}
    heading = ""
    for line in DOC.read_text().splitlines():
        if line.startswith("## "):
            heading = line[3:].strip()
            sections[heading] = []
        elif line.startswith("|") and heading:
            cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                sections[heading].append(cells)
    return sections


def _table(prefix: str) -> dict[int, str]:
    matches = [rows for title, rows in _sections().items() if title.startswith(prefix)]
    assert len(matches) == 1, f"one section starting {prefix!r} expected"
    header, *rows = matches[0]
    assert header[0] in ("Address", "Number", "Code"), header
    return {int(r[0]): r[1] for r in rows}


@pytest.mark.parametrize(
    ("title", "table", "block"),
    [
        ("Discrete inputs", plc_map.DiscreteInput, plc_map.DISCRETE_INPUTS),
        ("Input registers", plc_map.InputRegister, plc_map.INPUT_REGISTERS),
        ("Coils", plc_map.Coil, plc_map.COILS),
        ("Holding registers", plc_map.HoldingRegister, plc_map.HOLDING_REGISTERS),
    ],
)
def test_block_table_matches_the_map(
    title: str, table: type[IntEnum], block: plc_map.Block
) -> None:
    documented = _table(title)
    assert documented == {m.value: m.name.lower() for m in table}
    assert sorted(documented) == list(range(block.start, block.start + block.count))


def test_unit_id_is_documented() -> None:
    assert f"unit id {plc_map.UNIT_ID}" in DOC.read_text()


def test_result_codes_match_plc_result() -> None:
    assert _table("Result codes") == {m.value: m.name.lower() for m in PlcResult}


def test_packml_numbers_are_the_opc_ua_ones() -> None:
    assert _table("PackML state numbers") == PACKML


def test_packml_numbers_match_the_controller_state_machine() -> None:
    packml = pytest.importorskip("cell.packml")
    assert {m.value: m.name.capitalize() for m in packml.State} == PACKML
