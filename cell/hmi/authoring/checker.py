"""The check the authoring pages run on every edit: ``cell recipe check``'s own code
(:mod:`cell.recipe.check`), in a ``cell recipe serve-check`` process beside the HMI that keeps
the cell's model (the robot's collision model) loaded. A process of its own because the HMI
never loads the composition root, and so that a check (inverse kinematics, collisions, the
coverage by the planner's rule) never holds up the cell's event loop. The schema alone is read
here first, so a field error is shown without waiting for the robot."""

from __future__ import annotations

import asyncio
import contextlib
import json
from pathlib import Path
from typing import Any

from cell.hmi.authoring.jobs import cell_command

START_TIMEOUT_S = 120.0
CHECK_TIMEOUT_S = 120.0


class CheckerError(RuntimeError):
    pass


class Checker:
    def __init__(self, cwd: Path, data_dir: Path, config: str | None) -> None:
        self.cwd, self.data_dir, self.config = cwd, data_dir, config
        self._proc: asyncio.subprocess.Process | None = None
        self._lock = asyncio.Lock()
        self.cell_name = ""

    async def _ensure(self) -> asyncio.subprocess.Process:
        if self._proc is not None and self._proc.returncode is None:
            return self._proc
        args = ["recipe", "serve-check", "--data", str(self.data_dir)]
        if self.config:
            args += ["--config", self.config]
        self._proc = await asyncio.create_subprocess_exec(
            *cell_command(*args),
            cwd=self.cwd,
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.DEVNULL,
            limit=1 << 22,
        )
        assert self._proc.stdout is not None
        try:
            first = await asyncio.wait_for(self._proc.stdout.readline(), START_TIMEOUT_S)
            hello = json.loads(first or b"{}")
        except (TimeoutError, ValueError) as exc:
            await self.close()
            raise CheckerError(f"the recipe checker did not start: {exc!r}") from exc
        if "ready" not in hello:
            await self.close()
            raise CheckerError(f"the recipe checker refused: {hello.get('fatal', hello)}")
        self.cell_name = str(hello["ready"])
        return self._proc

    async def check(self, request: dict[str, Any]) -> dict[str, Any]:
        async with self._lock:
            proc = await self._ensure()
            assert proc.stdin is not None and proc.stdout is not None
            proc.stdin.write(json.dumps(request).encode() + b"\n")
            try:
                await proc.stdin.drain()
                line = await asyncio.wait_for(proc.stdout.readline(), CHECK_TIMEOUT_S)
            except (TimeoutError, ConnectionError) as exc:
                await self.close()
                raise CheckerError(f"the recipe checker did not answer: {exc!r}") from exc
            if not line:
                await self.close()
                raise CheckerError("the recipe checker stopped")
            answer = json.loads(line)
            if "error" in answer:
                raise CheckerError(str(answer["error"]))
            return dict(answer)

    async def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        with contextlib.suppress(Exception):
            if proc.stdin is not None:
                proc.stdin.close()
        try:
            await asyncio.wait_for(proc.wait(), 5.0)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            await proc.wait()
