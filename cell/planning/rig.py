"""The cell's camera rig as the planner and the coverage check see it: the standoff, the
projector's place on the tool, the capture poses, and a recipe's part mesh. Plain numpy, from
the cell's geometry (:mod:`cell.geometry`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cell.recipe.schema import Recipe

ROOT = Path(__file__).resolve().parents[2]


def planner_geometry(light: Any = None, fixed_ok: bool = False) -> dict[str, Any]:
    """The cell's camera geometry for the planner, in mm: the standoff from the cell layout and
    the light's place (``light``: a :class:`cell.lighting.LightSource`, default the cell's
    default light): on the tool, ``projector_offset_mm`` in the camera frame; fixed in the cell,
    ``light_in_part_mm``, its position in the part frame (the study's lighting rule moves with
    the camera, so only the physics rule plans with a fixed source: ``fixed_ok``)."""
    from cell.geometry.frames import tcp_in_part_mm
    from cell.geometry.layout import DEFAULT_LAYOUT
    from cell.lighting import DEFAULT_LIGHTS, LightingError, ToolMount

    source = light if light is not None else DEFAULT_LIGHTS[0]
    if not isinstance(source.mount, ToolMount) and not fixed_ok:
        raise LightingError(
            f"lights.{source.name}: a source fixed in the cell is not planned with the study's "
            "map (its geometry moves with the camera); plan it with --admissibility physics"
        )
    out: dict[str, Any] = {"standoff_mm": DEFAULT_LAYOUT.standoff_m * 1000.0}
    if isinstance(source.mount, ToolMount):
        offset = tuple(float(v) for v in source.mount.camera_to_source()[:3, 3])
        out.update(projector_offset_mm=offset, light_in_part_mm=None)
    else:
        pose = tcp_in_part_mm(
            source.mount.pose_base, DEFAULT_LAYOUT.part_centre_base_m, DEFAULT_LAYOUT.part_yaw_rad
        )
        out.update(
            projector_offset_mm=(0.0, 0.0, 0.0),
            light_in_part_mm=tuple(float(v) for v in pose[:3, 3]),
        )
    return out


def planner_pose_fn() -> Any:
    """(yaw_deg, pitch_deg, standoff_mm) -> camera-to-part 4x4 in mm (cell.geometry.viewpoints)."""
    from cell.geometry.viewpoints import camera_in_part

    def pose(yaw_deg: float, pitch_deg: float, standoff_mm: float) -> Any:
        t = camera_in_part(yaw_deg, pitch_deg, standoff_mm / 1000.0)
        t[:3, 3] *= 1000.0
        return t

    return pose


def rig_for(recipe: Recipe) -> Any:
    """The planner's rig for a recipe: scale and standoff as planned, the cell's sensor."""
    from cell.planning.visibility import Rig

    plan = recipe.extra.get("plan", {})
    px_per_mm = float(plan.get("px_per_mm", 15.0))
    standoff = recipe.captures[0].standoff_mm
    return Rig(standoff_mm=standoff, px_per_mm=px_per_mm)


def recipe_path(recipe: Recipe, rel: str) -> Path:
    """A file a recipe names: beside the recipe, in the repository, or from the current folder."""
    for base in (recipe.source.parent if recipe.source else Path.cwd(), ROOT, Path.cwd()):
        p = (base / rel).resolve()
        if p.exists():
            return p
    raise FileNotFoundError(f"{rel} (named by recipe {recipe.name})")


def mesh_path(recipe: Recipe) -> Path:
    return recipe_path(recipe, recipe.part.mesh)
