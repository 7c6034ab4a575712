"""A Universal Robots arm through ur-rtde, implementing :class:`cell.hal.Robot`.

ur-rtde's calls block (and hold Python's GIL while they wait), so every call runs in a worker
thread with ``asyncio.to_thread`` and moves are started asynchronously and then watched from the
event loop: the loop stays responsive during a move, and a move that neither finishes nor fails
within ``move_timeout_s`` is stopped and reported as a timeout instead of hanging.

Protective stops are surfaced as :class:`cell.hal.ProtectiveStop`, before a move (a move is never
attempted while stopped) and when a move ends in one; they are never unlocked here except by
:meth:`UrRobot.unlock_protective_stop`, the operator's action, which then re-uploads the control
script (a protective stop ends the running program on the controller).

A lost link raises :class:`cell.hal.DeviceDisconnected`; the next call tries to reconnect once.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from cell.hal import (
    DeviceBase,
    DeviceDisconnected,
    DeviceError,
    DeviceTimeout,
    EmergencyStop,
    Joints,
    Pose,
    ProtectiveStop,
    RobotSafety,
)

T = TypeVar("T")

SAFETY_MODES = {
    1: "NORMAL",
    2: "REDUCED",
    3: "PROTECTIVE_STOP",
    4: "RECOVERY",
    5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP",
    7: "ROBOT_EMERGENCY_STOP",
    8: "VIOLATION",
    9: "FAULT",
}
# ur-rtde's own argument limits (it throws outside them)
MAX_JOINT_SPEED = 3.14
MAX_JOINT_ACCEL = 40.0
MAX_TOOL_SPEED = 3.0
MAX_TOOL_ACCEL = 150.0


def _check_vector(name: str, values: Sequence[float]) -> list[float]:
    v = [float(x) for x in values]
    if len(v) != 6 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be 6 finite numbers, got {values!r}")
    return v


def _check_range(name: str, value: float, hi: float) -> float:
    if not (0 < value <= hi):
        raise ValueError(f"{name} must be in (0, {hi}], got {value}")
    return float(value)


class UrRobot(DeviceBase):
    """A UR robot at ``host`` (controller ports 29999, 30003, 30004)."""

    def __init__(
        self,
        host: str,
        *,
        frequency_hz: float = 125.0,
        timeout_s: float = 10.0,
        move_timeout_s: float = 120.0,
        poll_s: float = 0.008,
        name: str = "robot",
    ) -> None:
        self.host = host
        self.frequency_hz = frequency_hz
        self.timeout_s = timeout_s
        self.move_timeout_s = move_timeout_s
        self.poll_s = poll_s
        self.name = name
        self._control: Any = None
        self._receive: Any = None
        self._dashboard: Any = None
        self._lock = asyncio.Lock()

    # ------------------------------------------------------------------------- lifecycle

    async def connect(self) -> None:
        if self._control is not None:
            return
        try:
            await self._call(self._open, timeout_s=self.timeout_s + 65.0)
        except DeviceError:
            raise
        except Exception as exc:
            raise DeviceDisconnected(self.name, f"cannot connect to {self.host}: {exc}") from exc

    def _open(self) -> None:
        import dashboard_client
        import rtde_control
        import rtde_receive

        dash = dashboard_client.DashboardClient(self.host)
        dash.connect()
        receive = rtde_receive.RTDEReceiveInterface(self.host, self.frequency_hz)
        control = rtde_control.RTDEControlInterface(self.host, self.frequency_hz)
        self._dashboard, self._receive, self._control = dash, receive, control

    async def close(self) -> None:
        control, receive, dash = self._control, self._receive, self._dashboard
        self._control = self._receive = self._dashboard = None

        def shut() -> None:
            for obj in (control, receive, dash):
                if obj is not None:
                    with contextlib.suppress(Exception):  # closing must not fail
                        obj.disconnect()

        if control or receive or dash:
            await asyncio.to_thread(shut)

    async def _call(self, fn: Callable[..., T], *args: Any, timeout_s: float | None = None) -> T:
        try:
            return await asyncio.wait_for(
                asyncio.to_thread(fn, *args), timeout_s if timeout_s is not None else self.timeout_s
            )
        except TimeoutError as exc:
            raise DeviceTimeout(self.name, f"{getattr(fn, '__name__', fn)} timed out") from exc

    def _require(self) -> tuple[Any, Any, Any]:
        if self._control is None:
            raise DeviceDisconnected(self.name, "not connected (call connect() first)")
        return self._control, self._receive, self._dashboard

    async def _ensure_link(self) -> tuple[Any, Any, Any]:
        control, receive, dash = self._require()
        ok = await self._call(lambda: bool(receive.isConnected() and control.isConnected()))
        if ok:
            return control, receive, dash

        def again() -> bool:
            try:
                receive.reconnect()
                control.reconnect()
                dash.disconnect()
                dash.connect()
                return bool(receive.isConnected() and control.isConnected())
            except Exception:
                return False

        if not await self._call(again, timeout_s=self.timeout_s + 10.0):
            raise DeviceDisconnected(self.name, f"link to {self.host} lost; reconnect failed")
        return control, receive, dash

    # --------------------------------------------------------------------------- queries

    async def safety(self) -> RobotSafety:
        _, receive, _ = self._require()

        def read() -> RobotSafety:
            mode = int(receive.getSafetyMode())
            return RobotSafety(
                protective_stopped=bool(receive.isProtectiveStopped()),
                emergency_stopped=bool(receive.isEmergencyStopped()),
                mode=SAFETY_MODES.get(mode, str(mode)),
            )

        return await self._call(read)

    async def actual_joints(self) -> Joints:
        _, receive, _ = await self._ensure_link()
        q = await self._call(receive.getActualQ)
        return tuple(float(v) for v in q)  # type: ignore[return-value]

    async def actual_pose(self) -> Pose:
        _, receive, _ = await self._ensure_link()
        p = await self._call(receive.getActualTCPPose)
        return tuple(float(v) for v in p)  # type: ignore[return-value]

    # ---------------------------------------------------------------------------- motion

    async def _refuse_if_stopped(self) -> None:
        s = await self.safety()
        if s.protective_stopped:
            raise ProtectiveStop(self.name, "protective stop active; an operator must unlock it")
        if s.emergency_stopped:
            raise EmergencyStop(self.name, "emergency stop active")

    async def _move(self, start: Callable[[], bool], what: str) -> None:
        async with self._lock:
            control, receive, _ = await self._ensure_link()
            await self._refuse_if_stopped()
            before = await self._call(lambda: control.getAsyncOperationProgressEx().operationId())
            if not await self._call(start):
                await self._failed(what)
            loop = asyncio.get_running_loop()
            deadline = loop.time() + self.move_timeout_s

            def poll() -> tuple[bool, int, bool, bool]:
                st = control.getAsyncOperationProgressEx()
                return (
                    bool(st.isAsyncOperationRunning()),
                    int(st.operationId()),
                    bool(receive.isProtectiveStopped()),
                    bool(control.isProgramRunning()),
                )

            while True:
                running, op_id, pstop, program = await self._call(poll)
                if pstop:
                    raise ProtectiveStop(self.name, f"{what} ended in a protective stop")
                if not running and op_id != before:
                    return
                if not program:
                    await self._failed(what)
                if loop.time() > deadline:
                    await self._call(control.stopJ, 2.0)
                    raise DeviceTimeout(
                        self.name, f"{what} did not finish in {self.move_timeout_s} s"
                    )
                await asyncio.sleep(self.poll_s)

    async def _failed(self, what: str) -> None:
        s = await self.safety()
        if s.protective_stopped:
            raise ProtectiveStop(self.name, f"{what} ended in a protective stop")
        control, _, _ = self._require()
        running = await self._call(control.isProgramRunning)
        if not running:
            raise DeviceError(self.name, f"{what} refused: the control script is not running")
        raise DeviceError(self.name, f"{what} refused by the controller")

    async def move_joints(
        self, q_rad: Sequence[float], speed_rad_s: float = 1.05, accel_rad_s2: float = 1.4
    ) -> None:
        q = _check_vector("q_rad", q_rad)
        v = _check_range("speed_rad_s", speed_rad_s, MAX_JOINT_SPEED)
        a = _check_range("accel_rad_s2", accel_rad_s2, MAX_JOINT_ACCEL)
        control, _, _ = self._require()
        await self._move(lambda: bool(control.moveJ(q, v, a, True)), "moveJ")

    async def move_pose(self, pose: Pose, speed_m_s: float = 0.25, accel_m_s2: float = 1.2) -> None:
        p = _check_vector("pose", pose)
        v = _check_range("speed_m_s", speed_m_s, MAX_TOOL_SPEED)
        a = _check_range("accel_m_s2", accel_m_s2, MAX_TOOL_ACCEL)
        control, _, _ = self._require()
        await self._move(lambda: bool(control.moveL(p, v, a, True)), "moveL")

    async def stop(self) -> None:
        control, _, _ = await self._ensure_link()
        await self._call(control.stopJ, 2.0)

    async def unlock_protective_stop(self) -> None:
        control, _, dash = self._require()
        try:
            await self._call(dash.unlockProtectiveStop)
        except DeviceError:
            raise
        except Exception as exc:
            raise DeviceError(self.name, f"unlock refused: {exc}") from exc
        # the stop ended the control program on the controller: start it again
        if not await self._call(control.reuploadScript):
            raise DeviceError(self.name, "unlocked, but the control script did not restart")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 5.0
        while not await self._call(control.isProgramRunning):
            if loop.time() > deadline:
                raise DeviceError(self.name, "unlocked, but the control script is not running")
            await asyncio.sleep(0.02)
