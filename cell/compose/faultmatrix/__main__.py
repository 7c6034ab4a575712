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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cell.compose.faultmatrix", description=__doc__)
    p.add_argument("--rows", nargs="*", help="faults (KEY or KEY@PHASE); default: all")
    p.add_argument("--skip-tag", action="append", default=[], help="leave out faults so tagged")
    p.add_argument("--runs", type=int, default=1, help="runs of each row")
    p.add_argument("--work", type=Path, help="work folder (default: a temporary one)")
    p.add_argument("--json", type=Path, default=ROOT / "runs" / "fault-matrix" / "matrix.json")
    p.add_argument("--write-doc", action="store_true", help="write docs/reliability.md's table")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    selected = rows(args.rows, tuple(args.skip_tag))
    started = time.monotonic()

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

    with tempfile.TemporaryDirectory(prefix="fault-matrix-") as tmp:
        work = args.work or Path(tmp)
        results = asyncio.run(run_matrix(work, selected, args.runs, show))
    meta = machine_meta(started)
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
