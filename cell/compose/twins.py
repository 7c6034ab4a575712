"""Twins started as their own processes (``python -m cell twin NAME ...``), and the table of
twins that ``cell twin`` serves. The twin modules load only when a twin starts."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import logging
import os
import signal
import sys
from dataclasses import dataclass
from typing import Any

from cell.config import ConfigError

log = logging.getLogger(__name__)

# ``cell twin NAME``: modules exposing ``add_arguments(parser)`` and ``run(args) -> int``.
TWINS: dict[str, tuple[str, str]] = {}
TWINS["screen"] = ("sim.screen.standalone", "pattern screen firmware on a pty and socket://")
TWINS["plc"] = ("sim.plc.standalone", "line PLC (conveyor, gate, handshake) on Modbus TCP")
TWINS["robot"] = ("sim.robot.standalone", "UR5e controller emulator (ur-rtde ports) on MuJoCo")
TWINS["camera"] = ("sim.camera.stream_standalone", "camera twin: network camera, MJPEG over HTTP")


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> Any:
    """A ``preexec_fn``: the twin gets SIGTERM when the controller dies, however it dies (a
    SIGKILLed controller ran no ``finally``, and its twins kept the robot's ports and the PLC's
    line running). Linux only; elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None, use_errno=True)  # loaded here: the child only makes the call

    def bind() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent_pid:  # the controller died before the call
            os._exit(1)

    return bind


@dataclass
class TwinProcess:
    """A twin started as ``python -m cell twin NAME ...``; ``info`` is its first JSON line."""

    name: str
    process: asyncio.subprocess.Process
    info: dict[str, Any]

    @classmethod
    async def start(
        cls, name: str, args: tuple[str, ...] = (), timeout_s: float = 60.0
    ) -> TwinProcess:
        if name not in TWINS:
            raise ConfigError(f"no twin named {name!r}; known: {sorted(TWINS)}")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "cell",
            "twin",
            name,
            *args,
            stdout=asyncio.subprocess.PIPE,
            stderr=None,
            env=env,
            preexec_fn=_die_with_parent(os.getpid()),
        )
        assert process.stdout is not None
        try:
            line = await asyncio.wait_for(process.stdout.readline(), timeout_s)
            info = json.loads(line)
        except (TimeoutError, ValueError) as exc:
            process.kill()
            await process.wait()
            raise RuntimeError(f"twin {name!r} did not print its address: {exc!r}") from exc
        log.info("twin %s started (pid %d): %s", name, process.pid, info)
        return cls(name, process, info)

    async def stop(self, timeout_s: float = 10.0) -> int:
        if self.process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(self.process.wait(), timeout_s)
            except TimeoutError:
                self.process.kill()
                await self.process.wait()
        return self.process.returncode or 0
