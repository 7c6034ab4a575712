"""``cell study``: run the paper's simulation study (or a subset) and report on it.

    cell study run --out runs/study-full                   # the full 68,000-image sweep
    cell study run --out runs/s --materials metal --scales 15 --view-deg 0:90:30
    cell study run --out runs/study2 --chi-dn 1,4,8,16 --report  # rates at 4 thresholds
    cell study run --out runs/s41 --exposure-x 4.17 --materials metal --patterns interlaced-xy \
        --rog-mm 0.6 --scales 15 --chi-dn 1,6,7,8,16   # what a recipe exposing 41.7 ms records
    cell study report runs/study-full [--to docs/study]

Numeric options take lists or START:STOP:STEP ranges (STOP included when on a step). A run is
resumable: rerun the same command after an interruption and only missing rows are computed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from cell.patterns import STUDY_ROG_MM
from sim.camera.engines import engine_names
from sim.camera.quality import PRESETS
from sim.study import sweep as sw


def _values(text: str) -> tuple[float, ...]:
    try:
        return sw.parse_values(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _names(choices: tuple[str, ...], what: str) -> Callable[[str], tuple[str, ...]]:
    def parse(text: str) -> tuple[str, ...]:
        try:
            return sw.parse_names(text, choices, what)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _chis(text: str) -> tuple[int, ...]:
    from sim.study.metric import parse_chis

    try:
        return parse_chis(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _join(values: tuple[float, ...]) -> str:
    return ",".join(f"{v:g}" for v in values)


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("study", help="the paper's simulation study (sweep, success rates)")
    study = parser.add_subparsers(dest="study_command", metavar="ACTION", required=True)

    run = study.add_parser(
        "run",
        help="render and compare a sweep into DIR/success.csv (resumable)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument(
        "--out", type=Path, required=True, help="run directory (success.csv, runs.jsonl)"
    )
    run.add_argument(
        "--materials",
        type=_names(("metal", "dielectric"), "material"),
        default=("metal", "dielectric"),
        help="metal,dielectric (default both)",
    )
    run.add_argument(
        "--patterns",
        type=_names(sw.PATTERNS, "pattern"),
        default=sw.PATTERNS,
        help=f"{','.join(sw.PATTERNS)} (default all)",
    )
    run.add_argument(
        "--rog-mm",
        type=_values,
        default=STUDY_ROG_MM,
        help=f"region sizes of the non-reference patterns (default {_join(STUDY_ROG_MM)})",
    )
    run.add_argument(
        "--scales",
        type=_values,
        default=sw.STUDY_SCALES,
        help=f"px/mm (default {_join(sw.STUDY_SCALES)})",
    )
    run.add_argument("--view-deg", type=_values, default=sw.STUDY_ANGLES, help="default 0:90:10")
    run.add_argument("--light-deg", type=_values, default=sw.STUDY_ANGLES, help="default 0:90:10")
    run.add_argument(
        "--defects",
        type=_names(sw.STUDY_DEFECTS, "defect"),
        default=sw.STUDY_DEFECTS,
        help="crater,crack,colour (default all; the golden is always rendered)",
    )
    run.add_argument("--quality", choices=tuple(PRESETS), default="standard")
    run.add_argument(
        "--exposure-x",
        type=float,
        default=1.0,
        help="expose this many times the study's fixed exposure (default 1: the paper's study; "
        "a recipe exposing 41.7 ms against the study's 10 ms is 4.17)",
    )
    run.add_argument(
        "--chi-dn",
        type=_chis,
        default=(1,),
        metavar="N[,N...]",
        help="thresholds [DN] a pixel must differ by: success_rate at the first (default 1), "
        "a success_rate_chi{N} column for each further one (e.g. 1,4,8,16)",
    )
    run.add_argument("--engine", choices=engine_names(), default="gl")
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: this machine's cores; 0 = no Dask)",
    )
    run.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="use this Dask cluster instead of a local one",
    )
    run.add_argument(
        "--chunk-pixels",
        type=int,
        default=None,
        help="rendered pixels per task (default: about 40 images of 180 x 180)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--report", action="store_true", help="write the report into --out when done")
    run.set_defaults(func=_run)

    rep = study.add_parser("report", help="plots, summary.md and aggregate.csv of a run")
    rep.add_argument("dir", type=Path, help="run directory holding success.csv")
    rep.add_argument("--to", type=Path, default=None, help="write here instead of DIR")
    rep.set_defaults(func=_report)


def _run(args: argparse.Namespace) -> int:
    from sim.study.runner import run_study

    if args.workers is not None and args.workers < 0:
        print("--workers must be >= 0", file=sys.stderr)
        return 2
    try:
        sweep = sw.Sweep(
            materials=args.materials,
            patterns=args.patterns,
            rog_mm=args.rog_mm,
            scales=args.scales,
            view_deg=args.view_deg,
            light_deg=args.light_deg,
            defects=args.defects,
            exposure=sw.STUDY_EXPOSURE * args.exposure_x,
        )
    except ValueError as exc:
        print(f"cell study run: {exc}", file=sys.stderr)
        return 2
    print(
        f"study: {sweep.case_count} cases, {sweep.image_count} images, {sweep.row_count} rows "
        f"-> {args.out / 'success.csv'} (engine {args.engine}, quality {args.quality}, "
        f"chi {','.join(map(str, args.chi_dn))} DN)",
        file=sys.stderr,
    )
    try:
        s = run_study(
            sweep,
            args.out,
            engine=args.engine,
            quality=args.quality,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            chi_dn=args.chi_dn,
            **({"max_pixels_per_chunk": args.chunk_pixels} if args.chunk_pixels else {}),
        )
    except ValueError as exc:
        print(f"cell study run: {exc}", file=sys.stderr)
        return 2
    print(
        f"study: {s.rows_written} rows written, {s.rows_skipped} already done, "
        f"{s.images} images in {s.wall_s:.1f} s"
    )
    if args.report:
        from sim.study.report import write_report

        for p in write_report(args.out):
            print(p)
    return 0


def _report(args: argparse.Namespace) -> int:
    from sim.study.report import write_report

    try:
        paths = write_report(args.dir, args.to)
    except ValueError as exc:
        print(f"cell study report: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0
