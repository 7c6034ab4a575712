"""Twins as separate processes for HIL tests: ``cell twin NAME ...`` started with the project's
own entry point, its first stdout line (one JSON object with its addresses) read with a timeout,
and the process stopped (SIGTERM, then SIGKILL) on teardown.

Use :func:`start_twin` / :class:`TwinProcess` directly (e.g. to kill and restart a twin on the
same port) or the ``twin_factory`` fixture, which stops every twin it started::

    from twins import twin_factory_fixture  # noqa: F401  (provides the twin_factory fixture)

    def test_x(twin_factory):
        plc = twin_factory("plc", "--port", "0")
        host, port = plc.host_port()

The twin's stderr goes to a file in the test's tmp dir; :meth:`TwinProcess.stderr_text` reads it
(a failing start includes it in the error).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest


def _cell_command() -> list[str]:
    script = Path(sys.executable).with_name("cell")
    return [str(script)] if script.exists() else [sys.executable, "-m", "cell"]


@dataclass
class TwinProcess:
    name: str
    args: tuple[str, ...]
    process: subprocess.Popen[bytes]
    info: dict[str, Any]
    stderr_path: Path
    _stderr_file: Any = field(repr=False, default=None)

    @property
    def address(self) -> str:
        return str(self.info["address"])

    @property
    def control(self) -> str:
        return str(self.info["control"])

    def host_port(self, key: str = "address") -> tuple[str, int]:
        host, port = str(self.info[key]).rsplit(":", 1)
        return host, int(port)

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM and wait (SIGKILL after ``timeout_s``); returns the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)
        self._close_files()
        return int(self.process.returncode)

    def kill(self) -> int:
        """SIGKILL: the twin dies without closing anything, like a PLC losing power."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(10.0)
        self._close_files()
        return int(self.process.returncode)

    def stderr_text(self) -> str:
        try:
            return self.stderr_path.read_text(errors="replace")
        except OSError:
            return ""

    def _close_files(self) -> None:
        if self.process.stdout is not None:
            self.process.stdout.close()
        if self._stderr_file is not None:
            self._stderr_file.close()
            self._stderr_file = None


def _read_first_line(process: subprocess.Popen[bytes], timeout_s: float) -> bytes:
    assert process.stdout is not None
    fd = process.stdout.fileno()
    deadline = time.monotonic() + timeout_s
    data = b""
    while b"\n" not in data:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no first line within {timeout_s} s (got {data!r})")
        ready, _, _ = select.select([fd], [], [], min(left, 0.5))
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                raise RuntimeError(f"twin exited before its first line (got {data!r})")
            data += chunk
    return data.split(b"\n", 1)[0]


def start_twin(
    name: str, *args: str, timeout_s: float = 30.0, log_dir: str | Path | None = None
) -> TwinProcess:
    """Start ``cell twin NAME ARGS...`` and return once it has printed its addresses."""
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="twin-"))
    stderr_path = log_dir / f"{name}-{time.monotonic_ns()}.stderr"
    stderr_file = stderr_path.open("wb")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen(
        [*_cell_command(), "twin", name, *args],
        stdout=subprocess.PIPE,
        stderr=stderr_file,
        stdin=subprocess.DEVNULL,
        env=env,
    )
    twin = TwinProcess(name, tuple(args), process, {}, stderr_path, stderr_file)
    try:
        line = _read_first_line(process, timeout_s)
        info = json.loads(line)
        if not isinstance(info, dict):
            raise ValueError(f"first line is not a JSON object: {line!r}")
    except (TimeoutError, RuntimeError, ValueError) as exc:
        twin.kill()
        raise RuntimeError(
            f"twin {name!r} did not start: {exc}\n--- stderr ---\n{twin.stderr_text()}"
        ) from exc
    twin.info = info
    return twin


@pytest.fixture(name="twin_factory")
def twin_factory_fixture(tmp_path: Path) -> Iterator[Callable[..., TwinProcess]]:
    """``twin_factory(name, *args, timeout_s=30)`` starts a twin; all are stopped at teardown."""
    started: list[TwinProcess] = []

    def factory(name: str, *args: str, timeout_s: float = 30.0) -> TwinProcess:
        twin = start_twin(name, *args, timeout_s=timeout_s, log_dir=tmp_path)
        started.append(twin)
        return twin

    yield factory
    for twin in reversed(started):
        twin.stop()
