"""Crash recovery and the one-writer rule of the results store, and its consistency audit."""

import argparse
import subprocess
import sys

import numpy as np
import pytest

from cell.cli import results as results_cli
from cell.results.audit import audit
from cell.results.store import ResultStore, StoreBusy


def capture(store, pid, idx, outcome="clean", image=None):
    return store.add_capture(
        pid,
        idx,
        yaw_deg=0,
        pitch_deg=0,
        image_path=image,
        overlay_path=None,
        dx_px=0,
        dy_px=0,
        quality=1,
        outcome=outcome,
        reason="",
    )


def cli(folder, *flags):
    parser = argparse.ArgumentParser()
    results_cli.register(parser.add_subparsers())
    args = parser.parse_args(["results", str(folder), *flags])
    return args.func(args)


def test_a_reader_leaves_a_live_cycle_alone(tmp_path, capsys):
    """Regression: ``cell results`` during a shift opened the store as a restarted controller
    does and marked the part in its cycle INCOMPLETE; the controller's OK was then dropped."""
    writer = ResultStore(tmp_path)
    writer.open()
    try:
        pid = writer.begin_part(7, 1)
        reader = ResultStore(tmp_path)
        assert reader.open_for_reading() == [] and reader.read_only
        try:
            assert reader.parts()[0].verdict is None
        finally:
            reader.close()
        assert cli(tmp_path) == 0
        assert "RUNNING" in capsys.readouterr().out
        capture(writer, pid, 0)
        writer.finish_part(pid, "OK", "clean", 1.0)
        assert writer.parts()[0].verdict == "OK"
    finally:
        writer.close()


def test_one_writer_at_a_time(tmp_path):
    with ResultStore(tmp_path), pytest.raises(StoreBusy):
        ResultStore(tmp_path).open(lock_wait_s=0.2)
    with ResultStore(tmp_path):  # the lock went with the first writer
        pass


def test_a_writer_killed_while_storing_a_cycle(tmp_path):
    code = (
        "import os, numpy as np; from cell.results.store import ResultStore\n"
        f"s = ResultStore({str(tmp_path)!r}); s.open()\n"
        "pid = s.begin_part(3, 1)\n"
        "rel = s.save_image(pid, 'capture-00', np.zeros((4, 5, 3), np.uint8))\n"
        "s.add_capture(pid, 0, yaw_deg=0, pitch_deg=0, image_path=rel, overlay_path=None,"
        " dx_px=0, dy_px=0, quality=1, outcome='clean', reason='')\n"
        "(s.dir / 'images' / f'{pid:08d}' / 'capture-01.tmp.png').write_bytes(b'half')\n"
        "os._exit(9)  # killed between two captures of the cycle\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], check=False, timeout=60)
    assert proc.returncode == 9
    store = ResultStore(tmp_path)
    assert store.open_for_reading() == [1] and not store.read_only
    try:
        row = store.parts()[0]
        assert row.verdict == "INCOMPLETE" and "1 capture(s) stored" in (row.reason or "")
        assert not list((tmp_path / "images").glob("*/*.tmp.png"))
        assert audit(store, {1: 3}) == []
    finally:
        store.close()


def test_audit_finds_each_kind_of_inconsistency(tmp_path):
    with ResultStore(tmp_path) as store:
        ok = store.begin_part(1, 1)
        capture(store, ok, 0)
        store.finish_part(ok, "OK", "clean", 1.0)  # one capture of two
        dirty = store.begin_part(2, 1)
        capture(store, dirty, 0)
        capture(store, dirty, 1, outcome="defect")
        store.finish_part(dirty, "OK", "clean", 1.0)  # OK with a defect capture
        pic = store.begin_part(3, 1)
        rel = store.save_image(pic, "c0", np.zeros((3, 3), np.uint8))
        capture(store, pic, 0, image=rel)
        capture(store, pic, 1, image="images/missing.png")
        store.finish_part(pic, "OK", "clean", 1.0)
        store.begin_part(4, 1)  # left in progress
        silent = store.begin_part(5, 1)
        store.finish_part(silent, "INCOMPLETE", "", 0.0)
        (tmp_path / rel).write_bytes((tmp_path / rel).read_bytes()[:20])  # truncated
        problems = audit(store, {1: 2})
    text = "\n".join(problems)
    assert "part 1 (serial 1): OK with capture indexes [0]" in text
    assert "part 2 (serial 2): OK with a capture that is not clean" in text
    assert f"image {rel} is missing or not a whole PNG" in text
    assert "images/missing.png" in text
    assert "part 4 (serial 4): still in progress" in text
    assert "part 5 (serial 5): INCOMPLETE without a reason" in text
    assert len(problems) == 6


def test_cli_check_and_csv(tmp_path, capsys):
    with ResultStore(tmp_path) as store:
        pid = store.begin_part(1, 1)
        capture(store, pid, 0)
        store.finish_part(pid, "OK", "clean", 1.0)
    assert cli(tmp_path, "--check") == 0
    assert "1 part(s), 0 problem(s)" in capsys.readouterr().out
    assert cli(tmp_path, "--csv", str(tmp_path / "out.csv")) == 0
    assert (tmp_path / "out.csv").read_text().count("\n") == 2
