"""The driver's side of the ur-rtde worker process (:mod:`drivers.ur_rtde_worker`): start it,
send requests, wait for their replies with deadlines, kill it.

Every wait has a deadline and runs on the event loop (the reply pipe is watched with
``loop.add_reader``), so no thread of this process ever blocks inside ur-rtde: a stuck call costs
its deadline and the worker, never the controller. Replies carry the request's id, so a reply that
comes after its caller gave up is dropped, and several coroutines may wait at once (a state read
while a move runs).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import weakref
from dataclasses import dataclass, field
from typing import Any


class WorkerGone(Exception):
    """The worker process ended (it crashed, was killed, or closed its pipe)."""


class WorkerLate(Exception):
    """No reply (or, during a move, no sign of life) before the deadline."""


class WorkerFailed(Exception):
    """The worker answered with an error: ``code`` (see :mod:`drivers.ur_rtde_worker`)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass
class _Pending:
    future: asyncio.Future[dict[str, Any]]
    heard_s: float = field(default_factory=time.monotonic)


class WorkerLink:
    """One worker process. Use from one event loop (the one that started it)."""

    def __init__(self, host: str, frequency_hz: float) -> None:
        self.host = host
        self.frequency_hz = frequency_hz
        self.process: subprocess.Popen[bytes] | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self._to_worker = self._from_worker = -1
        self._buf = b""
        self._pending: dict[int, _Pending] = {}
        self._next_id = 0
        self.gone: str | None = None  # why it ended, once it has
        self._exit_task: asyncio.Task[None] | None = None

    # ------------------------------------------------------------------------- process

    def start(self) -> None:
        """Start the process (quick: fork and exec; its interfaces are made by ``open``)."""
        self.loop = asyncio.get_running_loop()
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        try:
            self.process = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "drivers.ur_rtde_worker",
                    self.host,
                    repr(float(self.frequency_hz)),
                    str(req_r),
                    str(rep_w),
                    str(os.getpid()),
                ],
                pass_fds=(req_r, rep_w),
                stdin=subprocess.DEVNULL,
                stdout=2,  # ur-rtde prints to stdout: keep it off the cell's own output
                cwd=_project_root(),
                start_new_session=True,  # a Ctrl-C meant for the cell is the driver's to handle
            )
        except BaseException:
            for fd in (req_r, req_w, rep_r, rep_w):
                os.close(fd)
            raise
        os.close(req_r)
        os.close(rep_w)
        # a link dropped without close() (a test's loop ending, the interpreter exiting) takes
        # its worker with it
        weakref.finalize(self, _kill_quietly, self.process)
        self._to_worker, self._from_worker = req_w, rep_r
        os.set_blocking(req_w, False)
        os.set_blocking(rep_r, False)
        self.loop.add_reader(rep_r, self._readable)

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def usable(self) -> bool:
        return (
            self.gone is None
            and self._exit_task is None
            and self.loop is asyncio.get_running_loop()
        )

    def kill(self, why: str = "killed") -> None:
        """SIGKILL the worker (no cleanup inside ur-rtde can hang or crash) and fail every
        waiting call with :class:`WorkerGone`. Safe to call twice."""
        if self.process is not None and self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
        self._ended(why)

    async def reap(self, timeout_s: float = 2.0) -> int | None:
        """Wait (bounded) until the killed process is gone: its sockets are closed then."""
        if self.process is None:
            return None
        task = self._exit_task
        if task is not None and task is not asyncio.current_task() and not task.done():
            await task  # it reaps, then tells the callers how the worker ended
        end = time.monotonic() + timeout_s
        # a child's exit is no event this loop can wait on without a child watcher: poll it
        while self.process.poll() is None and time.monotonic() < end:  # noqa: ASYNC110
            await asyncio.sleep(0.01)
        return self.process.returncode

    async def _ended_when_reaped(self) -> None:
        code = await self.reap(1.0)
        self._ended(_exit_text(code))

    def _ended(self, why: str) -> None:
        if self.gone is None:
            self.gone = why
        if self._from_worker >= 0:
            if self.loop is not None and not self.loop.is_closed():
                self.loop.remove_reader(self._from_worker)
            os.close(self._from_worker)
            self._from_worker = -1
        if self._to_worker >= 0:
            os.close(self._to_worker)
            self._to_worker = -1
        for p in self._pending.values():
            if not p.future.done():
                p.future.set_exception(WorkerGone(self.gone))
        self._pending.clear()

    # -------------------------------------------------------------------------- wire

    def _readable(self) -> None:
        try:
            chunk = os.read(self._from_worker, 65536)
        except BlockingIOError:
            return
        except OSError as exc:
            chunk, why = b"", f"reply pipe failed: {exc}"
        else:
            why = ""
        if not chunk:
            if why or self.loop is None:
                self._ended(why or _exit_text(None))
                return
            # the pipe closes as the process dies, a moment before its exit status can be read:
            # the callers learn how it ended (a signal says it crashed)
            assert self.loop is not None
            self.loop.remove_reader(self._from_worker)
            self._exit_task = self.loop.create_task(self._ended_when_reaped())
            return
        self._buf += chunk
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            try:
                msg = json.loads(line)
                p = self._pending.get(int(msg["id"]))
            except (ValueError, KeyError, TypeError):
                self.kill(f"worker sent a line that is not a reply: {line[:80]!r}")
                return
            if p is None:
                continue  # its caller gave up: dropped
            p.heard_s = time.monotonic()
            if "beat" not in msg and not p.future.done():
                p.future.set_result(msg)

    def send(self, op: str, args: dict[str, Any] | None = None) -> int:
        """Send a request without waiting for its reply; returns its id."""
        if self.gone is not None:
            raise WorkerGone(self.gone)
        self._next_id += 1
        rid = self._next_id
        data = (json.dumps({"id": rid, "op": op, "args": args or {}}) + "\n").encode()
        try:
            written = os.write(self._to_worker, data)
        except BlockingIOError:
            written = 0
        except OSError as exc:
            self.kill(f"request pipe failed: {exc}")
            raise WorkerGone(self.gone or "") from exc
        if written != len(data):  # a full pipe: the worker stopped reading
            self.kill("the worker stopped reading its requests")
            raise WorkerLate("the RTDE worker stopped reading its requests")
        return rid

    async def call(
        self,
        op: str,
        args: dict[str, Any] | None = None,
        *,
        deadline_s: float,
        silence_s: float | None = None,
    ) -> Any:
        """Send ``op`` and wait for its reply: at most ``deadline_s`` in all, and (when given) at
        most ``silence_s`` without any line about it (the worker beats during moves). Raises
        :class:`WorkerLate`, :class:`WorkerGone` or :class:`WorkerFailed`."""
        assert self.loop is not None
        rid = self.send(op, args)
        p = _Pending(self.loop.create_future())
        self._pending[rid] = p
        end = time.monotonic() + deadline_s
        try:
            while True:
                now = time.monotonic()
                wait = end - now
                if silence_s is not None:
                    wait = min(wait, p.heard_s + silence_s - now)
                if wait <= 0:
                    quiet = silence_s is not None and end - now > 0
                    raise WorkerLate(
                        f"no sign of life from the RTDE worker for {silence_s} s"
                        if quiet
                        else f"no answer from the RTDE worker in {deadline_s} s"
                    )
                done, _ = await asyncio.wait({p.future}, timeout=wait)
                if done:
                    break
        finally:
            self._pending.pop(rid, None)
        msg = p.future.result()
        if "error" in msg:
            raise WorkerFailed(str(msg["error"]), str(msg.get("message", msg["error"])))
        return msg.get("ok")


def _kill_quietly(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        with contextlib.suppress(OSError):
            os.killpg(process.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(1.0)


def _exit_text(code: int | None) -> str:
    if code is None:
        return "the worker closed its reply pipe"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"the worker died of {signal.Signals(-code).name}"
        return f"the worker died of signal {-code}"
    return f"the worker exited with status {code}"


def _project_root() -> str:
    """Where ``drivers`` is importable from (the worker runs ``-m drivers.ur_rtde_worker``)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
