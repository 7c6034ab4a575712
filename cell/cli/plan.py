"""``cell plan PART``: plan the captures that inspect a part.

    cell plan emblem --material metal --pattern interlaced-xy --px-per-mm 15 --threshold 0.8 \\
        --out recipes/emblem-interlaced-xy.yaml [--admissibility physics|study|paper] \\
        [--config CELL.yaml] [--study docs/study/success.csv] [--time-limit-s 60]

Which faces a capture can inspect (``--admissibility``):
- ``physics`` (default): from the physics of each face's real geometry under the cell's light
  (sim/admissibility.py): its 3D viewing and lighting directions, the golden level at
  ``--exposure-us`` (saturation included), and the change each defect kind of ``--defect-mm``
  makes over its footprint; admissible where the share of its pixels changed by the band
  (``--detect-dn``, default 6 DN: the shipped recipes' band floor) reaches chi.
- ``study``: a lookup into a study's success map at (scale, viewing angle, signed lighting
  angle), the light assumed in the plane of incidence (how the recipes up to v6 were planned).
- ``paper``: the paper's section 6 rule: admissible by viewing angle and scale alone, the
  study's success rates averaged over its lighting angles (the paper's study by default).

PART is a mesh (STL, OBJ, PLY; mm, in the part frame) or a built-in part (``emblem``). Writes the
recipe (schema cell-recipe/1), and next to it (or in --report-dir) NAME.plan.md and NAME.plan.csv
(one row per capture: the paper's Table 5 columns), NAME.plan.png (the part coloured by
capture, uncovered faces in black) and NAME.plan.map.png (the success map with the angles the
faces meet). Prints as its last line one JSON object with captures,
coverage_pct, optimum_captures, greedy_captures, seconds and more. The same inputs give the same
outputs (unless the search's time limit cuts it, which the JSON reports as time_limit_hit).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cell import compose
from cell.cli.plan_recipe import (
    keep_author_settings,
    kept_exposure_us,
    recipe_dict,
    write_recipe,
    yaml_text,
)
from cell.hal import PATTERN_KINDS
from cell.planning.admissible import (
    DEFAULT_CHI,
    pick_map,
    rate_column,
    read_study_rows,
    success_maps,
)
from cell.planning.ordering import angular_proxy, tour_routes
from cell.planning.parts import load_part
from cell.planning.planner import Plan, PlanSettings, make_plan, uncovered_reasons
from cell.planning.report import coverage_png, success_map_png, table_csv, table_markdown
from cell.planning.visibility import Rig

DEFAULT_STUDIES = (Path("docs/study/success.csv"), Path("docs/study/success.csv.gz"))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the captures that inspect a part (recipe, table, picture)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("part", help="mesh path (STL/OBJ/PLY, mm) or built-in part name (emblem)")
    p.add_argument("--material", choices=("metal", "dielectric"), default="metal")
    p.add_argument("--pattern", choices=PATTERN_KINDS, default="interlaced-xy")
    p.add_argument("--px-per-mm", type=float, default=15.0, help="scale at the part centre")
    p.add_argument("--threshold", type=float, default=DEFAULT_CHI, help="chi (default 0.8)")
    p.add_argument("--out", type=Path, required=True, help="recipe YAML to write")
    p.add_argument(
        "--study", type=Path, default=None, help="success.csv or .csv.gz (default: docs/study/)"
    )
    p.add_argument(
        "--admissibility",
        choices=("physics", "study", "paper"),
        default="physics",
        help="what decides a face admissible (default physics; see above)",
    )
    p.add_argument(
        "--exposure-us",
        type=float,
        default=None,
        help="physics: the recipe's exposure (default: the exposure of the recipe re-planned "
        "into, which re-planning keeps, else 41.7 ms, the shipped recipes')",
    )
    p.add_argument("--levels", type=int, default=20, help="physics: the pattern's levels")
    p.add_argument(
        "--defect-mm", type=float, default=0.45, help="physics: defect size (the smallest seeded)"
    )
    p.add_argument(
        "--rog-mm", type=float, default=None, help="region size (default: best; physics 0.6)"
    )
    p.add_argument("--defects", default=None, help="defect kinds to require (default: all)")
    p.add_argument("--aggregate", choices=("mean", "min"), default="mean")
    p.add_argument(
        "--detect-dn",
        type=int,
        default=None,
        help="the compare's band [DN]: physics default 6; study/paper: the study's column "
        "success_rate_chiN (default 1: success_rate)",
    )
    p.add_argument("--coverage", type=float, default=0.999, help="target fraction of the area")
    p.add_argument("--time-limit-s", type=float, default=120.0, help="search safety net")
    p.add_argument("--node-limit", type=int, default=100_000, help="B&B node budget")
    p.add_argument("--step-deg", type=float, default=10.0, help="candidate grid step")
    p.add_argument("--limit-deg", type=float, default=80.0, help="candidate yaw/pitch limit")
    p.add_argument("--report-dir", type=Path, default=None, help="default: beside the recipe")
    p.add_argument("--id", type=int, default=None, help="recipe id (default: from the name)")
    p.add_argument("--name", default=None, help="recipe name (default: the --out file's stem)")
    p.add_argument("--no-verify", action="store_true", help="skip the face-id render check")
    p.add_argument("--no-robot", action="store_true", help="ignore robot reachability")
    p.add_argument(
        "--config",
        default=None,
        help="the cell whose light to plan with (its lights: section; default: the built-in "
        "sim cell's tool-mounted projector)",
    )
    p.add_argument(
        "--layout",
        type=Path,
        default=None,
        help="plan with the light of this lighting layout (recipes/layouts/*.yaml, read as cell "
        "design reads them) in place of the config's lights: section; one source",
    )
    p.add_argument(
        "--phases",
        type=int,
        default=1,
        choices=range(1, 5),
        metavar="N",
        help="exposures per capture, the k-th with the pattern shifted k/N of a region in x and "
        "y (pattern_shift; docs/decisions/0003-second-pattern-phase.md); default 1",
    )
    p.add_argument(
        "--joint-speed", type=float, default=None,
        help="moveJ leading-joint speed [rad/s] the tour is timed at and the recipe's motion: "
        "section states (default: none written, URScript's 1.05; the UR5e takes up to pi)",
    )  # fmt: skip
    p.add_argument(
        "--joint-accel", type=float, default=None,
        help="moveJ leading-joint acceleration [rad/s^2] (default 1.4; ur-rtde takes up to 40)",
    )  # fmt: skip
    p.set_defaults(func=run)


def _speeds(args: argparse.Namespace) -> tuple[float, float]:
    """The moveJ speed and acceleration the plan is timed at (the recipe's motion:)."""
    v = getattr(args, "joint_speed", None)
    a = getattr(args, "joint_accel", None)
    return (1.05 if v is None else float(v), 1.4 if a is None else float(a))


def run(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    v, a = _speeds(args)
    if not (0 < v <= 3.14 and 0 < a <= 40):  # the recipe's motion: limits (cell.recipe.schema)
        print(f"cell plan: --joint-speed {v:g} / --joint-accel {a:g}: expected (0, 3.14] rad/s "
              "and (0, 40] rad/s^2 (what the UR driver sends)", file=sys.stderr)  # fmt: skip
        return 2
    rule = getattr(args, "admissibility", "study")
    physics_rule = rule == "physics"
    if getattr(args, "detect_dn", None) is None:
        args.detect_dn = 6 if physics_rule else 1
    study = args.study or next((p for p in DEFAULT_STUDIES if p.is_file()), DEFAULT_STUDIES[0])
    if not physics_rule and not study.is_file():
        print(f"cell plan: no study CSV at {study} (give --study)", file=sys.stderr)
        return 2
    smap, physics = None, None
    try:
        part = load_part(args.part)
        defects = tuple(args.defects.split(",")) if args.defects else None
        if physics_rule:
            if getattr(args, "exposure_us", None) is None:
                args.exposure_us = kept_exposure_us(args.out)
            # the light planned with: the layout's where one is given, as the geometry below
            light = _cell_light(args.config, getattr(args, "layout", None))[0]
            physics = physics_rule_of(args, defects, light, _layout_standoff(args))
        else:
            maps = success_maps(
                read_study_rows(study, rate_column(args.detect_dn)),
                args.material,
                args.pattern,
                defects,
                args.aggregate,
            )
            smap = pick_map(maps, args.threshold, args.rog_mm, args.px_per_mm)
    except (OSError, ValueError) as exc:
        print(f"cell plan: {exc}", file=sys.stderr)
        return 2
    try:
        light, tool_extras = _cell_light(args.config, getattr(args, "layout", None))
        geometry = compose.planner_geometry(light, fixed_ok=physics_rule)
    except ValueError as exc:  # a bad config or a light the planner cannot plan with
        print(f"cell plan: {exc}", file=sys.stderr)
        return 2
    rig = Rig(
        standoff_mm=_layout_standoff(args) or geometry["standoff_mm"],
        px_per_mm=args.px_per_mm,
        projector_offset_mm=geometry["projector_offset_mm"],
        light_in_part_mm=geometry.get("light_in_part_mm"),
    )
    pose_fn = compose.planner_pose_fn()
    speeds = _speeds(args)
    if args.no_robot:
        reach_fn, travel_fn = None, angular_proxy(pose_fn, rig.standoff_mm, *speeds)
    else:
        reach_fn, travel_fn = compose.planner_robot(
            args.step_deg, args.limit_deg, rig.standoff_mm, tool_extras, *speeds
        )
    settings = PlanSettings(
        chi=args.threshold,
        coverage=args.coverage,
        step_deg=args.step_deg,
        limit_deg=args.limit_deg,
        time_limit_s=args.time_limit_s,
        node_limit=args.node_limit,
    )
    plan = make_plan(
        part, smap, rig, pose_fn, travel_fn, reach_fn, settings, physics=physics, rule=rule
    )
    verify = None if args.no_verify else _verify(plan)

    name = args.name or args.out.stem
    report_dir = args.report_dir or args.out.parent
    stem = report_dir / name
    report_dir.mkdir(parents=True, exist_ok=True)
    wrote_recipe = False
    # each move's route (its via points where the straight joint path collides)
    routes = tour_routes([(v.yaw_deg, v.pitch_deg) for v in plan.capture_views], travel_fn)
    if plan.order:
        recipe = recipe_dict(
            plan, args, name, study, travel_is_robot=not args.no_robot, routes=routes
        )
        recipe = keep_author_settings(recipe, args.out)
        write_recipe(args.out, yaml_text(recipe, plan))
        wrote_recipe = True
    else:
        print(
            f"cell plan: no viewpoint inspects any face at chi {args.threshold:g} with "
            f"{plan.label}; no recipe written (the table and picture say why)",
            file=sys.stderr,
        )
    Path(f"{stem}.plan.md").write_text(_markdown(plan, name, study, verify))
    Path(f"{stem}.plan.csv").write_text(table_csv(plan.rows))
    labels = [f"{r.n}: yaw {r.yaw_deg:g}, pitch {r.pitch_deg:g}" for r in plan.rows]
    title = (
        f"{part.name}: {plan.label}, {args.px_per_mm:g} px/mm, chi {args.threshold:g} - "
        f"{len(plan.order)} poses, {plan.coverage_pct:.2f}% inspected"
    )
    coverage_png(f"{stem}.plan.png", part, plan.owner, labels, title)
    if plan.success is not None:
        _map_png(plan, f"{stem}.plan.map.png", args.px_per_mm)
    if physics_rule:  # the claimed faces: what cell line seeds by (plan.faces)
        faces = np.flatnonzero(plan.owner >= 0)
        Path(f"{stem}.plan.faces.json").write_text(
            json.dumps({"tool": "cell plan", "faces": [int(f) for f in faces]}) + "\n"
        )
    summary = _summary(plan, verify, time.perf_counter() - t_start, int(getattr(args, "phases", 1)))
    summary.update(
        via_moves=None if routes is None else sum(bool(r.via) for r in routes),
        recipe=str(args.out) if wrote_recipe else None,
        table=f"{stem}.plan.md",
        picture=f"{stem}.plan.png",
    )
    print(json.dumps(summary, sort_keys=True), flush=True)
    return 0 if wrote_recipe else 1


def _map_png(plan: Plan, path: str, scale: float) -> None:
    """The success map at the recipe's scale (interpolated like the planner does) and the
    (view, light) pairs of every front-facing, visible, lit face from every candidate."""
    m = plan.success
    assert m is not None
    v, li = np.meshgrid(m.view_deg, m.light_deg, indexing="ij")
    rate = m.success(np.full(v.shape, scale), v, li)
    vis = plan.visibility
    ok = vis.front & vis.in_fov & vis.visible & vis.lit
    pairs = np.column_stack([vis.view_deg[ok], vis.light_deg[ok]])
    if len(pairs) > 200_000:  # enough to show where they fall
        pairs = pairs[:: len(pairs) // 200_000]
    title = f"{m.label}, {scale:g} px/mm; red: faces' (view, light); white: chi"
    success_map_png(path, rate, m.view_deg, m.light_deg, pairs, plan.settings.chi, title)


def _verify(plan: Plan) -> dict[str, Any]:
    """Render each capture's face ids and check the faces it claims are seen there."""
    areas = plan.part.face_areas_mm2
    claimed_area = confirmed_area = 0.0
    missing_faces = 0
    per_capture = []
    seen_any = np.zeros(len(areas), bool)
    rig = plan.rig
    renderer = compose.planner_face_id_renderer(
        plan.part.mesh, rig.sensor_px[0], rig.sensor_px[1], rig.focal_px, rig.principal_px
    )
    with renderer:
        for vp, faces in zip(plan.capture_views, plan.claimed, strict=True):
            ids = renderer.render(vp.camera_to_part)
            seen = np.bincount(ids[ids >= 0].ravel(), minlength=len(areas)) > 0
            ok = seen[faces]
            seen_any[faces[ok]] = True
            claimed_area += float(areas[faces].sum())
            confirmed_area += float(areas[faces[ok]].sum())
            missing_faces += int((~ok).sum())
            per_capture.append(float(areas[faces[ok]].sum() / max(areas[faces].sum(), 1e-12)))
    covered = plan.owner >= 0
    render_cov = float(areas[covered & seen_any].sum()) / plan.part.inspectable_area_mm2
    return {
        "confirmed_pct": 100.0 * confirmed_area / max(claimed_area, 1e-12),
        "faces_not_confirmed": missing_faces,
        "render_coverage_pct": 100.0 * render_cov,
        "per_capture_confirmed_pct": [round(100 * x, 3) for x in per_capture],
    }


def _layout_standoff(args: argparse.Namespace) -> float | None:
    """The working distance a ``--layout`` file states (its ``standoff_mm``), else None."""
    path = getattr(args, "layout", None)
    if path is None:
        return None
    from cell.planning.design import load_layout

    return load_layout(path).standoff_mm


def physics_rule_of(
    args: argparse.Namespace,
    defects: tuple[str, ...] | None,
    light: Any = None,
    standoff_mm: float | None = None,
) -> Any:
    """The physics rule for the plan's settings (built by the composition root): under a
    pattern screen seen in reflection where the cell's light is one (each pose then takes its
    own exposures), else a point source's."""
    from cell.compose.planner import planner_physics, planner_screen_physics
    from cell.planning import design

    if light is not None and light.kind == "screen":
        return planner_screen_physics(
            mount=design.screen_mount(light), fixed=not light.on_tool,
            screen_mm=design.screen_size_mm(light), pitch_mm=light.pixel_pitch_mm,
            standoff_mm=standoff_mm, **_physics_settings(args, defects),
        )  # fmt: skip
    return planner_physics(**_physics_settings(args, defects))


def _physics_settings(args: argparse.Namespace, defects: tuple[str, ...] | None) -> dict[str, Any]:
    return dict(
        material=args.material,
        exposure_us=float(args.exposure_us),
        pattern=args.pattern,
        levels=int(args.levels),
        colour=True,
        brightness_pct=80.0,
        band_dn=float(args.detect_dn),
        chi=float(args.threshold),
        size_mm=float(args.defect_mm),
        defects=defects,
        aggregate=args.aggregate,
    )


def _cell_light(
    config_path: str | None, layout_path: Path | None = None
) -> tuple[Any, tuple[Any, ...]]:
    """The cell's one light and the boxes it adds to the tool (for the robot's reach map); with
    ``layout_path``, the light of that layout file (cell.planning.design.load_layout, as ``cell
    design`` reads it) in the config's place."""
    from dataclasses import replace

    from cell import config as config_mod
    from cell.compose.build import cell_lighting

    cfg = config_mod.load(config_path)
    if layout_path is not None:
        from cell.planning.design import load_layout

        cfg = replace(cfg, source=str(layout_path), lights=load_layout(layout_path).lights)
    light, layout = cell_lighting(cfg)
    return light, layout.tool_extras


def _summary(
    plan: Plan, verify: dict[str, Any] | None, seconds: float, phases: int = 1
) -> dict[str, Any]:
    p = plan.problem
    out: dict[str, Any] = {
        "part": plan.part.source,
        "study_map": plan.label,
        "admissibility": plan.rule,
        "poses": len(plan.order),  # robot poses
        # exposures: every pose under each phase, or each pose's own where the rule chose them
        "captures": sum(plan.exposures) if plan.exposure_sets else len(plan.order) * phases,
        "exposure_sets": [e.as_dict() for e in plan.exposure_sets] or None,
        "coverage_pct": round(plan.coverage_pct, 4),
        "covered_mm2": round(plan.covered_area_mm2, 3),
        "inspectable_mm2": round(plan.part.inspectable_area_mm2, 3),
        "reachable_pct": round(100 * p.reachable_area / p.total_area, 4),
        "target_pct": round(100 * p.target / p.total_area, 4),
        "optimum_captures": len(plan.optimum.captures) if plan.optimum.optimal else None,
        "optimum_lower_bound": plan.optimum.lower_bound,
        "optimum_proven": plan.optimum.optimal,
        "greedy_captures": len(plan.greedy.captures),
        "bnb_nodes": plan.bnb.nodes,
        "bnb_complete": plan.bnb.complete,
        "time_limit_hit": plan.bnb.time_limit_hit,
        "candidates": len(plan.candidates),
        "unreachable_candidates": len(plan.unreachable),
        "tour_s": round(plan.tour_s, 3),
        # moves of the tour with no collision-free route, straight or through one or two via
        # points (each costs COLLIDING_MOVE_S)
        "colliding_moves": int(plan.tour_s // compose.COLLIDING_MOVE_S),
        "seconds": round(seconds, 2),
    }
    out["not_inspected_mm2"] = {k: round(v, 3) for k, v in uncovered_reasons(plan).items()}
    if verify is not None:
        out["render_confirmed_pct"] = round(verify["confirmed_pct"], 4)
        out["render_coverage_pct"] = round(verify["render_coverage_pct"], 4)
        out["render_faces_not_confirmed"] = verify["faces_not_confirmed"]
    return out


def _markdown(plan: Plan, name: str, study: Path, verify: dict[str, Any] | None) -> str:
    p, s = plan.problem, plan.settings
    opt = (
        f"{len(plan.optimum.captures)} (proven optimal)"
        if plan.optimum.optimal
        else f">= {plan.optimum.lower_bound:g} (not proven: {plan.optimum.status})"
    )
    lines = [
        f"# Plan {name}: {plan.part.source}, {plan.label}",
        "",
        f"- admissibility: {plan.rule}"
        + (f" (study `{study}`)" if plan.success is not None else " (sim/admissibility.py)")
        + f"; chi = {s.chi:g}; scale {plan.rig.px_per_mm:g} px/mm at "
        f"{plan.rig.standoff_mm:g} mm; defects {', '.join(plan.defects)} ({plan.aggregate})",
        f"- candidates: {len(plan.candidates)} reachable of "
        f"{len(plan.candidates) + len(plan.unreachable)} (yaw/pitch every {s.step_deg:g} deg "
        f"to +-{s.limit_deg:g})",
        f"- inspectable {p.total_area:,.2f} mm², reachable {100 * p.reachable_area / p.total_area:.2f}%, "
        f"target {100 * p.target / p.total_area:.2f}%",
        f"- captures: branch and bound {len(plan.order)} ({plan.bnb.nodes} nodes, "
        f"{'complete' if plan.bnb.complete else 'cut by its limit'}), greedy "
        f"{len(plan.greedy.captures)}, exact optimum {opt}",
        f"- inspected {plan.covered_area_mm2:,.2f} mm² = {plan.coverage_pct:.2f}%; "
        f"tour (home, captures, home) {plan.tour_s:.2f} s",
    ]
    if verify is not None:
        lines.append(
            f"- face-id render check: {verify['confirmed_pct']:.2f}% of the claimed area seen "
            f"in the renders ({verify['faces_not_confirmed']} face claims not confirmed); "
            f"coverage by the renders {verify['render_coverage_pct']:.2f}%"
        )
    why = uncovered_reasons(plan)
    lines.append(
        "- not inspected, by the first condition failing from every reachable viewpoint: "
        + ", ".join(f"{k.replace('_', ' ')} {v:,.1f} mm²" for k, v in why.items())
    )
    lines += ["", table_markdown(plan.rows, p.total_area)]
    return "\n".join(lines)
