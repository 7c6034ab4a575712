"""``cell robot reach --out DIR``: the reachability map of the viewpoints (PNG and CSV)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("robot", help="robot cell tools (reachability map)")
    tools = parser.add_subparsers(dest="robot_command", metavar="TOOL", required=True)
    reach = tools.add_parser("reach", help="reachability map over yaw and pitch (PNG and CSV)")
    reach.add_argument("--out", required=True, help="output directory")
    reach.add_argument("--step", type=float, default=10.0, help="grid step [deg]")
    reach.add_argument("--limit", type=float, default=80.0, help="yaw and pitch from -L to L [deg]")
    reach.add_argument("--standoff-mm", type=float, default=None, help="camera to part centre")
    reach.set_defaults(func=_reach)


def _reach(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from cell.geometry.layout import DEFAULT_LAYOUT
    from sim.robot.reach import reach_map, write_csv, write_png

    layout = DEFAULT_LAYOUT
    if args.standoff_mm is not None:
        layout = replace(layout, standoff_m=args.standoff_mm / 1000.0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    points = reach_map(layout, step_deg=args.step, limit_deg=args.limit)
    write_csv(points, out / "reach.csv")
    write_png(points, out / "reach.png", layout)
    reachable = sum(p.q is not None for p in points)
    print(
        f"{reachable}/{len(points)} viewpoints reachable; wrote {out / 'reach.csv'} and {out / 'reach.png'}"
    )
    return 0
