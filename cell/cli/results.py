"""``cell results``: list the parts in a results store, or export them as CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cell.results.store import ResultStore


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("results", help="list or export inspection results (SQLite store)")
    p.add_argument("store", help="the results folder (holding results.sqlite and images/)")
    p.add_argument("--last", type=int, default=20, help="how many recent parts to list")
    p.add_argument("--csv", metavar="FILE", help="export every part to a CSV file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    folder = Path(args.store)
    if not (folder / "results.sqlite").exists():
        print(f"cell results: no results.sqlite in {folder}", file=sys.stderr)
        return 2
    with ResultStore(folder) as store:
        if args.csv:
            n = store.export_csv(args.csv)
            print(f"exported {n} part(s) to {args.csv}")
            return 0
        rows = store.parts(limit=args.last)
        print(f"{'id':>6} {'serial':>8} {'recipe':<18} {'verdict':<10} {'cycle_s':>8}  reason")
        for r in rows:
            cyc = f"{r.cycle_s:.2f}" if r.cycle_s is not None else "-"
            recipe = f"{r.recipe_name or r.recipe_id} v{r.recipe_version or '?'}"
            print(
                f"{r.id:>6} {r.serial:>8} {recipe:<18} {r.verdict or 'RUNNING':<10} {cyc:>8}  "
                f"{r.reason or ''}"
            )
    return 0
