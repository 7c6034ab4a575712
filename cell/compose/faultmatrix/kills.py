"""The controller itself killed: ``cell run --start`` (its PLC, screen and robot twins its
children, bound to its life) SIGKILLed at a random moment of its shift, restarted, again and
again. After each kill the store is read as an observer would read it: every result committed
before must be there unchanged, and every part that was in flight (begun, no verdict) must come
back INCOMPLETE after the restart (the store's recovery), never OK.

``python -m cell.compose.faultmatrix.kills --kills 50`` prints a line a kill and the totals.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .rig import ROOT, StoreRow, committed_rows

CELL = [sys.executable, "-m", "cell"]


@dataclass
class KillReport:
    kills: int = 0
    committed_before_each: list[int] = field(default_factory=list)
    in_flight: int = 0  # parts begun and unfinished at a kill
    kills_in_flight: int = 0  # kills that caught a part in its cycle
    reteaches: int = 0  # golden set found stale (the renderer's sources changed) and retaught
    in_flight_ok: int = 0  # of those, came back OK (must be 0)
    in_flight_not_recovered: int = 0  # still without a verdict after the restart (must be 0)
    lost_or_changed: int = 0  # committed records lost or changed (must be 0)
    failed_starts: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def clean(self) -> bool:
        return (
            not (self.in_flight_ok or self.in_flight_not_recovered or self.lost_or_changed)
            and not self.problems
        )


def in_flight(db_path: Path) -> list[int]:
    """Ids of the parts begun and not finished, as the store holds them now."""
    import sqlite3

    if not db_path.exists():
        return []
    db = sqlite3.connect(f"{db_path.as_uri()}?mode=ro", uri=True, timeout=30)
    try:
        return [int(r[0]) for r in db.execute("SELECT id FROM parts WHERE verdict IS NULL")]
    except sqlite3.OperationalError:  # the schema not there yet
        return []
    finally:
        db.close()


def twins_of(pid: int) -> list[int]:
    kids: list[int] = []
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            with contextlib.suppress(OSError):
                kids += [int(c) for c in (task / "children").read_text().split()]
    return kids


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def start(config: Path, log: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    with log.open("a") as err:  # the child has its own copy of the descriptor
        return subprocess.Popen(
            [*CELL, "run", "--config", str(config), "--start", "--operator-port", "0"],
            stdout=subprocess.PIPE,
            stderr=err,
            stdin=subprocess.DEVNULL,
            text=True,
            cwd=ROOT,
            env=env,
            start_new_session=True,  # its own group: the safety net can end it and its twins
        )


def first_line(proc: subprocess.Popen[str], timeout_s: float = 180.0) -> str:
    """The controller's first line ('' if it printed none within ``timeout_s``)."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    return proc.stdout.readline() if ready else ""


def kill_shift(
    config: Path,
    kills: int,
    seed: int = 1,
    max_delay_s: float = 14.0,
    say: Callable[[str], object] = print,
    after_kill: Callable[[KillReport], object] | None = None,
    warmup_parts: int = 0,
) -> KillReport:
    """Run ``cell run`` on ``config`` and SIGKILL it ``kills`` times (see the module docstring).
    Each kill comes a random 0.5 .. ``max_delay_s`` s after the controller's first line (start-up,
    waiting, every phase of a cycle, the result handshake: a cycle here lasts seconds)."""
    rng = random.Random(seed)
    db = Path(json.loads(config.with_suffix(".data.json").read_text())["db"])
    log = config.parent / "kills.log"
    report = KillReport()
    known: dict[int, StoreRow] = committed_rows(db)
    pending: list[int] = []  # in flight at the last kill: judged after the restart
    idle = 0  # kills in a row that saw the cell inspect nothing
    for _ in range(kills):
        if idle >= 3:  # a cell that refuses its golden set as stale inspects nothing: reteach
            # as its own process: this one's idea of the renderer's version is the one it
            # imported, `cell run` computes it anew (the sources changed under a running test)
            taught = subprocess.run(
                [*CELL, "teach", "--config", str(config), "--parts", "2"],
                capture_output=True,
                text=True,
                cwd=ROOT,
                timeout=900,
                check=False,
            )
            report.reteaches += 1
            if taught.returncode != 0:
                report.problems.append(f"reteach failed: {taught.stderr[-300:]}")
            idle = 0
        proc = start(config, log)
        try:
            first = first_line(proc)
            if not first.strip():
                report.failed_starts += 1
                report.problems.append(f"cell run printed no first line (rc {proc.wait(30)})")
                continue
            # the store is open and recovered before the first line: judge the last kill's parts
            now = committed_rows(db)
            for pid in pending:
                row = now.get(pid)
                if row is None:
                    report.in_flight_not_recovered += 1
                elif row.verdict == "OK":
                    report.in_flight_ok += 1
            pending = []
            if report.kills == 0 and warmup_parts:  # the first kill finds results to keep
                until = time.monotonic() + 300
                while len(committed_rows(db)) < len(known) + warmup_parts:
                    if time.monotonic() > until or proc.poll() is not None:
                        report.problems.append(f"no {warmup_parts} part(s) inspected in 300 s")
                        break
                    time.sleep(0.5)
            time.sleep(rng.uniform(0.5, max_delay_s))
            kids = twins_of(proc.pid)
            proc.send_signal(signal.SIGKILL)
            proc.wait(30)
            gone_by = time.monotonic() + 30
            while any(alive(k) for k in kids) and time.monotonic() < gone_by:
                time.sleep(0.1)
            if any(alive(k) for k in kids):
                report.problems.append("twins outlived the killed controller")
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
            if proc.stdout is not None:
                proc.stdout.close()
        report.kills += 1
        after = committed_rows(db)
        changed = [k for k, row in known.items() if after.get(k) != row]
        report.lost_or_changed += len(changed)
        progress = len(after) > len(known) or bool(in_flight(db))
        pending = in_flight(db)
        report.in_flight += len(pending)
        report.kills_in_flight += bool(pending)
        idle = 0 if progress else idle + 1
        report.committed_before_each.append(len(after))
        known = after
        say(
            f"kill {report.kills}: {len(after)} committed, {len(pending)} in flight,"
            f" {len(changed)} lost or changed"
        )
        if after_kill is not None:
            after_kill(report)
    if pending:  # one more start recovers the last kill's parts
        proc = start(config, log)
        try:
            first_line(proc)
            now = committed_rows(db)
            for pid in pending:
                row = now.get(pid)
                if row is None:
                    report.in_flight_not_recovered += 1
                elif row.verdict == "OK":
                    report.in_flight_ok += 1
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(30)
            if proc.stdout is not None:
                proc.stdout.close()
    return report


def prepare(work: Path, robot_host: str = "127.0.0.82") -> Path:
    """The matrix's cell config for ``cell run`` with an endless infeed of good parts, taught."""
    import asyncio

    import yaml

    from .rig import teach_once, write_config

    config = write_config(work, robot_host=robot_host)
    asyncio.run(teach_once(config))
    doc = yaml.safe_load(config.read_text())
    args = doc["devices"]["plc"]["twin"]["args"]
    i = args.index("--parts")
    del args[i : i + 2]  # endless: the PLC twin generates parts with no defects
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    db = Path(doc["data_dir"]) / "store" / "results.sqlite"
    config.with_suffix(".data.json").write_text(json.dumps({"db": str(db)}))
    return config


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m cell.compose.faultmatrix.kills", description=__doc__
    )
    p.add_argument("--kills", type=int, default=50)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--work", type=Path, default=ROOT / "runs" / "fault-matrix" / "kills")
    p.add_argument("--json", type=Path, default=ROOT / "runs" / "fault-matrix" / "kills.json")
    p.add_argument("--write-doc", action="store_true", help="write docs/reliability.md's table")
    args = p.parse_args(argv)
    started = time.monotonic()

    def summary(report: KillReport) -> dict[str, Any]:
        return {
            **asdict(report),
            "planned": args.kills,
            "wall_s": round(time.monotonic() - started, 1),
            "load_1_5_15": [round(v, 2) for v in os.getloadavg()],
            "finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        }

    def write(report: KillReport) -> None:  # after every kill: a run cut short says what it did
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary(report), indent=1))
        if args.write_doc:
            from .table import kills_table, write_section

            write_section("controller-kills", kills_table(summary(report)))

    report = kill_shift(prepare(args.work), args.kills, args.seed, after_kill=write)
    write(report)
    doc = summary(report)
    print(json.dumps({k: v for k, v in doc.items() if k != "committed_before_each"}))
    return 0 if report.clean else 1


if __name__ == "__main__":
    sys.exit(main())
