"""What ``cell plan`` writes as the recipe (cell/cli/plan.py): the recipe's fields from the plan,
the author's settings a re-plan keeps, and the validated write."""

from __future__ import annotations

import argparse
import hashlib
import os
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cell.planning.ordering import Route
from cell.planning.planner import Plan
from cell.recipe.schema import SCHEMA, load_recipe

KEPT_ON_REPLAN = ("id", "camera", "detection", "golden", "notes")
RECIPE_KEY_ORDER = (
    *("schema", "id", "name", "version", "part", "pattern", "camera", "captures"),
    *("motion", "detection", "golden", "notes", "plan"),
)


def kept_exposure_us(out: Path, default: float = 41700.0) -> float:
    """The exposure a re-plan keeps (the existing recipe's camera, KEPT_ON_REPLAN), so that the
    physics plans at the exposure the recipe will run with."""
    try:
        old: Any = yaml.safe_load(out.read_text()) if out.is_file() else None
        value = float(old["camera"]["exposure_us"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return default
    return value if value > 0 and np.isfinite(value) else default


def keep_author_settings(recipe: dict[str, Any], out: Path) -> dict[str, Any]:
    """Re-planning into an existing recipe keeps what its author set that planning does not
    decide (id, camera, detection, golden, notes); captures, part, pattern and plan are new."""
    if not out.is_file():
        return recipe
    try:
        old = yaml.safe_load(out.read_text())
    except (OSError, yaml.YAMLError):
        return recipe
    if not isinstance(old, dict):
        return recipe
    merged = dict(recipe)
    for key in KEPT_ON_REPLAN:
        if key in old:
            merged[key] = old[key]
    order = [*RECIPE_KEY_ORDER]
    return {k: merged[k] for k in order if k in merged}


def write_recipe(out: Path, text: str) -> None:
    """Write the recipe only once it validates, so a recipe folder never holds a bad one."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(text)
    try:
        load_recipe(tmp)
    except Exception:
        tmp.unlink()
        raise
    os.replace(tmp, out)


def _via(route: Route | None) -> list[dict[str, float]]:
    if route is None or not route.free:  # no free route: the check names the colliding move
        return []
    return [{"yaw_deg": float(y), "pitch_deg": float(p)} for y, p in route.via]


def recipe_dict(
    plan: Plan,
    args: argparse.Namespace,
    name: str,
    study: Path,
    travel_is_robot: bool,
    routes: list[Route] | None = None,
) -> dict[str, Any]:
    """The recipe's fields from ``plan``; ``routes`` (cell.planning.ordering.tour_routes: home,
    each pose, home) puts each move's via points on the first exposure of the pose it goes to,
    and the last move's in ``motion.retract_via``."""
    smap = plan.success
    physics_rule = plan.physics is not None
    rog = smap.rog_mm if smap is not None else (args.rog_mm or 0.6)
    levels = smap.levels if smap is not None else int(args.levels)
    captures: list[dict[str, Any]] = []
    phases = int(getattr(args, "phases", 1))
    screen: Any = plan.physics if plan.exposure_sets else None  # a screen rule chose each pose's
    if screen is not None and screen.region_mm is not None:
        rog = round(float(screen.region_mm), 4)  # the screen physics's size, on the screen
    for k, r in enumerate(plan.rows):
        capture = {
            "yaw_deg": r.yaw_deg,
            "pitch_deg": r.pitch_deg,
            "standoff_mm": plan.rig.standoff_mm,
            "roi": {
                "x_px": r.roi_x_px,
                "y_px": r.roi_y_px,
                "width_px": r.roi_width_px,
                "height_px": r.roi_height_px,
            },
        }
        via = _via(routes[k]) if routes is not None else []
        if screen is not None:  # the pose's own exposures: each shift at each bracket
            cam = plan.candidates[plan.order[k]].camera_to_part
            for e in screen.exposure_plan(cam, plan.exposure_sets[k]):
                sx, sy = e["pattern_shift"]
                shot = {**capture, "exposure_us": round(float(e["exposure_us"]), 1)}
                if sx or sy:
                    shot["pattern_shift"] = {"x": sx, "y": sy}
                if via:  # on the way to the pose: its first exposure only
                    shot["via"], via = via, []
                captures.append(shot)
            continue
        # Further exposures at the same pose with the pattern at other phases: the robot stays,
        # the screen shifts (a defect under a region's centre lies on an edge in the other).
        captures.append({**capture, "via": via} if via else capture)
        for j in range(1, phases):
            captures.append({**capture, "pattern_shift": {"x": j / phases, "y": j / phases}})
    mesh = _mesh_ref(plan.part.source, args.part, args.out)
    if physics_rule:
        source: dict[str, Any] = {
            "admissibility": "physics",
            "physics": {
                "rule": "sim/admissibility.py",
                "exposure_us": args.exposure_us,
                "defect_mm": args.defect_mm,
                "band_dn": args.detect_dn,
            },
            # the claimed faces, relative to the recipe (the report folder may be elsewhere)
            "faces": os.path.relpath(
                Path(args.report_dir or args.out.parent).resolve() / f"{name}.plan.faces.json",
                args.out.resolve().parent,
            ),
            "study_map": plan.label,
        }
    else:
        digest = hashlib.sha256(study.read_bytes()).hexdigest()[:16]
        source = {
            "admissibility": plan.rule,
            "study": str(study),
            "study_sha256_16": digest,
            "study_map": plan.label,
        }
    motion: dict[str, Any] | None = None
    if getattr(args, "joint_speed", None) is not None or getattr(args, "joint_accel", None):
        v, a = getattr(args, "joint_speed", None), getattr(args, "joint_accel", None)
        motion = {"joint_speed_rad_s": 1.05 if v is None else float(v),
                  "joint_accel_rad_s2": 1.4 if a is None else float(a)}  # fmt: skip
    retract_via = _via(routes[-1]) if routes else []
    if retract_via:
        motion = {**(motion or {}), "retract_via": retract_via}
    out = {
        "schema": SCHEMA,
        "id": args.id if args.id is not None else 1000 + zlib.crc32(name.encode()) % 60000,
        "name": name,
        "version": 1,
        "part": {"mesh": mesh, "material": args.material},
        "pattern": {
            "kind": args.pattern,
            "rog_mm": rog,
            # the schema wants >= 2 levels; the reference pattern (one uniform light) uses none
            "levels": max(levels, 2),
            "colour": True,
            "brightness_pct": 80,
        },
        # The study's success maps hold at the study's one exposure (a Lambertian white at 80 %
        # of full scale), which is 10 ms for the camera twin at the 300 mm reference distance;
        # the physics rule plans at the exposure it is given.
        "camera": {
            "exposure_us": int(args.exposure_us) if physics_rule else 10000,
            "gain_db": 0,
            "pixel_format": "rgb8",
        },
        "captures": captures,
        "golden": {"path": f"golden/{name}"},
        "plan": {
            "tool": "cell plan",
            "px_per_mm": args.px_per_mm,
            "chi": args.threshold,
            "detect_dn": args.detect_dn,
            **source,
            "defects": list(plan.defects),
            "aggregate": plan.aggregate,
            "coverage_pct": round(plan.coverage_pct, 4),
            "inspectable_mm2": round(plan.part.inspectable_area_mm2, 3),
            "optimum_captures": len(plan.optimum.captures) if plan.optimum.optimal else None,
            "greedy_captures": len(plan.greedy.captures),
            "tour_s": round(plan.tour_s, 3),
            "travel_model": "robot twin moveJ" if travel_is_robot else "angular proxy",
            **(
                {"via_moves": sum(bool(r.via) for r in routes),
                 "colliding_moves": sum(not r.free for r in routes)}
                if routes is not None else {}
            ),
            "phases": phases,
            **(
                {"exposures_per_pose": [e.as_dict() for e in plan.exposure_sets]}
                if plan.exposure_sets else {}
            ),
        },
    }  # fmt: skip
    if motion is not None:  # the speed the tour was timed at, which the robot then moves at
        out["motion"] = motion
        out = {k: out[k] for k in RECIPE_KEY_ORDER if k in out}
    return out


def _mesh_ref(source: str, part: str, out: Path) -> str:
    """The recipe's part.mesh: a path relative to the recipe; for a built-in part its committed
    mesh under parts/ beside the recipe when there is one, else ``builtin:NAME``."""
    base = out.resolve().parent
    if source.startswith("builtin:"):
        stored = base / "parts" / f"{part}.ply"
        return "parts/" + stored.name if stored.is_file() else source
    return os.path.relpath(Path(part).resolve(), base)


def yaml_text(recipe: dict[str, Any], plan: Plan) -> str:
    head = (
        f"# Planned by `cell plan` for {plan.part.source} ({plan.label}).\n"
        "# Captures are in the order the robot takes them; docs/planning.md explains the method.\n"
    )
    return head + yaml.dump(
        recipe, Dumper=_NoAliases, sort_keys=False, default_flow_style=None, width=100
    )


class _NoAliases(yaml.SafeDumper):
    """Writes a value shared by two captures (the same ROI, say) out twice: a recipe is read by
    people, and the recipe reader refuses YAML aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True
