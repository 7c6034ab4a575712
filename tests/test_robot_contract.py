"""One contract for the robot: the in-process SimRobot and the UrRobot driver against a
``cell twin robot`` process behave the same (units, poses, errors, protective stops)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass

import numpy as np
import pytest
import pytest_asyncio

from cell.clock import ManualClock
from cell.compose import TwinProcess
from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.hal import DeviceError, ProtectiveStop, Robot
from drivers.ur_robot import UrRobot
from sim.robot.inprocess import SimRobot

HOST = "127.0.0.21"
UNLOCK_DELAY_S = 1.0
Q_WORK = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)


@dataclass
class Subject:
    robot: Robot
    wait: Callable[[float], Awaitable[None]]


@pytest_asyncio.fixture(params=["sim", "driver"])
async def subject(request: pytest.FixtureRequest) -> AsyncIterator[Subject]:
    if request.param == "sim":
        clock = ManualClock()
        sim = SimRobot(clock=clock, unlock_delay_s=UNLOCK_DELAY_S)

        async def advance(s: float) -> None:
            clock.advance(s)

        async with sim:
            yield Subject(sim, advance)
        return
    twin = await TwinProcess.start("robot", ("--host", HOST, "--unlock-delay", str(UNLOCK_DELAY_S)))
    try:
        async with UrRobot(HOST, frequency_hz=125.0, timeout_s=10.0) as robot:
            yield Subject(robot, asyncio.sleep)
    finally:
        await twin.stop()


def close(a: object, b: object, tol: float = 1e-3) -> bool:
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), atol=tol))


async def test_robot_contract(subject: Subject) -> None:
    robot = subject.robot
    assert isinstance(robot, Robot)
    tcp = DEFAULT_LAYOUT.tcp_offset

    q = await robot.actual_joints()
    assert isinstance(q, tuple) and len(q) == 6 and all(isinstance(v, float) for v in q)
    pose = await robot.actual_pose()
    assert len(pose) == 6 and close(pose, kin.fk_pose(q, tcp), 1e-6)
    assert (await robot.safety()).ok

    # moveJ: joints arrive, the TCP pose is the kinematics' one (metres, rotation vector)
    await robot.move_joints(Q_WORK, 1.05, 1.4)
    assert close(await robot.actual_joints(), Q_WORK)
    pose = await robot.actual_pose()
    assert close(pose, kin.fk_pose(Q_WORK, tcp))

    # moveL 10 cm down
    target = (pose[0], pose[1], pose[2] - 0.10, *pose[3:])
    await robot.move_pose(target, 0.25, 1.2)
    assert close((await robot.actual_pose())[:3], target[:3])

    # bad arguments are refused before anything moves
    with pytest.raises(ValueError):
        await robot.move_joints((0.0,) * 5)
    with pytest.raises(ValueError):
        await robot.move_joints(Q_WORK, speed_rad_s=0.0)
    with pytest.raises(ValueError):
        await robot.move_pose((0.0, 0.0, float("nan"), 0.0, 0.0, 0.0))

    # a move into the table ends in a protective stop, the arm where it stopped
    start = await robot.actual_pose()
    into_table = (start[0], start[1], -0.10, *start[3:])
    with pytest.raises(ProtectiveStop):
        await robot.move_pose(into_table, 0.25, 1.2)
    safety = await robot.safety()
    assert safety.protective_stopped and not safety.ok and safety.mode == "PROTECTIVE_STOP"
    stopped = await robot.actual_pose()
    assert -0.02 < stopped[2] < start[2] - 0.05  # it moved down, and stopped at the table

    # it persists: moves are refused, an early unlock is refused, nothing resets it
    with pytest.raises(ProtectiveStop):
        await robot.move_joints(Q_WORK)
    with pytest.raises(DeviceError):
        await robot.unlock_protective_stop()
    assert (await robot.safety()).protective_stopped

    await subject.wait(UNLOCK_DELAY_S + 0.2)
    assert (await robot.safety()).protective_stopped
    await robot.unlock_protective_stop()
    assert (await robot.safety()).ok
    await robot.move_joints(Q_WORK)
    assert close(await robot.actual_joints(), Q_WORK)
