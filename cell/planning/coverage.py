"""Which faces of a part a recipe inspects, and how a defect is placed on a face (the shift's
seeding and the coverage audit draw them alike)."""

from __future__ import annotations

import json
import math

import numpy as np

from cell.planning.rig import mesh_path, planner_geometry, planner_pose_fn, recipe_path
from cell.recipe.schema import Recipe


def covered_faces(recipe: Recipe, audited: bool = True) -> np.ndarray:
    """Faces the recipe's captures inspect, by the planner's own rule (cell.planning); where
    the recipe names a coverage audit (plan.audit.faces, ``cell diag coverage-audit``), only the
    faces it confirmed on the mesh against the taught bands.

    The rule is the recipe's ``plan.admissibility``: ``physics`` names the faces the planner
    claimed (plan.faces, written by ``cell plan``); ``study`` (a recipe that names none, as
    every recipe up to emblem v6) and ``paper`` evaluate the study's map again."""
    from cell.planning import admissible, parts, visibility

    plan = recipe.extra.get("plan", {})
    rule = str(plan.get("admissibility", "study"))
    if rule == "physics":
        faces = np.asarray(
            json.loads(recipe_path(recipe, str(plan["faces"])).read_text())["faces"], np.int64
        )
        return _audited(recipe, faces, plan, audited)
    study = recipe_path(recipe, str(plan.get("study", "docs/study/success.csv")))
    part = parts.load_part(mesh_path(recipe))
    maps = admissible.success_maps(
        admissible.read_study_rows(study, admissible.rate_column(int(plan.get("detect_dn", 1)))),
        recipe.part.material,
        recipe.pattern.kind,
        plan.get("defects"),
        plan.get("aggregate", "mean"),
    )
    success = admissible.pick_map(maps, float(plan.get("chi", 0.8)), recipe.pattern.rog_mm)
    if rule == "paper":
        success = success.light_averaged()
    geo = planner_geometry()
    rig = visibility.Rig(
        standoff_mm=recipe.captures[0].standoff_mm,
        px_per_mm=float(plan.get("px_per_mm", 15.0)),
        projector_offset_mm=geo["projector_offset_mm"],
    )
    views = visibility.viewpoints(
        [(c.yaw_deg, c.pitch_deg) for c in recipe.captures], planner_pose_fn(), rig.standoff_mm
    )
    chi = float(plan.get("chi", 0.8))
    vis = visibility.evaluate(part, views, rig, success, chi, need_lit=rule != "paper")
    return _audited(recipe, np.flatnonzero(vis.inspected.any(axis=0)), plan, audited)


def _audited(recipe: Recipe, faces: np.ndarray, plan: dict, audited: bool) -> np.ndarray:
    audit = plan.get("audit")
    if audited and audit:
        confirmed = json.loads(recipe_path(recipe, str(audit["faces"])).read_text())["faces"]
        faces = np.intersect1d(faces, np.asarray(confirmed, dtype=faces.dtype))
    return faces


def place_on_face(
    rng: np.random.Generator, triangle: np.ndarray, normal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A uniform point of a triangle and a random unit direction in its plane (a defect's
    centre and orientation; the shift and ``cell diag coverage-audit`` draw them alike)."""
    r1, r2 = rng.random(2)
    a, b = 1 - math.sqrt(r1), math.sqrt(r1) * (1 - r2)
    point = a * triangle[0] + b * triangle[1] + (1 - a - b) * triangle[2]
    t = np.cross(normal, rng.normal(size=3))
    t /= np.linalg.norm(t) or 1.0
    return point, t


def inspectable_faces(recipe: Recipe) -> np.ndarray:
    """Every inspectable face of the recipe's part (cell.planning.parts.inspectable_mask): where
    a real line's defects can be, whatever the recipe looks at."""
    from cell.planning import parts

    return np.flatnonzero(parts.load_part(mesh_path(recipe)).inspectable)
