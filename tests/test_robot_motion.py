"""Motion timing at the UR5e's limits, safety scans of planned moves, the accelerated clock."""

from __future__ import annotations

import numpy as np
import pytest

from cell.clock import ManualClock
from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.hal import ProtectiveStop
from sim.robot.collision import CollisionChecker
from sim.robot.controller import HOME_Q, UrControllerSim
from sim.robot.inprocess import SimRobot
from sim.robot.motion import MotionError, Planner, Trapezoid, movej_time_s

TCP = DEFAULT_LAYOUT.tcp_offset
WORK = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(CollisionChecker())


def test_trapezoid_and_triangle() -> None:
    t = Trapezoid(1.0, 1.05, 1.4)
    assert t.duration_s == pytest.approx(1.0 / 1.05 + 1.05 / 1.4)
    assert t.dist_at(t.duration_s) == pytest.approx(1.0)
    assert t.speed_at(t.duration_s / 2) == pytest.approx(1.05)
    short = Trapezoid(0.1, 1.05, 1.4)  # never reaches full speed
    assert short.duration_s == pytest.approx(2 * np.sqrt(0.1 / 1.4))
    assert short.time_at(0.05) == pytest.approx(short.duration_s / 2, rel=1e-6)


def test_movej_is_timed_by_the_leading_joint(planner: Planner) -> None:
    m = planner.movej(HOME_Q, WORK, 1.05, 1.4)
    lead = float(np.max(np.abs(np.subtract(WORK, HOME_Q))))
    assert m.stop_s is None
    assert m.duration_s == pytest.approx(Trapezoid(lead, 1.05, 1.4).duration_s)
    assert m.duration_s == pytest.approx(movej_time_s(HOME_Q, WORK))
    assert np.allclose(m.q_at(m.duration_s), WORK)
    mid = m.q_at(m.duration_s / 2)  # a straight line in joint space
    assert np.allclose(mid, (np.asarray(HOME_Q) + np.asarray(WORK)) / 2, atol=1e-6)
    # speeds above the UR5e's 180 deg/s are capped
    assert planner.movej(HOME_Q, WORK, 10.0, 40.0).duration_s >= lead / np.pi


def test_movel_is_straight_and_timed_by_tool_distance(planner: Planner) -> None:
    start = kin.fk_pose(WORK, TCP)
    target = (start[0], start[1] + 0.2, start[2] - 0.1, *start[3:])
    m = planner.movel(WORK, target, 0.25, 1.2, TCP)
    assert m.stop_s is None
    length = float(np.linalg.norm(np.subtract(target[:3], start[:3])))
    assert m.duration_s >= Trapezoid(length, 0.25, 1.2).duration_s - 1e-9
    for f in np.linspace(0, 1, 7):
        p = kin.fk_pose(m.q_at(m.duration_s * f), TCP)
        on_line = np.asarray(start[:3]) + (np.asarray(target[:3]) - start[:3]) * m.s_at(
            m.duration_s * f
        )
        assert np.allclose(p[:3], on_line, atol=1e-3)
    with pytest.raises(MotionError):
        planner.movel(WORK, (2.0, 0.0, 0.5, 0.0, np.pi, 0.0), 0.25, 1.2, TCP)


def test_moves_into_the_table_or_past_limits_stop_early(planner: Planner) -> None:
    start = kin.fk_pose(WORK, TCP)
    m = planner.movel(WORK, (start[0], start[1], -0.1, *start[3:]), 0.25, 1.2, TCP)
    assert m.stop_s is not None and "table" in (m.stop_reason or "")
    assert m.duration_s < m.full_duration_s
    assert not planner.checker.in_collision(m.q_at(m.duration_s))
    beyond = (0.0, -1.57, 1.57, -1.57, -1.57, 7.0)  # wrist 3 past +360 deg
    m = planner.movej(WORK, beyond, 1.05, 1.4)
    assert m.stop_reason == "joint limit"
    assert kin.within_limits(m.q_at(m.duration_s))


async def test_sim_robot_spends_the_planned_time_on_its_clock() -> None:
    clock = ManualClock()
    async with SimRobot(clock=clock) as robot:
        await robot.move_joints(WORK)
        assert clock.now_s() == pytest.approx(movej_time_s(HOME_Q, WORK))
        start = await robot.actual_pose()
        with pytest.raises(ProtectiveStop):
            await robot.move_pose((start[0], start[1], -0.2, *start[3:]))
        assert (await robot.actual_pose())[2] > -0.01  # it stopped where it hit the table


async def test_controller_runs_a_move_in_simulated_time() -> None:
    clock = ManualClock()
    ctl = UrControllerSim(clock=clock, rate_hz=125.0, speed=10.0)  # 80 ms per cycle
    plan = ctl.planner.movej(ctl.q, WORK, 1.05, 1.4)
    await ctl.start()
    try:
        assert await ctl.execute(plan)
        assert np.allclose(ctl.q, WORK)
        assert plan.duration_s <= ctl.sim_time_s < plan.duration_s + 3 * ctl.tick_s
    finally:
        await ctl.close()
