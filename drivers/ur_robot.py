"""A Universal Robots arm through ur-rtde, implementing :class:`cell.hal.Robot`.

The ur-rtde interfaces (RTDEControlInterface, RTDEReceiveInterface, DashboardClient, unmodified)
live in a worker process of their own (:mod:`drivers.ur_rtde_worker`), driven over a pipe
(:mod:`drivers.ur_rtde_link`). Every call has a deadline and waits on the event loop, never in a
thread blocked inside ur-rtde. When a call misses its deadline or the link breaks (an RTDE stall, a
dropped connection, a controller restart, the control script stopped from the dashboard), the
driver kills the worker and reports the fault as a :class:`cell.hal.DeviceTimeout`,
:class:`cell.hal.DeviceDisconnected` or :class:`cell.hal.DeviceError`; the next call starts a
fresh worker with fresh interfaces (which upload the control script again). Why a process and not
``reconnect()`` or fresh interfaces in this process: docs/reliability.md, "ur-rtde recovery".

A link found broken before anything was commanded (a drop while idle) is replaced and the call
retried once, so a fault between cycles costs no part. A fault during a move always ends that move
with an error, never a retry.

Protective stops are surfaced as :class:`cell.hal.ProtectiveStop`, before a move (a move is never
attempted while stopped) and when a move ends in one; they are never unlocked here except by
:meth:`UrRobot.unlock_protective_stop`, the operator's action, which then restarts the control
script (a protective stop ends the running program on the controller).

Deadlines: ``timeout_s`` for reads, stop and unlock (plus 5 s for the script to start after an
unlock); ``move_timeout_s`` for a move to finish (then it is stopped), with at most ``timeout_s``
without a sign of life from the worker; ``connect_timeout_s`` for fresh interfaces, which a call
that must make them spends on top of its own; ``stale_s`` without RTDE data is a stall.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Sequence
from typing import Any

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
from drivers import ur_rtde_worker as w
from drivers.ur_rtde_link import WorkerFailed, WorkerGone, WorkerLate, WorkerLink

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
UNLOCK_SCRIPT_S = 5.0

# worker error -> (hal error, whether the worker is dropped: its interfaces are not trusted)
_ERRORS: dict[str, tuple[type[DeviceError], bool]] = {
    w.PROTECTIVE_STOP: (ProtectiveStop, False),
    w.EMERGENCY_STOP: (EmergencyStop, False),
    w.REFUSED: (DeviceError, False),
    w.TIMEOUT: (DeviceTimeout, False),
    w.STOPPED: (DeviceError, False),
    w.LINK_DOWN: (DeviceDisconnected, True),
    w.DISCONNECTED: (DeviceDisconnected, True),
    w.STALLED: (DeviceTimeout, True),
    w.SCRIPT_NOT_RUNNING: (DeviceError, True),
    w.FAILED: (DeviceError, True),
}
FRESH = "; the RTDE worker was killed, the next call makes fresh interfaces"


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
        connect_timeout_s: float = 20.0,
        stale_s: float = 2.0,
        poll_s: float = 0.008,
        name: str = "robot",
    ) -> None:
        for what, value in (
            ("frequency_hz", frequency_hz),
            ("timeout_s", timeout_s),
            ("move_timeout_s", move_timeout_s),
            ("connect_timeout_s", connect_timeout_s),
            ("stale_s", stale_s),
            ("poll_s", poll_s),
        ):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"robot {name} at {host}: {what} must be a number > 0, got {value!r}"
                )
        self.host = host
        self.frequency_hz = float(frequency_hz)
        self.timeout_s = float(timeout_s)
        self.move_timeout_s = float(move_timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.stale_s = float(stale_s)
        self.poll_s = float(poll_s)
        self.name = name
        self.fresh_links = 0  # workers started after the first: recoveries, for tests and logs
        self.last_drop: str | None = None  # why the last worker was killed
        self._wanted = False  # connect() called and close() not yet
        self._link: WorkerLink | None = None
        self._dying: list[WorkerLink] = []
        self._making: tuple[asyncio.AbstractEventLoop, asyncio.Lock] | None = None

    # ------------------------------------------------------------------------- lifecycle

    @property
    def worker_pid(self) -> int | None:
        """The worker process's id (None when there is none): for diagnostics and tests."""
        return None if self._link is None or self._link.gone else self._link.pid

    async def connect(self) -> None:
        self._wanted = True
        await self._usable_link()

    async def close(self) -> None:
        self._wanted = False
        link, self._link = self._link, None
        if link is not None and link.usable():
            # closing must not fail: the worker is killed below either way
            with contextlib.suppress(WorkerLate, WorkerGone, WorkerFailed):
                await link.call("close", deadline_s=self.timeout_s)
            if await link.reap(1.0) is None:
                link.kill("closed")
        if link is not None:
            link.kill("closed")
            self._dying.append(link)
        await self._reap()

    async def _reap(self) -> None:
        dying, self._dying = self._dying, []
        for link in dying:
            await link.reap()

    def _drop(self, why: str) -> None:
        link, self._link = self._link, None
        if link is not None:
            link.kill(why)
            self._dying.append(link)
            self.last_drop = why

    async def _usable_link(self) -> WorkerLink:
        if not self._wanted:
            raise DeviceDisconnected(self.name, "not connected (call connect() first)")
        loop = asyncio.get_running_loop()
        if self._making is None or self._making[0] is not loop:
            self._making = (loop, asyncio.Lock())
        async with self._making[1]:  # concurrent callers share one fresh worker
            if self._link is not None and self._link.usable():
                return self._link
            if self._link is not None:
                self._drop(self._link.gone or "made in another event loop")
            await self._reap()  # the old worker's sockets are closed before new ones open
            link = WorkerLink(self.host, self.frequency_hz)
            try:
                link.start()
            except OSError as exc:
                raise DeviceDisconnected(self.name, f"cannot start the RTDE worker: {exc}") from exc
            try:
                await link.call(
                    "open", {"stale_s": self.stale_s}, deadline_s=self.connect_timeout_s
                )
            except (WorkerLate, WorkerGone, WorkerFailed) as exc:
                link.kill(str(exc))
                self._dying.append(link)
                kind = DeviceTimeout if isinstance(exc, WorkerLate) else DeviceDisconnected
                raise kind(self.name, f"cannot connect to {self.host}: {exc}") from exc
            except asyncio.CancelledError:  # the caller gave up (e.g. its own wait_for)
                link.kill("cancelled while connecting")
                self._dying.append(link)
                raise
            if self.last_drop is not None:
                self.fresh_links += 1
            self._link = link
            return link

    async def _request(
        self,
        op: str,
        args: dict[str, Any] | None = None,
        *,
        deadline_s: float,
        silence_s: float | None = None,
        what: str | None = None,
    ) -> Any:
        what = what or op
        for attempt in (1, 2):
            link = await self._usable_link()
            try:
                return await link.call(op, args, deadline_s=deadline_s, silence_s=silence_s)
            except WorkerFailed as exc:
                kind, drop = _ERRORS.get(exc.code, (DeviceError, True))
                if drop:
                    self._drop(f"{what}: {exc}")
                if exc.code == w.LINK_DOWN and attempt == 1:
                    continue  # nothing was commanded: once more, on fresh interfaces
                raise kind(self.name, f"{exc}{FRESH if drop else ''}") from exc
            except WorkerLate as exc:
                self._drop(f"{what}: {exc}")
                raise DeviceTimeout(self.name, f"{what}: {exc}{FRESH}") from exc
            except WorkerGone as exc:
                self._drop(f"{what}: {exc}")
                raise DeviceDisconnected(self.name, f"{what}: {exc}{FRESH}") from exc
        raise AssertionError("unreachable")

    # --------------------------------------------------------------------------- queries

    async def _state(self) -> dict[str, Any]:
        state = await self._request("state", {"stale_s": self.stale_s}, deadline_s=self.timeout_s)
        return dict(state)

    async def safety(self) -> RobotSafety:
        s = await self._state()
        mode = int(s["safety_mode"])
        return RobotSafety(
            protective_stopped=bool(s["protective_stopped"]),
            emergency_stopped=bool(s["emergency_stopped"]),
            mode=SAFETY_MODES.get(mode, str(mode)),
        )

    async def actual_joints(self) -> Joints:
        q = (await self._state())["q"]
        return tuple(float(v) for v in q)  # type: ignore[return-value]

    async def actual_pose(self) -> Pose:
        p = (await self._state())["pose"]
        return tuple(float(v) for v in p)  # type: ignore[return-value]

    # ---------------------------------------------------------------------------- motion

    async def _move(self, kind: str, target: list[float], speed: float, accel: float) -> None:
        what = "moveJ" if kind == "J" else "moveL"
        args = {
            "kind": kind,
            "target": target,
            "speed": speed,
            "accel": accel,
            "timeout_s": self.move_timeout_s,
            "stale_s": self.stale_s,
            "poll_s": self.poll_s,
        }
        try:
            await self._request(
                "move",
                args,
                deadline_s=self.move_timeout_s + self.timeout_s,
                silence_s=self.timeout_s,
                what=what,
            )
        except asyncio.CancelledError:
            # the caller gave up (a cycle aborted): the arm must not go on to the target
            link = self._link
            if link is not None and link.usable():
                try:
                    link.send("stop")
                except (WorkerLate, WorkerGone):
                    self._drop(f"{what} cancelled; the stop could not be sent")
            raise

    async def move_joints(
        self, q_rad: Sequence[float], speed_rad_s: float = 1.05, accel_rad_s2: float = 1.4
    ) -> None:
        q = _check_vector("q_rad", q_rad)
        v = _check_range("speed_rad_s", speed_rad_s, MAX_JOINT_SPEED)
        a = _check_range("accel_rad_s2", accel_rad_s2, MAX_JOINT_ACCEL)
        await self._move("J", q, v, a)

    async def move_pose(self, pose: Pose, speed_m_s: float = 0.25, accel_m_s2: float = 1.2) -> None:
        p = _check_vector("pose", pose)
        v = _check_range("speed_m_s", speed_m_s, MAX_TOOL_SPEED)
        a = _check_range("accel_m_s2", accel_m_s2, MAX_TOOL_ACCEL)
        await self._move("L", p, v, a)

    async def stop(self) -> None:
        await self._request("stop", deadline_s=self.timeout_s)

    async def unlock_protective_stop(self) -> None:
        await self._request(
            "unlock",
            {"script_s": UNLOCK_SCRIPT_S},
            deadline_s=self.timeout_s + UNLOCK_SCRIPT_S,
            what="unlock",
        )
