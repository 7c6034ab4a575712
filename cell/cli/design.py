"""``cell design PART --layouts FILE [FILE ...] --out DIR``: plan a part under each candidate
lighting layout and compare them by measurement (issue 16 s3).

    cell design emblem --layouts recipes/layouts/*.yaml --out runs/design-emblem \\
        [--step-deg 20] [--confirm 40] [--coverage 0.999] [--no-robot]

Each layout (cell/planning/design.py says what a layout file holds) is planned with the physics
rule (sim/admissibility.py) on the same candidates: the robot's reach with the layout's tool
(its housing on the flange), the layout's sources (each one exposure at a pose where it shows
something), the layout's exposure. A layout the physics cannot model yet is listed with the
reason. Writes DIR/design.md and DIR/design.json (the table: layout, poses, exposures, claimed
coverage, render-confirmed coverage where --confirm > 0, reachable area, cycle time at the
robot's real speeds, what limits the rest), DIR/LAYOUT.plan.png per layout and
DIR/coverage.png side by side; a progress bar on stderr; the last line of stdout is the
table as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from cell import compose
from cell.planning import design
from cell.planning.parts import load_part
from cell.planning.planner import PlanSettings, make_plan, uncovered_reasons
from cell.planning.report import coverage_png
from cell.planning.visibility import Rig


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design",
        help="plan a part under candidate lighting layouts and compare them",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("part", help="mesh path (STL/OBJ/PLY, mm) or built-in part name (emblem)")
    p.add_argument("--layouts", nargs="+", required=True, type=Path, help="layout YAML files")
    p.add_argument("--out", type=Path, required=True, help="folder for the table and pictures")
    p.add_argument("--material", choices=("metal", "dielectric"), default="metal")
    p.add_argument("--pattern", default="interlaced-xy")
    p.add_argument("--levels", type=int, default=20)
    p.add_argument("--rog-mm", type=float, default=0.6)
    p.add_argument("--px-per-mm", type=float, default=15.0)
    p.add_argument("--threshold", type=float, default=0.8, help="chi")
    p.add_argument("--detect-dn", type=float, default=6.0, help="the compare's band [DN]")
    p.add_argument("--defect-mm", type=float, default=0.45)
    p.add_argument("--coverage", type=float, default=0.999, help="target fraction of the area")
    p.add_argument("--step-deg", type=float, default=20.0, help="candidate grid step")
    p.add_argument("--limit-deg", type=float, default=80.0)
    p.add_argument("--time-limit-s", type=float, default=60.0, help="search safety net")
    p.add_argument("--confirm", type=int, default=0, help="faces per stratum to render (0: none)")
    p.add_argument("--no-robot", action="store_true", help="ignore robot reachability")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        part = load_part(args.part)
        layouts = [design.load_layout(p) for p in args.layouts]
    except (OSError, ValueError) as exc:
        print(f"cell design: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    bar = tqdm(total=len(layouts), desc="layouts", unit="layout", disable=args.no_progress)
    rows: list[design.Row] = []
    for layout in layouts:
        bar.set_postfix_str(layout.name)
        rows.append(_one(args, part, layout, bar))
        bar.update(1)
    bar.close()
    pictures = [r.picture for r in rows if r.picture]
    if pictures:
        design.side_by_side(pictures, args.out / "coverage.png")
    settings = (
        f"Part {part.source}, {args.material}, {args.pattern} x {args.levels}, "
        f"{args.px_per_mm:g} px/mm, chi {args.threshold:g} at a {args.detect_dn:g} DN band, "
        f"{args.defect_mm:g} mm defects; candidates every {args.step_deg:g} deg to "
        f"+-{args.limit_deg:g}; target {100 * args.coverage:g} %; "
        f"{'no robot' if args.no_robot else 'robot twin reach and moveJ'}."
    )
    (args.out / "design.md").write_text(design.table_markdown(rows, settings))
    table = [r.as_dict() for r in rows]
    (args.out / "design.json").write_text(json.dumps(table, indent=1) + "\n")
    print(json.dumps({"layouts": table}, sort_keys=True), flush=True)
    return 0


def _one(args: argparse.Namespace, part: Any, layout: design.Layout, bar: Any) -> design.Row:
    t0 = time.perf_counter()
    row = design.Row(layout.name, len(layout.lights))
    why = design.unmodelled(layout)
    if why is not None:
        row.limits = f"not modelled: {why}"
        return row
    from cell.compose.planner import planner_physics, planner_screen_physics

    physics = dict(
        material=args.material, exposure_us=layout.exposure_us, pattern=args.pattern,
        levels=args.levels, colour=True, brightness_pct=80.0, band_dn=args.detect_dn,
        chi=args.threshold, size_mm=args.defect_mm, defects=None, aggregate="mean",
    )  # fmt: skip
    light0 = layout.lights[0]
    per_source = 1  # exposures a source takes at a pose
    if light0.kind == "screen":
        rule: Any = planner_screen_physics(
            mount=_screen_pose(light0), fixed=not light0.on_tool,
            screen_mm=design.screen_size_mm(light0), **physics,
        )  # fmt: skip
        per_source = rule.exposures
    else:
        rule = planner_physics(**physics)
    rigs = []
    extras: list[Any] = []
    for light in layout.lights:
        geo = compose.planner_geometry(light, fixed_ok=True)
        rigs.append(
            Rig(
                standoff_mm=geo["standoff_mm"],
                px_per_mm=args.px_per_mm,
                projector_offset_mm=geo["projector_offset_mm"],
                light_in_part_mm=geo["light_in_part_mm"],
            )
        )
        if light.on_tool:
            from cell.geometry.layout import DEFAULT_LAYOUT

            extras.append(light.tool_box(DEFAULT_LAYOUT.tcp_offset_m))
    pose_fn = compose.planner_pose_fn()
    if args.no_robot:
        from cell.planning.ordering import angular_proxy

        reach_fn, travel_fn = None, angular_proxy(pose_fn, rigs[0].standoff_mm)
    else:
        reach_fn, travel_fn = compose.planner_robot(
            args.step_deg, args.limit_deg, rigs[0].standoff_mm, tuple(extras)
        )
    settings = PlanSettings(
        chi=args.threshold, coverage=args.coverage, step_deg=args.step_deg,
        limit_deg=args.limit_deg, time_limit_s=args.time_limit_s,
    )  # fmt: skip
    plan = make_plan(
        part, None, rigs[0], pose_fn, travel_fn, reach_fn, settings,
        physics=rule, rule="physics", more_lights=rigs[1:],
    )  # fmt: skip
    total = part.inspectable_area_mm2
    row.poses = len(plan.order)
    row.exposures = int(sum(plan.exposures)) * per_source
    row.claimed_pct = round(plan.coverage_pct, 2)
    row.reachable_pct = round(100 * plan.problem.reachable_area / plan.problem.total_area, 2)
    # a move whose straight joint path collides costs COLLIDING_MOVE_S in the tour; the cycle
    # counts its moveJ time and the table says how many there are
    row.colliding_moves = int(plan.tour_s // compose.COLLIDING_MOVE_S)
    tour = plan.tour_s - row.colliding_moves * compose.COLLIDING_MOVE_S
    row.cycle_s = round(design.cycle_s(tour, row.exposures, layout.exposure_us), 1)
    row.limits = design.limits_text(uncovered_reasons(plan), total)
    if row.colliding_moves:
        row.limits += f"; {row.colliding_moves} moves of the tour collide"
    labels = [f"{r.n}: yaw {r.yaw_deg:g}, pitch {r.pitch_deg:g}" for r in plan.rows]
    picture = args.out / f"{layout.name}.plan.png"
    title = f"{layout.name}: {row.poses} poses, {row.exposures} exposures, {row.claimed_pct:.1f}%"
    coverage_png(str(picture), part, plan.owner, labels, title)
    row.picture = str(picture)
    if args.confirm > 0 and len(layout.lights) == 1:
        from cell.compose.design import confirm

        sub = bar.__class__(total=2 * args.confirm, desc=f"  render {layout.name}", leave=False,
                            disable=bar.disable)  # fmt: skip
        got = confirm(
            plan, material=args.material, exposure_us=layout.exposure_us, pattern=args.pattern,
            levels=args.levels, rog_mm=args.rog_mm, brightness_pct=80.0,
            band_dn=args.detect_dn, size_mm=args.defect_mm, samples=args.confirm,
            progress=lambda n, _t: sub.update(n - sub.n),
            screen=(
                (_screen_pose(light0), not light0.on_tool, design.screen_size_mm(light0))
                if light0.kind == "screen" else None
            ),
        )  # fmt: skip
        sub.close()
        row.rendered_pct, row.rendered_se_pct = got["rendered_pct"], got["rendered_se_pct"]
        (args.out / f"{layout.name}.confirm.json").write_text(json.dumps(got, indent=1) + "\n")
    row.seconds = round(time.perf_counter() - t0, 1)
    return row


def _screen_pose(light: Any) -> Any:
    """A screen's pose: in the camera frame (on the tool) or in the part frame (fixed) [mm]."""
    from cell.geometry.frames import tcp_in_part_mm
    from cell.geometry.layout import DEFAULT_LAYOUT

    if light.on_tool:
        return light.mount.camera_to_source()
    return tcp_in_part_mm(
        light.mount.pose_base, DEFAULT_LAYOUT.part_centre_base_m, DEFAULT_LAYOUT.part_yaw_rad
    )
