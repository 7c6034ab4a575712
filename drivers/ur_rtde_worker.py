"""The ur-rtde interfaces in a process of their own: ``python -m drivers.ur_rtde_worker HOST
FREQUENCY REQUEST_FD REPLY_FD`` (started by :class:`drivers.ur_rtde_link.WorkerLink`).

Why a process: ur-rtde's control interface reconnects from inside its own receive thread (it
replaces the thread object and the robot state while running on it), so after a stall or a drop
its calls block behind that loop, and disconnecting it from another thread while the loop runs
crashed the process (docs/reliability.md, "ur-rtde recovery"). Here nothing outside this process
ever touches the objects: when a call misses its deadline or the link breaks, the driver kills
this process (the OS closes its sockets, so the controller frees the RTDE input registers) and
starts a fresh one. A crash inside ur-rtde kills only this process.

Protocol: one JSON object a line each way on the two pipes (ur-rtde writes to stdout itself, so
stdout is not the channel). A request ``{"id", "op", "args"}`` gets one reply ``{"id", "ok": V}``
or ``{"id", "error": CODE, "message"}``; during a move the worker also sends
``{"id", "beat": PROGRESS}`` lines so that the driver can tell a busy worker from a stuck one, and
it answers ``state`` and ``stop`` requests in between. Nothing here retries or reconnects: a broken
link is reported and the driver decides.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import math
import os
import select
import signal
import sys
import time
from typing import Any

# error codes (the driver maps them to cell.hal errors; see drivers.ur_robot)
LINK_DOWN = "link_down"  # found broken before anything was commanded: safe to retry fresh
DISCONNECTED = "disconnected"  # broke while a command was in flight
STALLED = "stalled"  # connected, but no RTDE data for stale_s
PROTECTIVE_STOP = "protective_stop"
EMERGENCY_STOP = "emergency_stop"
SCRIPT_NOT_RUNNING = "script_not_running"
REFUSED = "refused"
TIMEOUT = "timeout"
STOPPED = "stopped"
FAILED = "failed"  # ur-rtde raised

BEAT_S = 0.2
# where a finished move must be: a UR repeats to 0.03 mm; the twin lands on the target exactly
ARRIVED_RAD = 2e-3
ARRIVED_M = 2e-3
REGISTERS_IN_USE = "already in use"  # ur-rtde's message when the controller still has our inputs


class Fail(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class Channel:
    """Line-framed JSON over two pipe file descriptors."""

    def __init__(self, read_fd: int, write_fd: int) -> None:
        self._rfd, self._wfd = read_fd, write_fd
        self._buf = b""
        self.closed = False

    def ready(self, timeout_s: float) -> bool:
        """A whole request line is waiting (or the driver went away), within ``timeout_s``."""
        if b"\n" in self._buf or self.closed:
            return True
        r, _, _ = select.select([self._rfd], [], [], max(0.0, timeout_s))
        if r:
            chunk = os.read(self._rfd, 65536)
            if not chunk:
                self.closed = True
            self._buf += chunk
        return b"\n" in self._buf or self.closed

    def receive(self) -> dict[str, Any] | None:
        while b"\n" not in self._buf:
            if self.closed:
                return None
            self.ready(1.0)
        line, self._buf = self._buf.split(b"\n", 1)
        msg = json.loads(line)
        return msg if isinstance(msg, dict) else {"id": None, "op": "?"}

    def send(self, msg: dict[str, Any]) -> None:
        data = (json.dumps(msg) + "\n").encode()
        while data:
            data = data[os.write(self._wfd, data) :]


def _vector(values: Any) -> list[float]:
    v = [float(x) for x in values]
    if len(v) != 6 or not all(math.isfinite(x) for x in v):
        raise Fail(REFUSED, f"expected 6 finite numbers, got {values!r}")
    return v


def _matrix(r: list[float]) -> list[list[float]]:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    angle = math.sqrt(sum(v * v for v in r))
    if angle < 1e-12:
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    x, y, z = (v / angle for v in r)
    c, s, t = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]


def _rotation_between(r1: list[float], r2: list[float]) -> float:
    """The angle [rad] between two orientations given as rotation vectors."""
    a, b = _matrix(r1), _matrix(r2)
    trace = sum(a[k][i] * b[k][i] for i in range(3) for k in range(3))  # trace(A^T B)
    return math.acos(max(-1.0, min(1.0, (trace - 1) / 2)))


class Worker:
    def __init__(self, host: str, frequency_hz: float, channel: Channel) -> None:
        self.host = host
        self.frequency_hz = frequency_hz
        self.channel = channel
        self.dash: Any = None
        self.receive: Any = None
        self.control: Any = None
        self._ts = -1.0

    # ----------------------------------------------------------------------- interfaces

    def open(self, stale_s: float) -> dict[str, Any]:
        import dashboard_client
        import rtde_receive

        self.dash = dashboard_client.DashboardClient(self.host)
        self.dash.connect()
        self.receive = rtde_receive.RTDEReceiveInterface(self.host, self.frequency_hz)
        # in a protective or emergency stop the controller cannot start the control script:
        # it is made when the robot can run it (the unlock, or the first move after it)
        if not (self.receive.isProtectiveStopped() or self.receive.isEmergencyStopped()):
            self._make_control()
        return {"control": self.control is not None}

    def _make_control(self) -> Any:
        import rtde_control

        end = time.monotonic() + 3.0
        while True:
            try:
                self.control = rtde_control.RTDEControlInterface(self.host, self.frequency_hz)
                return self.control
            except RuntimeError as exc:
                # a killed predecessor's inputs are freed when the controller sees its socket
                # close; that can trail this process's start by a moment
                if REGISTERS_IN_USE not in str(exc) or time.monotonic() > end:
                    raise
                time.sleep(0.1)

    def _linked(self) -> None:
        """Raise LINK_DOWN unless every interface this worker made is connected."""
        if self.receive is None:
            raise Fail(LINK_DOWN, "not open")
        if not self.receive.isConnected():
            raise Fail(LINK_DOWN, "RTDE receive link lost")
        if self.control is not None and not self.control.isConnected():
            raise Fail(LINK_DOWN, "RTDE control link lost")

    def _fresh(self, stale_s: float) -> float:
        """Wait for an RTDE package newer than the one there when asked (one frame period at
        most, normally), so what is read was sent after the request; STALLED if none comes in
        ``stale_s``. Nothing is commanded here, so a broken link is LINK_DOWN (the driver may
        retry on fresh interfaces)."""
        end = time.monotonic() + stale_s
        first = None
        while True:
            if not self.receive.isConnected():
                raise Fail(LINK_DOWN, "RTDE receive link lost")
            ts = float(self.receive.getTimestamp())
            if first is None:
                first = ts
            elif ts != first:
                self._ts = ts
                return ts
            if time.monotonic() > end:
                raise Fail(STALLED, f"no RTDE data from {self.host} for {stale_s} s")
            time.sleep(0.001)

    # --------------------------------------------------------------------------- requests

    def state(self, stale_s: float) -> dict[str, Any]:
        self._linked()
        self._fresh(stale_s)
        r = self.receive
        return {
            "q": [float(v) for v in r.getActualQ()],
            "pose": [float(v) for v in r.getActualTCPPose()],
            "safety_mode": int(r.getSafetyMode()),
            "protective_stopped": bool(r.isProtectiveStopped()),
            "emergency_stopped": bool(r.isEmergencyStopped()),
            "program_running": bool(self.control is not None and self.control.isProgramRunning()),
        }

    def _refuse_if_stopped(self, what: str) -> None:
        if self.receive.isProtectiveStopped():
            raise Fail(
                PROTECTIVE_STOP, f"{what}: protective stop active; an operator must unlock it"
            )
        if self.receive.isEmergencyStopped():
            raise Fail(EMERGENCY_STOP, f"{what}: emergency stop active")

    def _ended(self, what: str) -> Fail:
        """Why a command was refused or a move ended early. The control and receive interfaces
        have a connection each: the control one may see the program end a package before the
        receive one sees the protective stop that ended it, so one newer package is awaited."""
        with contextlib.suppress(Fail):
            self._fresh(0.5)
        if self.receive.isProtectiveStopped():
            return Fail(PROTECTIVE_STOP, f"{what} ended in a protective stop")
        if self.receive.isEmergencyStopped():
            return Fail(EMERGENCY_STOP, f"{what} ended in an emergency stop")
        if not (self.receive.isConnected() and self.control.isConnected()):
            return Fail(DISCONNECTED, f"{what}: the RTDE link broke during it")
        if not self.control.isProgramRunning():
            return Fail(
                SCRIPT_NOT_RUNNING,
                f"{what}: the control script stopped on the controller "
                "(a program stop from the dashboard or the pendant?)",
            )
        return Fail(REFUSED, f"{what} refused by the controller")

    def move(self, rid: Any, a: dict[str, Any]) -> bool:
        kind, what = a["kind"], "moveJ" if a["kind"] == "J" else "moveL"
        target = _vector(a["target"])
        speed, accel = float(a["speed"]), float(a["accel"])
        stale_s, timeout_s, poll_s = float(a["stale_s"]), float(a["timeout_s"]), float(a["poll_s"])
        self._linked()
        self._fresh(stale_s)
        self._refuse_if_stopped(what)
        control = self.control if self.control is not None else self._make_control()
        if not control.isProgramRunning():
            # stopped while idle (dashboard, pendant): reported, never restarted silently;
            # the driver's next call makes fresh interfaces, which upload the script again
            raise self._ended(what)
        before = int(control.getAsyncOperationProgressEx().operationId())
        start = control.moveJ if kind == "J" else control.moveL
        if not start(target, speed, accel, True):
            raise self._ended(what)
        now = time.monotonic()
        deadline, beat, heard = now + timeout_s, now + BEAT_S, now
        while True:
            st = control.getAsyncOperationProgressEx()
            if self.receive.isProtectiveStopped() or self.receive.isEmergencyStopped():
                raise self._ended(what)
            if not st.isAsyncOperationRunning() and int(st.operationId()) != before:
                return self._arrived(what, kind, target, stale_s)
            if not (control.isProgramRunning() and control.isConnected()):
                raise self._ended(what)
            if not self.receive.isConnected():
                raise Fail(DISCONNECTED, f"{what}: the RTDE link broke during it")
            ts = float(self.receive.getTimestamp())
            now = time.monotonic()
            if ts != self._ts:
                self._ts, heard = ts, now
            elif now - heard > stale_s:
                raise Fail(STALLED, f"{what}: no RTDE data from {self.host} for {stale_s} s")
            if now > deadline:
                control.stopJ(2.0)
                raise Fail(TIMEOUT, f"{what} did not finish in {timeout_s} s (stopped)")
            if now > beat:
                beat = now + BEAT_S
                self.channel.send({"id": rid, "beat": int(st.progress())})
            if self.channel.ready(poll_s) and self._between(rid, stale_s):
                control.stopJ(2.0)
                raise Fail(STOPPED, f"{what} stopped on request")

    def _arrived(self, what: str, kind: str, target: list[float], stale_s: float) -> bool:
        """A move is done only where the arm is at its target. ur-rtde's control interface
        reconnects by itself after a drop and starts a new robot state, whose idle progress
        register reads like the end of the move: seen once in 20 drops before this check."""
        try:
            self._fresh(stale_s)
        except Fail as exc:  # commanded already: never LINK_DOWN (that would be retried)
            code = DISCONNECTED if exc.code == LINK_DOWN else exc.code
            raise Fail(code, f"{what}: {exc}") from exc
        if kind == "J":
            q = [float(v) for v in self.receive.getActualQ()]
            off = max(abs(a - b) for a, b in zip(q, target, strict=True))
            if off <= ARRIVED_RAD:
                return True
            where = f"{off:.4f} rad"
        else:
            pose = [float(v) for v in self.receive.getActualTCPPose()]
            dist = math.dist(pose[:3], target[:3])
            turn = _rotation_between(pose[3:], target[3:])
            if dist <= ARRIVED_M and turn <= ARRIVED_RAD:
                return True
            where = f"{dist * 1000:.1f} mm, {turn:.4f} rad"
        why = self._ended(what)
        if why.code != REFUSED:
            raise why
        raise Fail(FAILED, f"{what} reported done {where} from its target")

    def _between(self, rid: Any, stale_s: float) -> bool:
        """Answer a request that came during a move; True when it asks to stop the move."""
        msg = self.channel.receive()
        if msg is None:  # the driver went away: stop the arm and end
            return True
        op, mid = msg.get("op"), msg.get("id")
        if op == "stop":
            self.channel.send({"id": mid, "ok": True})
            return True
        if op == "state":
            self._answer(
                mid, lambda: self.state(float(msg.get("args", {}).get("stale_s", stale_s)))
            )
        else:
            self.channel.send({"id": mid, "error": REFUSED, "message": f"{op}: a move is running"})
        return False

    def stop(self) -> bool:
        self._linked()
        if self.control is not None:
            self.control.stopJ(2.0)
        return True

    def unlock(self, a: dict[str, Any]) -> bool:
        self._linked()
        try:
            self.dash.unlockProtectiveStop()
        except RuntimeError as exc:
            raise Fail(REFUSED, f"unlock refused: {exc}") from exc
        # the stop ended the control program on the controller: start it again
        if self.control is None:
            self._make_control()
        elif not self.control.reuploadScript():
            raise Fail(SCRIPT_NOT_RUNNING, "unlocked, but the control script did not restart")
        end = time.monotonic() + float(a.get("script_s", 5.0))
        while not self.control.isProgramRunning():
            if time.monotonic() > end:
                raise Fail(SCRIPT_NOT_RUNNING, "unlocked, but the control script is not running")
            time.sleep(0.02)
        return True

    def close(self) -> bool:
        for obj in (self.control, self.receive, self.dash):
            if obj is not None:
                with contextlib.suppress(Exception):
                    obj.disconnect()
        return True

    # ------------------------------------------------------------------------------ loop

    def _answer(self, rid: Any, fn: Any) -> None:
        try:
            self.channel.send({"id": rid, "ok": fn()})
        except Fail as exc:
            self.channel.send({"id": rid, "error": exc.code, "message": str(exc)})
        except Exception as exc:  # ur-rtde raised: the driver drops this worker
            self.channel.send(
                {"id": rid, "error": FAILED, "message": f"{type(exc).__name__}: {exc}"}
            )

    def _run(self, rid: Any, op: Any, args: dict[str, Any]) -> Any:
        stale_s = float(args.get("stale_s", 2.0))
        if op == "open":
            return self.open(stale_s)
        if op == "state":
            return self.state(stale_s)
        if op == "move":
            return self.move(rid, args)
        if op == "stop":
            return self.stop()
        if op == "unlock":
            return self.unlock(args)
        if op == "close":
            return self.close()
        raise Fail(REFUSED, f"unknown op {op!r}")

    def serve(self) -> None:
        while (msg := self.channel.receive()) is not None:
            rid, op, args = msg.get("id"), msg.get("op"), msg.get("args") or {}
            self._answer(rid, functools.partial(self._run, rid, op, args))
            if op == "close":
                return


def _die_with_parent(parent: int) -> None:
    """SIGKILL this process when the driver's process dies, even inside a blocking ur-rtde call
    (Linux; elsewhere the closed request pipe ends the loop)."""
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)


def main(argv: list[str]) -> int:
    host, frequency, read_fd, write_fd, parent = argv
    _die_with_parent(int(parent))
    Worker(host, float(frequency), Channel(int(read_fd), int(write_fd))).serve()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
