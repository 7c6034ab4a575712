"""A shift interrupted by killing the controller leaves a consistent store (issue 6).

A real ``cell line`` shift (its own process, with its PLC, screen and robot twins as its
children) runs a two-capture cut of the emblem recipe. Once the store shows a finished part and
another in its cycle, the controller is SIGKILLed: no ``finally`` runs. Then its twins must go
with it (they are bound to its life), and the store, opened as a restarted controller opens it,
must hold only complete records (verdict and every capture) or INCOMPLETE ones with a reason.
"""

from __future__ import annotations

import contextlib
import csv
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import yaml

from cell.results.audit import audit
from cell.results.store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
CAPTURES = 2


def small_recipe(tmp_path: Path) -> tuple[Path, int]:
    """The emblem recipe cut to its first two captures (a cycle of a few seconds here)."""
    doc = yaml.safe_load((ROOT / "recipes" / "emblem-interlaced-xy.yaml").read_text())
    doc["captures"] = doc["captures"][:CAPTURES]
    mesh = tmp_path / doc["part"]["mesh"]  # the mesh beside the recipe, as the recipe names it
    mesh.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "recipes" / doc["part"]["mesh"], mesh)
    path = tmp_path / "emblem-2.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path, int(doc["id"])


def store_state(db_path: Path) -> tuple[int, float | None]:
    """(finished parts, age in s of the cycle in progress or None), read-only, as an observer
    would read it while the controller writes."""
    if not db_path.exists():
        return 0, None
    try:
        db = sqlite3.connect(f"{db_path.as_uri()}?mode=ro", uri=True, timeout=1)
        try:
            done, started = db.execute(
                "SELECT COUNT(verdict), MAX(CASE WHEN verdict IS NULL THEN started_at END)"
                " FROM parts"
            ).fetchone()
        finally:
            db.close()
    except sqlite3.OperationalError:  # created but not initialised yet
        return 0, None
    return int(done), None if started is None else time.time() - float(started)


def twin_children(pid: int) -> list[int]:
    """The ``cell twin`` processes ``pid`` started."""
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            kids += [int(c) for c in (task / "children").read_text().split()]
    twins = []
    for kid in kids:
        with contextlib.suppress(OSError):
            if b"\0twin\0" in Path(f"/proc/{kid}/cmdline").read_bytes():
                twins.append(kid)
    return twins


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has ended; only its parent's wait is missing


def cell(*args: str, timeout_s: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cell", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
        cwd=ROOT,
    )


def test_killed_controller_leaves_a_consistent_store(tmp_path: Path) -> None:
    recipe, recipe_id = small_recipe(tmp_path)
    out = tmp_path / "shift"
    log = (tmp_path / "line.log").open("w")
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYTHONUNBUFFERED="1")
    line = subprocess.Popen(
        [
            *(sys.executable, "-m", "cell", "line", "--recipe", str(recipe)),
            *("--parts", "6", "--teach", "2", "--seed", "5", "--robot-speed", "8"),
            *("--robot-host", "127.0.0.66", "--out", str(out)),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
        cwd=ROOT,
        start_new_session=True,  # its own process group: the safety net below can end it all
    )
    twins: list[int] = []
    try:
        deadline = time.monotonic() + 100
        while True:
            # Kill early in a cycle (it lasts seconds), so the part is surely still in it.
            done, age_s = store_state(out / "store" / "results.sqlite")
            if done >= 1 and age_s is not None and age_s < 1.0:
                break
            assert line.poll() is None, (tmp_path / "line.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "no part finished and another begun in 100 s"
            time.sleep(0.1)
        twins = twin_children(line.pid)
        assert len(twins) == 3  # PLC, screen and robot twins
        line.send_signal(signal.SIGKILL)
        assert line.wait(10) == -signal.SIGKILL

        gone_by = time.monotonic() + 20
        while any(alive(p) for p in twins) and time.monotonic() < gone_by:
            time.sleep(0.1)
        assert not [p for p in twins if alive(p)], "twins outlived the killed controller"

        store = ResultStore(out / "store")
        recovered = store.open()  # as the restarted controller opens it
        try:
            assert recovered, "the part in its cycle was not recovered"
            assert audit(store, {recipe_id: CAPTURES}) == []
            parts = store.parts()
            finished = [p for p in parts if p.id not in recovered]
            assert finished and all(p.verdict in ("OK", "NOK", "INCOMPLETE") for p in parts)
            for p in parts:
                caps = store.captures_of(p.id)
                if p.verdict == "INCOMPLETE":
                    assert p.reason
                else:
                    assert [c.index for c in caps] == list(range(CAPTURES))
                if p.id in recovered:
                    assert p.verdict == "INCOMPLETE" and "recovered" in (p.reason or "")
                for c in caps:
                    for rel in (c.image_path, c.overlay_path):
                        assert rel is None or (store.dir / rel).is_file()
            serials = [str(p.serial) for p in parts]
        finally:
            store.close()

        listed = cell("results", str(out / "store"))
        assert listed.returncode == 0, listed.stderr
        assert all(s in listed.stdout for s in serials) and "RUNNING" not in listed.stdout
        exported = cell("results", str(out / "store"), "--csv", str(tmp_path / "parts.csv"))
        assert exported.returncode == 0, exported.stderr
        with (tmp_path / "parts.csv").open() as f:
            assert sorted(r["serial"] for r in csv.DictReader(f)) == sorted(serials)
        checked = cell("results", str(out / "store"), "--check")
        assert checked.returncode == 0, checked.stdout + checked.stderr
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(line.pid, signal.SIGKILL)
        for pid in twins:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        line.wait(10)
        log.close()
