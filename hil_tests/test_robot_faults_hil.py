"""The ur-rtde driver (drivers.ur_robot.UrRobot, its worker process) against ``cell twin robot``
with faults through the twin's fault port, its dashboard and the worker itself: every faulted
call ends with the right error (never a hang), and the driver moves again once the cause is gone.
The scenarios are the bench's (``python -m drivers.ur_rtde_bench``), each run once here."""

from __future__ import annotations

import asyncio
import os
import signal
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import numpy as np
import pytest
import pytest_asyncio

from cell.hal import DeviceDisconnected, DeviceTimeout, ProtectiveStop
from drivers.ur_robot import UrRobot
from drivers.ur_rtde_bench import (
    FAR,
    FAULTS,
    SLOW,
    UNLOCK_DELAY_S,
    WORK,
    TwinRig,
    make_robot,
    run_fault,
)

pytest.importorskip("rtde_control")
HOST = "127.0.0.44"


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TwinRig]:
    r = TwinRig(HOST, Path(tmp_path_factory.mktemp("robot-twin")))
    yield r
    r.stop()


@pytest_asyncio.fixture
async def robot(rig: TwinRig) -> AsyncIterator[UrRobot]:
    async with make_robot(HOST) as r:
        yield r


@pytest.mark.parametrize("fault", list(FAULTS))
async def test_fault_mid_move_ends_in_its_error_and_the_driver_moves_again(
    robot: UrRobot, rig: TwinRig, fault: str
) -> None:
    run = await run_fault(robot, rig, fault)
    assert not run.hung, f"{fault}: the move did not end"
    assert run.right, f"{fault}: {type(run.error).__name__}: {run.error}"
    assert run.moved_after, f"{fault}: no move after the cause was gone"
    assert run.crashes == 0, robot.last_drop
    if fault == "protective_stop":
        assert robot.fresh_links == 0  # the link was never in doubt: the same interfaces
    else:
        assert robot.fresh_links >= 1  # moved again on fresh interfaces


async def test_a_drop_while_idle_costs_no_call(robot: UrRobot, rig: TwinRig) -> None:
    await robot.move_joints(WORK)
    before = robot.worker_pid
    await asyncio.to_thread(rig.control, "drop")
    await asyncio.sleep(0.3)
    await robot.move_joints(FAR, 1.05, 1.4)  # nothing was commanded on the broken link: retried
    assert robot.worker_pid != before and robot.fresh_links == 1
    assert np.allclose(await robot.actual_joints(), FAR, atol=1e-3)


async def test_a_stall_while_idle_is_a_timeout_then_reads_work(
    robot: UrRobot, rig: TwinRig
) -> None:
    await robot.actual_pose()
    await asyncio.to_thread(rig.control, "stall")
    try:
        await asyncio.sleep(0.1)
        with pytest.raises(DeviceTimeout, match="no RTDE data"):
            await robot.actual_pose()
    finally:
        await asyncio.to_thread(rig.control, "resume")
    assert len(await robot.actual_pose()) == 6
    assert robot.fresh_links == 1


async def test_restart_refuses_connections_until_the_ports_are_back(
    robot: UrRobot, rig: TwinRig
) -> None:
    await asyncio.to_thread(rig.control, "restart", down_s=2.0)
    await asyncio.sleep(0.2)
    with pytest.raises(DeviceDisconnected):
        await robot.safety()  # the link is gone, and fresh interfaces cannot connect yet
    for _ in range(40):
        try:
            assert (await robot.safety()).ok
            break
        except DeviceDisconnected:
            await asyncio.sleep(0.2)
    await robot.move_joints(WORK)


async def test_reads_answer_while_a_move_runs(robot: UrRobot) -> None:
    await robot.move_joints(WORK)
    move = asyncio.create_task(robot.move_joints(FAR, SLOW, 1.0))
    poses = []
    while not move.done():
        poses.append((await robot.actual_joints())[0])
        await asyncio.sleep(0.1)
    await move
    assert len(poses) >= 5 and poses == sorted(poses) and poses[-1] > poses[0]


async def test_a_cancelled_move_stops_the_arm(robot: UrRobot, rig: TwinRig) -> None:
    await robot.move_joints(WORK)
    move = asyncio.create_task(robot.move_joints(FAR, SLOW, 1.0))
    await asyncio.sleep(0.6)
    move.cancel()
    with pytest.raises(asyncio.CancelledError):
        await move
    await asyncio.sleep(0.8)
    a = (await asyncio.to_thread(rig.control, "state"))["q_rad"]
    await asyncio.sleep(0.2)
    b = (await asyncio.to_thread(rig.control, "state"))["q_rad"]
    assert a == b and 0.0 < a[0] < FAR[0] - 0.2  # stopped on the way, not gone on to FAR
    await robot.move_joints(WORK)  # and the same worker takes the next move


async def test_fresh_interfaces_during_a_protective_stop(robot: UrRobot, rig: TwinRig) -> None:
    """A worker made while the robot is protectively stopped reads the stop, refuses moves,
    and starts the control script on the operator's unlock."""
    await robot.move_joints(WORK)
    await asyncio.to_thread(rig.control, "protective_stop")
    with pytest.raises(ProtectiveStop):
        await robot.move_joints(FAR, SLOW, 1.0)
    pid = robot.worker_pid
    assert pid is not None
    os.kill(pid, signal.SIGKILL)  # lost for any reason while stopped
    await asyncio.sleep(0.2)
    assert (await robot.safety()).protective_stopped  # fresh interfaces, no control script
    assert robot.worker_pid != pid
    with pytest.raises(ProtectiveStop):
        await robot.move_joints(WORK)
    await asyncio.sleep(UNLOCK_DELAY_S + 0.2)
    await robot.unlock_protective_stop()
    await robot.move_joints(WORK)
    assert np.allclose(await robot.actual_joints(), WORK, atol=1e-3)
