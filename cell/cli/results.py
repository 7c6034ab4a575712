"""``cell results``: list the parts in a results store, export them as CSV, or audit it.

Safe during a shift: while a controller is writing to the store it is opened read-only (parts in
their cycle show as RUNNING); when no controller is alive, whatever a stopped one left in
progress is recovered as INCOMPLETE first, as a restarted controller would.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cell.results.audit import audit
from cell.results.store import ResultStore


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("results", help="list or export inspection results (SQLite store)")
    p.add_argument(
        "store",
        nargs="?",
        help="the results folder (holding results.sqlite and images/), or a cell's data folder",
    )
    p.add_argument("--data", help="the cell's data folder (its results are DATA/store)")
    p.add_argument("--config", help="the cell's config: its data folder's results")
    p.add_argument("--last", type=int, default=20, help="how many recent parts to list")
    p.add_argument("--csv", metavar="FILE", help="export every part to a CSV file")
    p.add_argument(
        "--check", action="store_true", help="audit the store's consistency (exit 1 on a problem)"
    )
    p.set_defaults(func=run)


def _folder(args: argparse.Namespace) -> Path | None:
    """The store folder: STORE as given, DATA/store, or the config's data folder's store; a
    data folder given as STORE is taken too."""
    if args.store:
        given = Path(args.store)
        return given if (given / "results.sqlite").exists() else given / "store"
    if args.data:
        return Path(args.data) / "store"
    if args.config:
        from cell import config

        return config.load(args.config).data_dir / "store"
    return None


def run(args: argparse.Namespace) -> int:
    try:
        found = _folder(args)
    except ValueError as exc:  # a bad config (ConfigError)
        print(f"cell results: {exc}", file=sys.stderr)
        return 2
    if found is None:
        print("cell results: name a results folder, --data DIR or --config FILE", file=sys.stderr)
        return 2
    folder = found
    if not (folder / "results.sqlite").exists():
        print(f"cell results: no results.sqlite in {folder}", file=sys.stderr)
        return 2
    store = ResultStore(folder)
    recovered = store.open_for_reading()
    try:
        if recovered:
            print(
                f"cell results: recovered {len(recovered)} part(s) a stopped controller left in "
                "progress (now INCOMPLETE)",
                file=sys.stderr,
            )
        if store.read_only:
            print("cell results: a controller is writing; read-only view", file=sys.stderr)
        if args.check:
            problems = audit(store)
            for line in problems:
                print(line)
            print(f"{len(store.parts())} part(s), {len(problems)} problem(s)")
            return 1 if problems else 0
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
    finally:
        store.close()
    return 0
