"""A quick sample of the fault matrix (``make fault-matrix`` runs all of it, docs/reliability.md):
the full simulated cell, a part with a defect the fault-free cell finds, a fault injected
through its twin's fault port when the phase begins. Each row: never OK, no committed record
lost or changed, the expected alarm and state, back to inspecting after the operator's reset."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from cell.compose.faultmatrix.matrix import run_matrix
from cell.compose.faultmatrix.scenarios import rows

pytestmark = pytest.mark.slow

SAMPLE = ["plc-heartbeat@capture", "camera-stale@capture", "host-store-writer@wait_part"]


@pytest.mark.timeout(600)  # teach, the defect chosen, three rows, on a shared 2-core machine
def test_a_sample_of_the_fault_matrix(tmp_path: Path) -> None:
    results = asyncio.run(run_matrix(tmp_path, rows(SAMPLE), robot_host="127.0.0.85"))
    assert [f"{r.key}@{r.phase}" for r in results] == SAMPLE
    for r in results:
        assert not r.false_ok, r
        assert r.lost == 0, r
        assert r.verdict.split()[0] in ("NOK", "INCOMPLETE"), r  # '(not stored)': store locked
        assert r.bin == "reject", r
        assert r.next_ok, r
        assert r.expected, r
        assert not r.cell_stalled, r  # the scan loop kept scanning (a locked store waited in it)
    stale = results[1]  # a stale frame is the camera's fault: its alarm, latched; the line ran on
    assert "CAMERA_FAULT" in stale.alarms and not stale.aborted, stale
