"""The ur-rtde driver's worker process without a robot: deadlines, a stuck or crashed worker,
replies after their caller gave up, a robot that is not there. (With the twin:
tests/test_robot_contract.py and hil_tests/test_robot_faults_hil.py.)"""

from __future__ import annotations

import asyncio
import os
import signal
from collections.abc import AsyncIterator

import pytest
import pytest_asyncio

from cell.hal import DeviceDisconnected, DeviceTimeout
from drivers import ur_rtde_worker as w
from drivers.ur_robot import UrRobot
from drivers.ur_rtde_link import WorkerFailed, WorkerGone, WorkerLate, WorkerLink

NOBODY = "127.0.0.47"  # no twin listens here

pytest.importorskip("rtde_control")


async def _link() -> WorkerLink:
    link = WorkerLink(NOBODY, 125.0)
    link.start()
    return link


async def test_a_request_the_worker_does_not_know_is_refused() -> None:
    link = await _link()
    try:
        with pytest.raises(WorkerFailed) as info:
            await link.call("frobnicate", deadline_s=10.0)
        assert info.value.code == w.REFUSED and "frobnicate" in str(info.value)
        with pytest.raises(WorkerFailed) as info:  # nothing opened: no link to read from
            await link.call("state", deadline_s=10.0)
        assert info.value.code == w.LINK_DOWN
    finally:
        link.kill()
        assert await link.reap() == -signal.SIGKILL


async def test_a_stuck_worker_misses_its_deadline_and_a_late_reply_is_dropped() -> None:
    link = await _link()
    try:
        assert link.pid is not None
        os.kill(link.pid, signal.SIGSTOP)  # as if blocked inside ur-rtde
        with pytest.raises(WorkerLate, match="no answer"):
            await link.call("first", deadline_s=0.3)
        os.kill(link.pid, signal.SIGCONT)  # its reply to the abandoned call comes now
        with pytest.raises(WorkerFailed, match="'second'"):  # not the first call's reply
            await link.call("second", deadline_s=10.0)
    finally:
        link.kill()
        await link.reap()


async def test_a_crashed_worker_fails_its_callers_with_the_signal() -> None:
    link = await _link()
    assert link.pid is not None
    os.kill(link.pid, signal.SIGSTOP)
    call = asyncio.create_task(link.call("frobnicate", deadline_s=10.0))
    await asyncio.sleep(0.1)
    os.kill(link.pid, signal.SIGSEGV)
    os.kill(link.pid, signal.SIGCONT)
    with pytest.raises(WorkerGone, match="SIGSEGV"):
        await call
    assert not link.usable()
    with pytest.raises(WorkerGone):
        link.send("state")


async def test_no_robot_is_a_clear_disconnect_and_leaves_no_worker() -> None:
    robot = UrRobot(NOBODY, connect_timeout_s=15.0)
    with pytest.raises(DeviceDisconnected, match="not connected"):
        await robot.actual_pose()  # before connect()
    with pytest.raises(DeviceDisconnected, match=f"cannot connect to {NOBODY}"):
        await robot.connect()
    assert robot.worker_pid is None
    with pytest.raises(DeviceDisconnected, match=f"cannot connect to {NOBODY}"):
        await robot.safety()  # every call tries fresh interfaces once, with its deadline
    await robot.close()
    await robot.close()  # twice is fine
    with pytest.raises(DeviceDisconnected, match="not connected"):
        await robot.safety()


def test_the_arrival_check_measures_orientation_as_an_angle() -> None:
    import math

    assert w._rotation_between([0.0, 0.0, 0.1], [0.0, 0.0, 0.3]) == pytest.approx(0.2)
    assert w._rotation_between([math.pi, 0.0, 0.0], [-math.pi, 0.0, 0.0]) < 1e-6  # same turn
    assert w._rotation_between([0.1, 0.2, 0.3], [0.1, 0.2, 0.3]) < 1e-6
    assert w._rotation_between([0.0, 0.0, 0.0], [0.0, 1e-9, 0.0]) < 1e-6


def test_the_composition_passes_the_deadlines_and_refuses_bad_ones() -> None:
    from cell.compose import devices
    from cell.config import ConfigError, DeviceConfig

    dev = DeviceConfig("robot", "ur_rtde", {"host": NOBODY, "timeout_s": 3, "stale_s": 1.5})
    robot = devices.robot(dev, None)
    assert isinstance(robot, UrRobot)
    assert (robot.host, robot.timeout_s, robot.stale_s) == (NOBODY, 3.0, 1.5)
    assert robot.move_timeout_s == 120.0 and robot.connect_timeout_s == 20.0  # defaults
    for bad in (0.0, -1.0, float("nan"), float("inf"), "soon"):
        with pytest.raises(ConfigError, match=r"devices\.robot: .*stale_s"):
            devices.robot(DeviceConfig("robot", "ur_rtde", {"host": NOBODY, "stale_s": bad}), None)


SILENT = "127.0.0.48"  # a controller that accepts connections and never answers


@pytest_asyncio.fixture
async def silent_controller() -> AsyncIterator[str]:
    held: list[asyncio.StreamWriter] = []

    async def hold(_: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        held.append(writer)

    servers = [await asyncio.start_server(hold, SILENT, port) for port in (29999, 30003, 30004)]
    yield SILENT
    for writer in held:
        writer.close()
    for server in servers:
        server.close()
        await server.wait_closed()


async def test_connecting_to_a_silent_controller_has_a_deadline(silent_controller: str) -> None:
    robot = UrRobot(silent_controller, connect_timeout_s=1.0)
    with pytest.raises(DeviceTimeout, match=r"cannot connect .* no answer from the RTDE worker"):
        await robot.connect()
    dying = list(robot._dying)
    await robot.close()
    assert len(dying) == 1 and dying[0].process is not None
    assert dying[0].process.poll() == -signal.SIGKILL  # killed, not left connecting


async def test_a_caller_giving_up_while_fresh_interfaces_are_made_leaves_no_worker(
    silent_controller: str,
) -> None:
    robot = UrRobot(silent_controller, connect_timeout_s=30.0)
    robot._wanted = True  # as after a connect() whose link has since been dropped
    with pytest.raises(TimeoutError):
        await asyncio.wait_for(robot.safety(), 0.5)  # the controller's own wait_for, say
    dying = list(robot._dying)
    assert len(dying) == 1 and dying[0].gone == "cancelled while connecting"
    await robot.close()
    assert dying[0].process is not None and dying[0].process.poll() == -signal.SIGKILL
