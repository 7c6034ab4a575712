"""The controller SIGKILLed at random moments of its shift and restarted (issue 19): ``cell run
--start`` on the full simulated cell, its twins its children. After every kill each committed
result is there unchanged, and each part that was in flight comes back INCOMPLETE after the
restart, never OK. ``make fault-matrix`` does it 50 times (docs/reliability.md); here 3."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell.compose.faultmatrix.kills import kill_shift, prepare

pytestmark = pytest.mark.slow


@pytest.mark.timeout(600)  # teach, then three starts of cell run and their kills
def test_killed_and_restarted_controller_loses_nothing_and_passes_no_part_in_flight(
    tmp_path: Path,
) -> None:
    config = prepare(tmp_path, robot_host="127.0.0.84")
    lines: list[str] = []
    report = kill_shift(config, kills=3, seed=7, say=lines.append, warmup_parts=1)
    assert report.kills == 3, report
    assert report.failed_starts == 0, report
    assert report.lost_or_changed == 0, report
    assert report.in_flight_ok == 0 and report.in_flight_not_recovered == 0, report
    assert report.clean, (report, lines)
    assert report.committed_before_each[-1] >= 1, lines  # the shift did inspect between kills
