"""Teach on the running cell (``cell run --hmi``): the authoring pages' teach goes through the
controller that runs the cell, not through a second cell with twins of its own (a second robot
twin would take the running one's ports; a real cell has only its own devices).

:func:`cell.compose.teach.teach` is the one teach path (``cell teach`` uses it on a cell it
builds). It attaches a controller running the teach inspector, runs it, resets it and shuts it
down at the end. Here it is handed :class:`_RunningCell`, the running cell as that path sees a
cell: attaching sets the running controller's inspector (through :class:`SwitchInspector`, which
``cell run`` builds the cell with) to the teach inspector; run waits until the teach shuts it
down; reset resets (and starts) the running controller; shutdown gives the cell its own
inspector back and stops it. The cell stays STOPPED after a teach, as after any operator stop.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from cell.compose.build import Cell
from cell.cycle import Inspector, Outcome, PartInfo
from cell.packml import Command, State
from cell.recipe.schema import load_recipe
from cell.status import CellStatus

log = logging.getLogger(__name__)

START_WAIT_S = 30.0  # RESET to IDLE on a busy host; START then
WATCH_S = 0.2  # how often a teach looks whether the running cell aborted
Progress = Callable[[int, int], None]  # parts taught, parts asked for


class SwitchInspector:
    """The controller's inspector, switchable between the cell's own (``base``) and a teach's.
    Attribute reads (``problems``, ``recipes``, ...) go to the one in use."""

    def __init__(self, base: Inspector) -> None:
        self.base = base
        self.target: Inspector = base

    async def inspect(self, part: PartInfo) -> Outcome:
        return await self.target.inspect(part)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.target, name)


class LiveTeachError(RuntimeError):
    pass


class _Controller:
    """The running controller as the teach path drives its own."""

    def __init__(self, real: Any, switch: SwitchInspector) -> None:
        self._real = real
        self._switch = switch
        self._done = asyncio.Event()
        self._starting: asyncio.Task[None] | None = None

    async def run(self) -> None:
        """Until the teach shuts it down; ends in LiveTeachError, naming the cell's alarms,
        where the running cell aborts meanwhile (the teach then fails at once, not when its
        part's deadline of minutes has passed)."""
        try:
            while not self._done.is_set():
                if self._real.packml.state in (State.ABORTING, State.ABORTED):
                    raise LiveTeachError(
                        f"the cell aborted during the teach{_because(self._real.status)}"
                    )
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._done.wait(), WATCH_S)
        finally:
            if self._starting is not None:
                self._starting.cancel()
                await asyncio.gather(self._starting, return_exceptions=True)

    def request(self, command: Command, why: str = "teach") -> None:
        self._real.request(command, why)
        if command is Command.RESET and self._starting is None:
            self._starting = asyncio.ensure_future(self._start(why))

    async def _start(self, why: str) -> None:
        """START once the reset reached IDLE (``cell run`` without --start does not start by
        itself; one with it has by then, and START in EXECUTE is ignored)."""
        loop = asyncio.get_running_loop()
        until = loop.time() + START_WAIT_S
        while loop.time() < until and self._real.packml.state is not State.IDLE:
            if self._real.packml.state is State.EXECUTE:
                return
            await asyncio.sleep(0.05)
        self._real.request(Command.START, why)

    def shutdown(self) -> None:
        self._switch.target = self._switch.base
        self._real.request(Command.STOP, "teach ended")
        self._done.set()


class _RunningCell:
    """The running cell as :func:`cell.compose.teach.teach` sees a cell."""

    def __init__(self, cell: Cell, switch: SwitchInspector) -> None:
        assert cell.controller is not None
        self._cell = cell
        self._switch = switch
        self.controller = _Controller(cell.controller, switch)
        self.status = cell.controller.status

    def attach(self, inspector: Inspector, auto_start: bool = False, **settings: Any) -> None:
        # the running controller keeps its own settings (its cycle timeout among them)
        self._switch.target = inspector

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cell, name)


class LiveTeach:
    """``await teach(path, parts, progress)``: teach the recipe in ``path`` on the running cell
    while it is IDLE or STOPPED (``may()`` says why not otherwise); returns what ``cell teach``
    prints."""

    def __init__(self, cell: Cell, switch: SwitchInspector) -> None:
        self.cell = cell
        self.switch = switch
        self._lock = asyncio.Lock()

    async def __call__(self, path: Path, parts: int, progress: Progress) -> dict[str, Any]:
        from cell.compose.teach import TeachError, teach

        assert self.cell.controller is not None
        if self._lock.locked():
            raise LiveTeachError("a teach is running on the cell")
        async with self._lock:
            state = self.cell.controller.packml.state
            if state not in (State.IDLE, State.STOPPED):
                raise LiveTeachError(
                    f"the cell is {state.name}{_because(self.cell.controller.status)}: teach "
                    "only while IDLE or STOPPED"
                )
            recipe = load_recipe(path)
            sink = _Lines(lambda line: _progress(line, progress))
            try:
                # teach reports each part on stdout ("teach K/N"): to the page, not cell run's
                with contextlib.redirect_stdout(sink):
                    golden = await teach(
                        cast(Cell, _RunningCell(self.cell, self.switch)),
                        recipe,
                        parts,
                        progress=False,
                    )
            except TeachError as exc:
                raise LiveTeachError(str(exc)) from exc
            finally:
                self.switch.target = self.switch.base
            log.info("taught %s v%d on the running cell", recipe.name, recipe.version)
            return {
                "recipe": recipe.name,
                "golden": golden.version,
                "parts": parts,
                "directory": str(golden.directory),
                "context": golden.manifest.get("context", {}),
                "live": True,
            }


def _because(status: CellStatus) -> str:
    """`` (ALARM: text; ...)``: the cell's active alarms, the most urgent first (why it
    aborted), for a refusal's message; nothing without alarms."""
    alarms = sorted(status.snapshot().alarms, key=lambda a: (a.priority, int(a.code)))
    return f" ({'; '.join(f'{a.code.name}: {a.text}' for a in alarms)})" if alarms else ""


def _progress(line: str, progress: Progress) -> None:
    head, _, count = line.partition(" ")
    if head == "teach" and "/" in count:
        k, total = count.split("/", 1)
        with contextlib.suppress(ValueError):
            progress(int(k), int(total))


class _Lines(io.TextIOBase):
    def __init__(self, on_line: Callable[[str], None]) -> None:
        self._on_line = on_line
        self._buf = ""

    def write(self, text: str) -> int:
        self._buf += text
        *lines, self._buf = self._buf.split("\n")
        for line in lines:
            if line.strip():
                self._on_line(line.strip())
        return len(text)
