"""Per-capture time distributions from the store's timings, against issue 6's targets."""

import json

import pytest

from cell.results.report import ShiftPart, write_report
from cell.results.store import ResultStore
from cell.results.timing import headline, stage_timings, table


def cycle(store, serial, cycle_s, captures, compare_s=None, storing_s=0.0):
    """One finished part: 0.4 s motion and 0.1 s settle per cycle, ``captures`` exposures, and
    ``storing_s`` between the cycle's end and the part's last write."""
    pid = store.begin_part(serial, 1)
    for i, exposure_s in enumerate(captures):
        t = {"capture_s": exposure_s}
        if compare_s is not None:
            t["compare_s"] = compare_s
        store.add_capture(
            pid,
            i,
            yaw_deg=0,
            pitch_deg=0,
            image_path=None,
            overlay_path=None,
            dx_px=0,
            dy_px=0,
            quality=1,
            outcome="clean",
            reason="",
            timings=t,
        )
    timings = {"motion_s": 0.4, "settle_s": 0.1, "compare_wait_s": 0.02, "cycle_s": cycle_s}
    store.finish_part(pid, "OK", "clean", cycle_s, timings)
    with store.db:
        store.db.execute(
            "UPDATE parts SET finished_at = started_at + ? WHERE id = ?", (cycle_s + storing_s, pid)
        )


def by_stage(rows):
    return {r.stage: r for r in rows}


def test_overhead_is_what_motion_settle_and_exposure_leave(tmp_path):
    with ResultStore(tmp_path) as store:
        cycle(store, 1, 1.0, [0.2, 0.2])  # 1.0 - 0.4 - 0.1 - 0.4 = 0.1 s over 2 captures
        cycle(store, 2, 1.2, [0.2, 0.2])  # 0.3 s over 2
        store.begin_part(3, 1)  # in progress, then recovered: no timings, left out
        store.close()
        store.open()
        rows = by_stage(stage_timings(store))
    assert rows["overhead"].values_ms == pytest.approx((50.0, 150.0))
    assert rows["overhead"].median_ms == pytest.approx(100.0)
    assert rows["overhead"].max_ms == pytest.approx(150.0)
    assert rows["overhead"].met is False  # p95 145 ms > 50 ms
    assert rows["render"].n == 4 and rows["render"].median_ms == pytest.approx(200.0)
    assert rows["motion"].values_ms == pytest.approx((200.0, 200.0))
    assert rows["settle"].median_ms == pytest.approx(50.0)
    assert rows["wait"].median_ms == pytest.approx(10.0)
    assert rows["compare"].n == 0 and rows["compare"].met is None  # the engine does not say
    assert rows["store"].values_ms == pytest.approx((0.0, 0.0), abs=1e-3)


def test_storing_a_cycle_counts_in_the_overhead_the_line_sees(tmp_path):
    with ResultStore(tmp_path) as store:
        cycle(store, 1, 0.92, [0.2, 0.2], storing_s=0.2)  # 10 ms + 100 ms per capture
        rows = by_stage(stage_timings(store))
    assert rows["overhead"].median_ms == pytest.approx(10.0) and rows["overhead"].met
    assert rows["store"].median_ms == pytest.approx(100.0, abs=1e-3)
    assert rows["overhead_store"].median_ms == pytest.approx(110.0, abs=1e-3)
    assert rows["overhead_store"].met is False


def test_recorded_compare_times_meet_or_miss_their_target(tmp_path):
    with ResultStore(tmp_path) as store:
        cycle(store, 1, 0.92, [0.2, 0.2], compare_s=0.025)
        rows = stage_timings(store)
    s = by_stage(rows)
    assert s["compare"].median_ms == pytest.approx(25.0) and s["compare"].met is True
    assert s["overhead"].median_ms == pytest.approx(10.0) and s["overhead"].met is True
    assert headline(rows) == {
        "overhead_ms_median": 10.0,
        "overhead_ms_p95": 10.0,
        "overhead_with_store_ms_p95": 10.0,
        "compare_ms_p95": 25.0,
        "compare_wait_ms_p95": 10.0,
    }
    text = table(rows)
    assert "pattern upload" in text and "not recorded" in text and " met" in text


def test_report_shows_the_timings_against_the_targets(tmp_path):
    with ResultStore(tmp_path / "store") as store:
        cycle(store, 1, 1.2, [0.2, 0.2])
        rows = [r.to_dict() for r in stage_timings(store)]
    path = write_report([ShiftPart(1, [], "OK", cycle_s=1.2)], tmp_path, {}, rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    overhead = next(r for r in summary["timing_per_capture"] if r["stage"] == "overhead")
    assert (overhead["median_ms"], overhead["target_ms"], overhead["met"]) == (150.0, 50.0, False)
    page = path.read_text()
    assert "Time per capture" in page and "missed" in page and "not recorded" in page
