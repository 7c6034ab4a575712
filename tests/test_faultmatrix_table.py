"""The fault matrix's bookkeeping without a cell: row selection, the judgement of a row, the
generated tables in the doc (between their markers, the rest of the doc untouched)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell.compose.faultmatrix.runner import RowResult, judge
from cell.compose.faultmatrix.scenarios import BY_KEY, FAULTS, rows
from cell.compose.faultmatrix.table import kills_table, markers, table, write_section


def test_rows_select_faults_and_phases() -> None:
    assert len(rows()) == sum(len(f.phases) for f in FAULTS)
    assert [(f.key, p) for f, p in rows(["plc-drop@moving"])] == [("plc-drop", "moving")]
    assert {p for _f, p in rows(["plc-drop"])} == set(BY_KEY["plc-drop"].phases)
    assert not [f for f, _p in rows(skip_tags=("rtde",)) if "rtde" in f.tags]
    with pytest.raises(KeyError, match="no fault"):
        rows(["nonsense"])
    with pytest.raises(KeyError, match="no phase"):
        rows(["plc-no-ack@moving"])


def row(**kw: object) -> RowResult:
    r = RowResult("plc-drop", "PLC", "link dropped", "moving", verdict="INCOMPLETE")
    r.bin, r.aborted, r.alarms, r.next_ok, r.recovery_s = (
        "reject",
        True,
        ["PLC_LINK_LOST"],
        True,
        1.0,
    )
    for k, v in kw.items():
        setattr(r, k, v)
    return r


def test_judge_wants_the_alarm_the_abort_and_never_a_false_ok() -> None:
    fault = BY_KEY["plc-drop"]
    assert judge(row(), fault)
    assert not judge(row(false_ok=True), fault)
    assert not judge(row(lost=1), fault)
    assert not judge(row(alarms=[]), fault)
    assert not judge(row(aborted=False), fault)
    assert not judge(row(self_recovered=True), fault)
    assert not judge(row(next_ok=False), fault)
    tolerated = BY_KEY["plc-slow"]
    assert judge(row(verdict="NOK", aborted=False, alarms=[]), tolerated)
    assert not judge(row(verdict="INCOMPLETE", aborted=False, alarms=[]), tolerated)


def test_tables_replace_only_their_section(tmp_path: Path) -> None:
    doc = tmp_path / "reliability.md"
    doc.write_text("# Reliability\n\n## Fuzzing\nkept\n")
    meta = {"finished": "now", "wall_s": 1.0, "cpus": 2, "load_1_5_15": [1, 2, 3]}
    write_section("fault-matrix", table([row(), row(recovery_s=2.5)], meta), doc)
    text = doc.read_text()
    assert "## Fuzzing\nkept" in text and text.count(markers("fault-matrix")[0]) == 1
    assert "| PLC: link dropped | moving | 2 |" in text and "| 2.5 s |" in text
    write_section("fault-matrix", table([row(false_ok=True)], meta), doc)
    text = doc.read_text()
    assert text.count(markers("fault-matrix")[0]) == 1 and "| 2.5 s |" not in text
    kills = {"kills": 50, "wall_s": 9.0, "load_1_5_15": [1, 1, 1], "committed_before_each": [3]}
    kills |= {"in_flight": 4, "in_flight_ok": 0, "in_flight_not_recovered": 0}
    kills |= {"lost_or_changed": 0, "failed_starts": 0}
    write_section("controller-kills", kills_table(kills), doc)
    kills |= {"kills_in_flight": 4, "reteaches": 1}
    write_section("controller-kills", kills_table(kills), doc)
    assert "| 50 | 4 | 3 | 4 | 0 | 0 | 0 | 0 | 1 |" in doc.read_text()
    assert "## Fuzzing\nkept" in doc.read_text()
