"""ur-rtde's public API against ``cell twin robot`` in its own process (the client holds the GIL
while it blocks, so a twin in this process would deadlock). Timing-sensitive: 125 Hz."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT
from sim.robot.collision import CollisionChecker

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")
rtde_io = pytest.importorskip("rtde_io")
dashboard_client = pytest.importorskip("dashboard_client")

WORK = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
OTHER = [0.3, -1.4, 1.4, -1.6, -1.57, 0.2]
TCP = list(DEFAULT_LAYOUT.tcp_offset)


class Twin:
    def __init__(self, host: str) -> None:
        self.host = host
        self.process = subprocess.Popen(
            [sys.executable, "-m", "cell", "twin", "robot", "--host", host, "--unlock-delay", "1"],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.process.stdout is not None
        self.info = json.loads(self.process.stdout.readline())
        assert self.info["twin"] == "robot" and self.info["host"] == host

    def control(self, cmd: str, **args: Any) -> dict[str, Any]:
        host, port = self.info["control"].rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5) as s:
            s.sendall((json.dumps({"cmd": cmd, **args}) + "\n").encode())
            with s.makefile() as f:
                answer = json.loads(f.readline())
        assert answer["ok"], answer
        return dict(answer)

    def stop(self) -> None:
        self.process.terminate()
        code = self.process.wait(10)
        if self.process.stdout is not None:
            self.process.stdout.close()
        assert code == 0


@pytest.fixture(scope="module")
def twin() -> Iterator[Twin]:
    t = Twin("127.0.0.22")
    yield t
    t.stop()


@pytest.fixture(scope="module")
def clients(twin: Twin) -> Iterator[tuple[Any, Any, Any, Any]]:
    c = rtde_control.RTDEControlInterface(twin.host, 125.0)
    r = rtde_receive.RTDEReceiveInterface(twin.host, 125.0)
    io = rtde_io.RTDEIOInterface(twin.host)
    d = dashboard_client.DashboardClient(twin.host)
    d.connect()
    yield c, r, io, d
    c.stopScript()
    for x in (c, r, io, d):
        x.disconnect()


@pytest.fixture(scope="module")
def mujoco_fk() -> CollisionChecker:
    return CollisionChecker()


def settle(r: Any, seconds: float = 0.1) -> None:
    time.sleep(seconds)  # let at least one more RTDE package arrive


def agrees_with_mujoco(r: Any, checker: CollisionChecker, tcp: list[float]) -> None:
    q = r.getActualQ()
    t = checker.tcp_pose_matrix(q) @ np.linalg.inv(kin.pose_to_matrix(DEFAULT_LAYOUT.tcp_offset))
    expected = kin.matrix_to_pose(t @ kin.pose_to_matrix(tcp))
    trans, rot = kin.pose_distance(r.getActualTCPPose(), expected)
    assert trans < 1e-3 and rot < 1e-3


def test_moves_kinematics_io_and_program(clients: Any, mujoco_fk: CollisionChecker) -> None:
    c, r, io, d = clients
    assert c.isProgramRunning() and d.running()
    assert c.moveJ(WORK, 1.05, 1.4)
    settle(r)
    assert np.allclose(r.getActualQ(), WORK, atol=1e-3)
    agrees_with_mujoco(r, mujoco_fk, TCP)

    pose = r.getActualTCPPose()
    down = [pose[0], pose[1] + 0.05, pose[2] - 0.1, *pose[3:]]
    assert c.moveL(down, 0.25, 1.2)
    settle(r)
    trans, rot = kin.pose_distance(r.getActualTCPPose(), down)
    assert trans < 1e-3 and rot < 1e-3
    agrees_with_mujoco(r, mujoco_fk, TCP)

    # asynchronous moveJ with progress, then moveL the same way
    assert c.moveJ(OTHER, 1.05, 1.4, True)
    seen_running = False
    deadline = time.monotonic() + 10
    while c.getAsyncOperationProgress() >= 0 and time.monotonic() < deadline:
        seen_running = True
        time.sleep(0.02)
    assert seen_running and c.getAsyncOperationProgress() < 0
    settle(r)
    assert np.allclose(r.getActualQ(), OTHER, atol=1e-3)
    assert c.moveL(down, 0.25, 1.2, True)
    while c.getAsyncOperationProgressEx().isAsyncOperationRunning():
        time.sleep(0.02)
    settle(r)
    assert kin.pose_distance(r.getActualTCPPose(), down)[0] < 1e-3

    # kinematics on the controller agree with MuJoCo's model
    q = r.getActualQ()
    fk = c.getForwardKinematics(q, TCP)
    assert kin.pose_distance(fk, r.getActualTCPPose())[0] < 1e-6
    ik = c.getInverseKinematics(fk)
    assert len(ik) == 6 and kin.pose_distance(kin.fk_pose(ik, TCP), fk)[0] < 1e-6
    assert np.allclose(c.getTCPOffset(), TCP)

    # setTcp moves the reported TCP, not the arm
    new_tcp = [0.0, 0.0, 0.25, 0.0, 0.0, 0.0]
    assert c.setTcp(new_tcp)
    settle(r)
    agrees_with_mujoco(r, mujoco_fk, new_tcp)
    assert c.setTcp(TCP)

    # digital IO and the speed slider
    assert io.setStandardDigitalOut(2, True) and io.setToolDigitalOut(1, True)
    settle(r)
    assert r.getDigitalOutState(2) and r.getActualDigitalOutputBits() & (1 << 17)
    assert io.setStandardDigitalOut(2, False)
    settle(r)
    assert not r.getDigitalOutState(2)
    assert io.setSpeedSlider(0.5)
    settle(r)
    assert r.getTargetSpeedFraction() == pytest.approx(0.5)
    assert io.setSpeedSlider(1.0)

    # stopJ and stopL end asynchronous moves early
    for stop in (c.stopJ, c.stopL):
        assert c.moveJ(
            WORK if np.allclose(r.getActualQ(), OTHER, atol=1e-2) else OTHER, 1.0, 1.4, True
        )
        time.sleep(0.4)
        stop(2.0)
        settle(r, 0.3)
        assert not np.allclose(r.getActualQ(), WORK, atol=1e-3)
        assert not np.allclose(r.getActualQ(), OTHER, atol=1e-3)
        assert np.allclose(r.getActualQd(), 0.0, atol=1e-6)

    # servoJ and speedJ briefly
    q0 = np.array(r.getActualQ())
    for k in range(25):
        c.servoJ([q0[0] + 0.002 * k, *q0[1:]], 0.5, 0.5, 0.008, 0.1, 300)
        time.sleep(0.008)
    c.servoStop(2.0)
    settle(r, 0.2)
    assert r.getActualQ()[0] > q0[0] + 0.02
    q1 = np.array(r.getActualQ())
    c.speedJ([0, 0, 0, 0, 0, 0.2], 1.0, 0.008)
    time.sleep(0.5)
    c.speedStop(2.0)
    settle(r, 0.3)
    assert r.getActualQ()[5] > q1[5] + 0.02

    # stopScript ends the program; reuploadScript starts it again
    c.stopScript()
    settle(r)
    assert not c.isProgramRunning() and not d.running()
    assert c.reuploadScript()
    deadline = time.monotonic() + 5
    while not c.isProgramRunning() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert c.isProgramRunning()
    assert c.moveJ(WORK)


def test_move_into_table_is_a_protective_stop_until_unlocked(clients: Any) -> None:
    c, r, _, d = clients
    assert c.moveJ(WORK)
    pose = r.getActualTCPPose()
    assert not c.moveL([pose[0], pose[1], -0.1, *pose[3:]], 0.25, 1.2)
    settle(r)
    assert r.isProtectiveStopped() and r.getSafetyMode() == 3
    assert "PROTECTIVE_STOP" in d.safetymode()
    assert r.getActualTCPPose()[2] > -0.01  # stopped at the table, not through it
    with pytest.raises(Exception, match="Cannot unlock"):
        d.unlockProtectiveStop()
    time.sleep(1.5)
    assert r.isProtectiveStopped()  # nothing resets it by itself
    assert not c.moveJ(WORK)
    d.unlockProtectiveStop()
    settle(r)
    assert not r.isProtectiveStopped() and "NORMAL" in d.safetymode()
    assert c.reuploadScript()
    deadline = time.monotonic() + 5
    while not c.isProgramRunning() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert c.moveJ(WORK)


def test_faults_end_in_clear_errors() -> None:
    """Stall, drop and restart as a receiving client sees them: a disconnect within the
    client's 2.5 s data timeout, never a hang; reconnect() works once the controller is back."""
    t = Twin("127.0.0.23")
    try:
        r = rtde_receive.RTDEReceiveInterface(t.host, 125.0)
        d = dashboard_client.DashboardClient(t.host)
        d.connect()
        # injected protective stop: persists until unlocked
        t.control("protective_stop")
        settle(r)
        assert not r.isProtectiveStopped()  # not moving: armed for the next move only
        for cmd, args in (
            ("stall", {"duration_s": 3.5}),
            ("drop", {}),
            ("restart", {"down_s": 1.0}),
        ):
            start = time.monotonic()
            t.control(cmd, **args)
            while r.isConnected() and time.monotonic() - start < 6:
                time.sleep(0.05)
            assert not r.isConnected(), cmd
            time.sleep(1.5)
            assert r.reconnect()
            ts = r.getTimestamp()
            settle(r, 0.3)
            assert r.getTimestamp() > ts, cmd
        with pytest.raises(RuntimeError):
            d.running()  # the dashboard link went with the drop: an exception, not a hang
        r.disconnect()
    finally:
        t.stop()
