"""Via points in the recipe (issue 16, H2): a capture may list viewpoints the robot passes
through on its way to it (and ``motion.retract_via`` on the way home); the plan moves through
them before the capture, the dry run checks every leg, and the engine runs them on the
simulated robot, where the straight move would end in a protective stop. Old recipes load
unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_recipe_engine import FakeCamera, FakeScreen, Log, golden_for, texture

from cell.clock import ManualClock
from cell.compose import planner_robot
from cell.cycle import PartInfo
from cell.recipe.engine import RecipeEngine
from cell.recipe.plan import RETRACT, Move, compile_plan, path_problems
from cell.recipe.schema import load_recipe
from cell.recipe.yamlnodes import SchemaError
from cell.status import Verdict

ROOT = Path(__file__).resolve().parents[1]
A, B = (-30.0, 10.0), (-70.0, 50.0)  # the emblem v2's colliding move (planner's configurations)


def _recipe(tmp_path: Path, captures: str, motion: str = "") -> Path:
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    text = text.replace("captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n", captures)
    text = text.replace("path: golden/plate-12mm", f"path: {tmp_path / 'golden'}")
    p = tmp_path / "r.yaml"
    p.write_text(text + motion)
    return p


def _captures(via: list[tuple[float, float]]) -> str:
    v = ", ".join(f"{{yaw_deg: {y}, pitch_deg: {p}}}" for y, p in via)
    return (
        "captures:\n"
        f"  - {{yaw_deg: {A[0]}, pitch_deg: {A[1]}, standoff_mm: 300}}\n"
        f"  - {{yaw_deg: {B[0]}, pitch_deg: {B[1]}, standoff_mm: 300"
        + (f", via: [{v}]" if via else "")
        + "}\n"
    )


def test_old_recipes_load_unchanged_with_no_via_points():
    old = [p for p in sorted((ROOT / "recipes").glob("*.yaml")) if "via:" not in p.read_text()]
    assert len(old) >= 3  # the recipes written before via points (emblem-screen v2 has them)
    for path in old:
        r = load_recipe(path)
        assert all(c.via == () for c in r.captures), path
        assert r.motion.retract_via == ()


def test_via_points_parse_and_a_bad_list_is_refused_by_field(tmp_path):
    retract = "motion:\n  retract_via: [{yaw_deg: 0, pitch_deg: 20}]\n"
    r = load_recipe(_recipe(tmp_path, _captures([(10.0, -20.0), (0.0, 30.0)]), retract))
    assert r.captures[0].via == () and r.captures[1].via == ((10.0, -20.0), (0.0, 30.0))
    assert r.motion.retract_via == ((0.0, 20.0),)
    assert r.motion.joint_speed_rad_s == 1.05  # the other motion fields keep their defaults
    bad = _captures([(10.0, -20.0)]).replace("pitch_deg: -20.0}", "pitch_deg: -120, roll: 1}")
    with pytest.raises(SchemaError) as err:
        load_recipe(_recipe(tmp_path, bad))
    text = "\n".join(err.value.errors)
    assert "captures[1].via[0].pitch_deg" in text and "captures[1].via[0].roll" in text
    many = _captures([(0.0, 0.0)] * 5)
    with pytest.raises(SchemaError, match=r"captures\[1\]\.via"):
        load_recipe(_recipe(tmp_path, many))


def _pose_for(yaw, pitch, standoff):
    return (0.0, 0.0, standoff / 1000, 0.0, pitch / 100, yaw / 100)


def test_the_plan_moves_through_each_via_point_before_the_capture_and_checks_each_leg(tmp_path):
    retract = "motion:\n  retract_via: [{yaw_deg: 0, pitch_deg: 20}]\n"
    rec = load_recipe(_recipe(tmp_path, _captures([(10.0, -20.0), (0.0, 30.0)]), retract))

    def joints_for(poses):  # one configuration per pose, its angles the pose's
        return [tuple(float(v) for v in p) for p in poses]

    home = ((0.0,) * 6, (0.0,) * 6)
    plan = compile_plan(rec, _pose_for, 40, joints_for, home)
    moves = [s for s in plan.steps if isinstance(s, Move)]
    assert [(m.capture, m.via) for m in moves] == [(0, 0), (1, 1), (1, 2), (1, 0), (RETRACT, 1),
                                                   (RETRACT, 0)]  # fmt: skip
    assert moves[1].pose == _pose_for(10.0, -20.0, 300) and moves[4].pose == _pose_for(0, 20, 300)
    # the via moves come before the capture's Configure/Settle/Capture, none after them
    kinds = [type(s).__name__ for s in plan.steps]
    assert kinds.index("Capture", kinds.index("Capture") + 1) > plan.steps.index(moves[3])
    # every leg on its own, named by where it goes
    legs = []

    def path(a, b):
        legs.append((a, b))
        return None

    assert path_problems(plan, path) == []
    assert len(legs) == 6  # home, capture 0, via 1, via 2, capture 1, retract via, home
    blocked = moves[2].joints

    def refuse(a, b):
        return "collides" if b == blocked else None

    assert path_problems(plan, refuse) == [
        "move capture 1's via point 1 -> capture 1's via point 2: collides"
    ]


@pytest.fixture(scope="module")
def router():
    _reach, travel = planner_robot(10.0, 80.0, 300.0)  # cell plan's defaults
    return travel


async def _run_on_sim_robot(tmp_path, router, via):
    """The recipe on the in-process robot twin (MuJoCo, protective stop on a collision) with
    the planner's configurations (the reach map's), starting at the first capture's."""
    from cell.geometry.layout import DEFAULT_LAYOUT
    from cell.geometry.viewpoints import capture_pose
    from sim.robot.inprocess import SimRobot

    route = router.route(A, B)
    rec = load_recipe(_recipe(tmp_path, _captures(list(route.via) if via else [])))
    # the configurations the planner timed: the map's at the captures, the route's between
    sequence = [router.joints[A], *(route.joints if via else ()), router.joints[B]]

    def joints_for(poses):
        assert len(poses) == len(sequence)
        return sequence

    def pose_for(yaw, pitch, standoff):
        return capture_pose(yaw, pitch, standoff, layout=DEFAULT_LAYOUT)

    plan = compile_plan(rec, pose_for, 40, joints_for)
    base = texture()
    gold = golden_for(rec, base)
    clock = ManualClock()
    robot = SimRobot(clock=clock, q_start=router.joints[A])
    log = Log()
    targets = []
    move_joints = robot.move_joints

    async def record(q, *args):
        targets.append(tuple(q))
        await move_joints(q, *args)

    robot.move_joints = record  # type: ignore[method-assign]
    async with robot:
        engine = RecipeEngine(
            robot, FakeScreen(log), FakeCamera(log, [base.astype(np.uint8)]), clock
        )
        out = await engine.run(plan, gold, PartInfo(1, 1))
        return out, targets, robot


async def test_a_recipe_with_via_points_runs_on_the_simulated_robot(tmp_path, router):
    route = router.route(A, B)
    assert route.free and route.via
    straight, _, _ = await _run_on_sim_robot(tmp_path, router, via=False)
    assert straight.outcome.protective_stop  # the straight joint path drives into the tool
    assert straight.outcome.verdict is Verdict.INCOMPLETE
    record, targets, robot = await _run_on_sim_robot(tmp_path, router, via=True)
    assert record.outcome.verdict is Verdict.OK, record.outcome.reason
    assert not record.outcome.protective_stop
    assert targets == [router.joints[A], *route.joints, router.joints[B]]
    # the robot stopped at each via point: its simulated motion is the sum of the legs
    assert robot.motion_time_s == pytest.approx(route.seconds, rel=1e-6)
