import csv
import subprocess
import sys

import numpy as np
import pytest

from cell.cycle import CaptureOutcome, Defect
from cell.results.store import ResultStore
from cell.status import Verdict


def test_part_lifecycle_images_and_csv(tmp_path):
    with ResultStore(tmp_path) as store:
        pid = store.begin_part(42, 1, "plate", 3, "g1")
        img = np.zeros((8, 9, 3), np.uint8)
        img[..., 0] = 255
        rel = store.save_image(pid, "c0", img)
        cid = store.add_capture(
            pid,
            0,
            yaw_deg=0,
            pitch_deg=10,
            image_path=rel,
            overlay_path=None,
            dx_px=0.1,
            dy_px=0.2,
            quality=0.9,
            outcome=CaptureOutcome.DEFECT,
            reason="1",
        )
        first = store.add_defect(pid, cid, Defect(0, "dark", 5, 12.0, (3.0, 4.0), (1.0, 2.0, 0.5)))
        again = Defect(1, "dark", 6, 11.0, (5.0, 6.0), (1.1, 2.0, 0.5), merged_into=0)
        store.add_defect(pid, None, again, merged_into=first)
        store.finish_part(pid, Verdict.NOK, "1 defect", 2.5)
        row = store.parts()[0]
        assert (row.serial, row.verdict, row.golden_version) == (42, Verdict.NOK, "g1")
        (cap,) = store.captures_of(pid)
        assert (cap.index, cap.outcome, cap.image_path) == (0, CaptureOutcome.DEFECT, rel)
        d0, d1 = store.defects_of(pid)
        assert d0.point_mm == (1.0, 2.0, 0.5) and (d0.x_px, d0.area_px) == (3.0, 5)
        assert d1.merged_into == d0.id and d1.capture_id is None
        assert (tmp_path / rel).exists()
        assert store.export_csv(tmp_path / "out.csv") == 1
    with open(tmp_path / "out.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["verdict"] == "NOK" and rows[0]["defects"] == "1"


def test_bad_verdict_is_refused(tmp_path):
    with ResultStore(tmp_path) as store:
        pid = store.begin_part(1, 1)
        with pytest.raises(ValueError, match="OK, NOK or INCOMPLETE"):
            store.finish_part(pid, "PASS", "", 0)


def test_a_killed_writer_leaves_an_incomplete_record(tmp_path):
    code = (
        "import os, sys; from cell.results.store import ResultStore\n"
        f"s = ResultStore({str(tmp_path)!r}); s.open()\n"
        "done = s.begin_part(1, 1); s.finish_part(done, 'OK', 'good', 1.0)\n"
        "s.begin_part(2, 1)\n"
        "os._exit(9)  # the controller dies mid-cycle\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], check=False, timeout=60)
    assert proc.returncode == 9
    store = ResultStore(tmp_path)
    recovered = store.open()
    try:
        rows = {r.serial: r for r in store.parts()}
        assert rows[1].verdict == "OK"
        assert rows[2].verdict == "INCOMPLETE" and "recovered" in (rows[2].reason or "")
        assert len(recovered) == 1
    finally:
        store.close()


async def test_writes_from_worker_threads_and_the_loop(tmp_path):
    """Regression: the inspector stores a cycle from a worker thread (asyncio.to_thread) on a
    connection opened in the loop's thread; sqlite3 refused it and the part stayed in progress."""
    import asyncio

    with ResultStore(tmp_path) as store:
        pid = store.begin_part(5, 1)
        await asyncio.to_thread(store.finish_part, pid, "OK", "clean", 1.0)
        assert store.parts()[0].verdict == "OK"
