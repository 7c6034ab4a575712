"""``python -m cell.compose.faultmatrix [--rows KEY[@PHASE] ...] [--runs N] [--write-doc]``: run the fault
matrix in the full simulated cell, print one line a row, save the results as JSON and (with
``--write-doc``) write the table into docs/reliability.md."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import tempfile
import time
from pathlib import Path

from .matrix import machine_meta, run_matrix, save
from .scenarios import rows
from .table import ROOT, write_doc

# One phase of every fault, the one where it bites most: run first, so that a run cut short
# (a loaded machine) has every fault in its table.
FIRST = (
    "none@wait_part",
    *("plc-drop@capture", "plc-kill@pattern", "plc-heartbeat@capture", "plc-slow@moving"),
    *("plc-exception@capture", "plc-no-ack@signal"),
    *("screen-garbage@pattern", "screen-silence@pattern", "screen-drop-line@pattern"),
    *("screen-link@pattern", "screen-reboot@capture", "screen-wrong@pattern"),
    *("robot-pstop@moving", "robot-dashboard-stop@moving", "robot-rtde-stall@moving"),
    *("robot-rtde-drop@moving", "robot-restart@moving"),
    *("camera-timeout@capture", "camera-black@capture", "camera-saturated@capture"),
    *("camera-stale@capture", "camera-restart@capture"),
    *("host-disk-full@compare", "host-store-writer@wait_part", "host-store-reader@compare"),
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cell.compose.faultmatrix", description=__doc__)
    p.add_argument("--rows", nargs="*", help="faults (KEY or KEY@PHASE); default: all")
    p.add_argument(
        "--first",
        nargs="*",
        default=list(FIRST),
        help="rows run before the others (default: one phase of every fault)",
    )
    p.add_argument("--skip-tag", action="append", default=[], help="leave out faults so tagged")
    p.add_argument("--runs", type=int, default=1, help="runs of each row")
    p.add_argument("--work", type=Path, help="work folder (default: a temporary one)")
    p.add_argument("--json", type=Path, default=ROOT / "runs" / "fault-matrix" / "matrix.json")
    p.add_argument("--write-doc", action="store_true", help="write docs/reliability.md's table")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    chosen = rows(args.rows, tuple(args.skip_tag))
    first = [r for r in rows(args.first) if r in chosen]
    selected = first + [r for r in chosen if r not in first]
    started = time.monotonic()
    done: list[object] = []

    def show(r: object) -> None:
        from .runner import RowResult

        assert isinstance(r, RowResult)
        mark = "ok  " if r.expected else "FAIL"
        rec = "-" if r.recovery_s is None else f"{r.recovery_s:.1f} s"
        print(
            f"{mark} {r.key}@{r.phase}: {r.outcome()}; false OK {int(r.false_ok)}; lost {r.lost};"
            f" recovery {rec}; next OK {r.next_ok} {'; '.join(r.problems)}",
            flush=True,
        )
        done.append(r)
        # the doc and the JSON after every row: a run cut short still says what it did
        meta = {**machine_meta(started), "planned": len(selected)}
        save(done, args.json, meta)  # type: ignore[arg-type]
        if args.write_doc:
            write_doc(done, meta)  # type: ignore[arg-type]

    with tempfile.TemporaryDirectory(prefix="fault-matrix-") as tmp:
        work = args.work or Path(tmp)
        results = asyncio.run(run_matrix(work, selected, args.runs, show))
    meta = {**machine_meta(started), "planned": len(selected)}
    save(results, args.json, meta)
    if args.write_doc:
        write_doc(results, meta)
    bad = [r for r in results if r.false_ok or r.lost]
    print(
        f"{len(results)} runs, {sum(r.expected for r in results)} as expected, "
        f"{sum(r.false_ok for r in results)} false OK, {sum(r.lost for r in results)} lost"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
