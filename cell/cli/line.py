"""``cell line``: run a simulated shift of the whole cell (every device behind its real wire)
and write its report (HTML + PNG) to --out. The last line printed is one JSON object."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from cell.compose.shift_world import ShiftOptions

DEFAULT_RECIPE = "recipes/emblem-interlaced-xy.yaml"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "line", help="run a simulated shift and write its report", description=__doc__
    )
    p.add_argument("--parts", type=int, default=6, help="parts the line feeds (default 6)")
    p.add_argument("--seed", type=int, default=1, help="seed of the part mix and placements")
    p.add_argument(
        "--out", default="runs/shift", help="folder for the report, store and golden data"
    )
    p.add_argument(
        "--recipe", default=DEFAULT_RECIPE, help=f"recipe file (default {DEFAULT_RECIPE})"
    )
    p.add_argument("--good-fraction", type=float, default=0.5, help="share of good parts (0..1)")
    p.add_argument(
        "--teach", type=int, default=60, help="good parts taught before the shift (>= 2)"
    )
    p.add_argument(
        "--quality",
        default=None,
        help="camera-twin quality preset (draft, standard, fine; default: the config's)",
    )
    p.add_argument("--engine", default=None, choices=("gl", "numpy"), help="camera-twin renderer")
    p.add_argument(
        "--robot-host", default=None, help="loopback address of the robot twin (config's)"
    )
    p.add_argument(
        "--robot-speed",
        type=float,
        default=None,
        help="robot twin clock factor (2 = motions take half the wall time; default: config's)",
    )
    p.add_argument(
        "--jitter-mm",
        type=float,
        default=None,
        help="placement error of each part on the fixture, std dev [mm]",
    )
    p.add_argument(
        "--jitter-deg",
        type=float,
        default=None,
        help="placement error of each part about its normal, std dev [deg]",
    )
    p.add_argument(
        "--teach-design",
        choices=("random", "tolerance"),
        default="tolerance",
        help="teach placements: spread over +-SPAN sigma of the placement tolerance (default; "
        "covers the tail where glints switch on; docs/shift.md), or random like production",
    )
    p.add_argument(
        "--teach-span",
        type=float,
        default=3.0,
        metavar="SPAN",
        help="half-width of the tolerance teach box in placement sigmas (default 3)",
    )
    p.add_argument("--no-images", action="store_true", help="do not keep capture PNGs in the store")
    p.add_argument(
        "--seed-area",
        choices=("inspectable", "covered"),
        default="inspectable",
        help="where defects are seeded: anywhere on the part's inspectable surface (default: "
        "what a line delivers) or only on the faces the recipe covers (diagnosis)",
    )
    p.add_argument("--config", default=None, help="the cell's config (default: built-in sim-cell)")
    p.add_argument(
        "--data",
        default=None,
        help="the cell's data folder: store, golden sets, report (default: --out)",
    )
    p.add_argument(
        "--reteach",
        action="store_true",
        help="teach again even where the data folder holds a matching golden set",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cell.compose.shift import run_shift

    if (
        args.parts < 1
        or args.teach < 2
        or not 0 <= args.good_fraction <= 1
        or not 0 < args.teach_span <= 10
    ):
        print(
            "cell line: need --parts >= 1, --teach >= 2, 0 <= --good-fraction <= 1"
            " and 0 < --teach-span <= 10",
            file=sys.stderr,
        )
        return 2
    if not Path(args.recipe).exists():
        print(f"cell line: no recipe file {args.recipe}", file=sys.stderr)
        return 2
    summary = asyncio.run(run_shift(options(args), progress=sys.stderr.isatty()))
    print(f"report: {summary['report']}")
    print(json.dumps({k: v for k, v in summary.items() if k != "options"}))
    return 0


def options(args: argparse.Namespace) -> ShiftOptions:
    """The shift's options from the command line (every flag reaches the shift)."""
    return ShiftOptions(
        recipe=Path(args.recipe),
        out=Path(args.data or args.out),
        parts=args.parts,
        seed=args.seed,
        good_fraction=args.good_fraction,
        teach=args.teach,
        quality=args.quality,
        engine=args.engine,
        robot_host=args.robot_host,
        robot_speed=args.robot_speed,
        placement_jitter_mm=args.jitter_mm,
        placement_jitter_deg=args.jitter_deg,
        teach_design=args.teach_design,
        teach_span=args.teach_span,
        save_images=not args.no_images,
        config=None if args.config is None else Path(args.config),
        reuse_golden=not args.reteach,
        seed_area=args.seed_area,
    )
