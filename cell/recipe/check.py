"""``cell recipe check``: would this recipe run on this cell? Checked with no device.

The same steps the cell takes when it loads a recipe (schema, plan compiled against the cell's
geometry, the dry run of :mod:`cell.recipe.plan`: sensor region, exposure, every moveJ of the
cycle against the robot's collision model, golden data matching the cell's camera), plus what
the cell's dry run leaves to the engine: every capture pose has a collision-free arm
configuration, and the part's mesh is there. The authoring pages in the HMI run this same
function on every edit.

The cell's model comes in as a :class:`CellModel` (the composition root builds it from a config
with the robot's collision model, :mod:`cell.compose.recipe_check`), so this module loads no
simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cell.geometry.cell_model import joints_for_fn, path_check_fn, retract_for
from cell.geometry.cell_model import tcp_pose_fn as _tcp_pose_fn
from cell.geometry.layout import CellLayout
from cell.recipe import golden as golden_mod
from cell.recipe.plan import (
    RETRACT,
    Configure,
    Limits,
    Move,
    Settle,
    ShowPattern,
    compile_plan,
    dry_run,
)
from cell.recipe.schema import Recipe, load_recipe, parse
from cell.recipe.yamlnodes import SchemaError, load

MoveTime = Callable[[Any, Any, float, float], float]  # (q0, q1, speed, accel) -> s


@dataclass(frozen=True)
class CellModel:
    """What the check needs of a cell: its geometry and collision model, its camera's limits,
    its projector's scale, where its golden data lives and what it was taught under."""

    layout: CellLayout
    collision: Any  # a CollisionModel (cell.geometry.cell_model)
    limits: Limits
    px_per_mm_at: Callable[[float], float]  # the projector's px/mm at a standoff [mm]
    data_dir: Path
    camera_identity: dict[str, Any] = field(default_factory=dict)
    move_time_s: MoveTime | None = None  # moveJ duration between two configurations
    name: str = "cell"
    # the collision model with this recipe's part in it (its mesh's envelope above the part
    # frame, where the cell's own model has only the slab below it); None: ``collision``
    collision_for: Callable[[Recipe], Any] | None = None


@dataclass
class CheckResult:
    """``problems`` is empty when the recipe would run; ``kind`` of each problem in ``kinds``
    (schema, mesh, reach, path, camera, golden) so a page can show it at its field."""

    source: str
    problems: list[str] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    recipe: Recipe | None = None
    captures: list[dict[str, Any]] = field(default_factory=list)
    cycle_s: float | None = None
    golden: str = "none"  # none | stale | ok | skipped

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, kind: str, problem: str) -> None:
        self.kinds.append(kind)
        self.problems.append(problem)

    def to_dict(self) -> dict[str, Any]:
        r = self.recipe
        return {
            "ok": self.ok,
            "source": self.source,
            "recipe": None if r is None else {"name": r.name, "id": r.id, "version": r.version},
            "problems": [
                {"kind": k, "text": p} for k, p in zip(self.kinds, self.problems, strict=True)
            ],
            "captures": self.captures,
            "cycle_s": None if self.cycle_s is None else round(self.cycle_s, 3),
            "golden": self.golden,
        }


def check_file(path: str | Path, model: CellModel, golden: bool = True) -> CheckResult:
    """Check the recipe file at ``path`` against ``model``; ``golden=False`` skips the golden
    data (a recipe before its teach)."""
    result = CheckResult(str(path))
    try:
        recipe = load_recipe(path)
    except SchemaError as exc:
        for e in exc.errors:
            result.add("schema", e)
        return result
    return check_recipe(recipe, model, golden, result)


def check_text(
    text: str, source: str, folder: Path, model: CellModel | None, golden: bool = True
) -> CheckResult:
    """Check a recipe given as text, as if it were a file in ``folder`` (its mesh and golden
    paths resolve there). Without ``model``, the schema only."""
    result = CheckResult(source)
    try:
        recipe = parse(load(text, source), source, (folder / Path(source).name).resolve())
    except SchemaError as exc:
        for e in exc.errors:
            result.add("schema", e)
        return result
    if model is None:
        result.recipe = recipe
        return result
    return check_recipe(recipe, model, golden, result)


def check_recipe(
    recipe: Recipe, model: CellModel, golden: bool = True, result: CheckResult | None = None
) -> CheckResult:
    result = result or CheckResult(str(recipe.source))
    result.recipe = recipe
    _mesh(recipe, result)
    layout = model.layout
    collision = model.collision
    if model.collision_for is not None and "mesh" not in result.kinds:
        collision = model.collision_for(recipe)
    joints_for: Any = joints_for_fn(layout, collision)
    retract: Any = retract_for(layout)
    plan = compile_plan(
        recipe,
        _tcp_pose_fn(layout),
        model.px_per_mm_at(recipe.captures[0].standoff_mm),
        joints_for,
        retract,
    )
    joints: dict[int, Any] = {
        s.capture: s.joints for s in plan.steps if isinstance(s, Move) and not s.via
    }
    last: Any = None
    for i, cap in enumerate(recipe.captures):
        q = joints.get(i, last)
        last = q
        reachable = q is not None
        result.captures.append(
            {
                "index": i,
                "yaw_deg": cap.yaw_deg,
                "pitch_deg": cap.pitch_deg,
                "reachable": reachable,
                "joints": None if q is None else [round(v, 4) for v in q],
            }
        )
        if not reachable:  # the cell's dry run leaves this to the engine's moveL, which stops
            result.add(
                "reach",
                f"capture {i} (yaw {cap.yaw_deg:g}, pitch {cap.pitch_deg:g}, standoff "
                f"{cap.standoff_mm:g} mm): no collision-free arm configuration reaches the pose",
            )
    where = golden_mod.directory_in(model.data_dir, recipe)
    taught = golden_mod.load(recipe, where) if golden else None
    context = golden_mod.teach_context(recipe, model.camera_identity)
    problems = dry_run(
        plan,
        model.limits,
        None,
        taught,
        path_check_fn(collision),
        context,
        where,
    )
    for p in problems:
        kind = "path" if p.startswith("move ") else "golden" if "golden" in p else "camera"
        if kind == "golden" and not golden:
            continue
        result.add(kind, p)
    if not golden:
        result.golden = "skipped"
    elif taught is None:
        result.golden = "none"
    else:
        result.golden = "stale" if "golden" in result.kinds else "ok"
    result.cycle_s = _cycle_s(plan, model, retract[1])
    return result


def _mesh(recipe: Recipe, result: CheckResult) -> None:
    from cell.planning.rig import mesh_path

    if recipe.part.mesh.startswith("builtin:"):
        return
    try:
        path = mesh_path(recipe)
    except FileNotFoundError as exc:
        result.add("mesh", f"part.mesh: no such file: {exc}")
        return
    if not path.is_file():
        result.add("mesh", f"part.mesh: {path} is not a file")


def _cycle_s(plan: Any, model: CellModel, home: Any) -> float | None:
    """The cycle as the recipe asks for it: every moveJ (home, captures, home; through each
    via point, the robot stopping there) at the robot's speed, plus each capture's settle,
    exposure and read-out and each pattern switch no move hides, the planner's model of an
    exposure (cell.planning.exposures: SETTLE_S is the recipe's default settle, READOUT_S,
    PATTERN_SWITCH_S); None without a motion model or where a pose has no configuration. The
    compares overlap the moves."""
    from cell.planning.exposures import PATTERN_SWITCH_S, READOUT_S

    if model.move_time_s is None:
        return None
    total, previous = 0.0, home
    moved = switched = False  # since the last Settle: a move, a new pattern
    for step in plan.steps:
        if isinstance(step, Move):
            if step.joints is None:
                return None
            total += model.move_time_s(previous, step.joints, step.speed_rad_s, step.accel_rad_s2)
            previous, moved = step.joints, True
        elif isinstance(step, ShowPattern):
            switched = True
        elif isinstance(step, Settle):
            total += step.seconds + (PATTERN_SWITCH_S if switched and not moved else 0.0)
            moved = switched = False
        elif isinstance(step, Configure):
            total += step.settings.exposure_us * 1e-6 + READOUT_S
    if not any(isinstance(s, Move) and s.capture == RETRACT for s in plan.steps):
        m = plan.recipe.motion
        total += model.move_time_s(previous, home, m.joint_speed_rad_s, m.joint_accel_rad_s2)
    return total
