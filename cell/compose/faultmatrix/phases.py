"""Where in the cycle a fault is injected: the phase trigger.

The trigger watches the real cell: it wraps the robot, screen and camera drivers' own calls (the
wrapper only notes the call and passes it through unchanged: the devices behind their wires do
the work) and the controller's handshake phase in the status store, and fires the scenario's
injection once, the first time the chosen phase begins for the part under test:

- ``wait_part``: before the part is fed (the cell is waiting for it);
- ``moving``: a robot move begins;
- ``pattern``: the screen is told to show a pattern;
- ``capture``: the camera is triggered;
- ``compare``: the last frame of the cycle has come back (the compares run);
- ``signal``: the controller has decided and writes the result bits to the PLC.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import time
from collections.abc import Awaitable, Callable
from typing import Any

PHASES = ("wait_part", "moving", "pattern", "capture", "compare", "signal")
PHASE_TEXT = {
    "wait_part": "waiting for a part",
    "moving": "moving",
    "pattern": "showing a pattern",
    "capture": "capturing",
    "compare": "comparing",
    "signal": "signalling the result",
}

Inject = Callable[[], Awaitable[None]]


class PhaseTrigger:
    """Fires ``inject`` once when ``phase`` begins in ``cell`` (a :class:`cell.compose.Cell`).
    ``fired_at`` is the monotonic time the injection ended (None until it ran); ``error`` what
    the injection raised. :meth:`remove` restores the drivers' own methods."""

    def __init__(self, cell: Any, phase: str, inject: Inject, captures: int) -> None:
        if phase not in PHASES:
            raise ValueError(f"unknown phase {phase!r}; known: {', '.join(PHASES)}")
        self.phase = phase
        self._inject = inject
        self._captures = captures
        self._frames = 0
        self.fired_at: float | None = None
        self.error: BaseException | None = None
        self._armed = True
        self._undo: list[Callable[[], None]] = []
        self._tasks: set[asyncio.Task[None]] = set()
        if phase == "moving":
            for name in ("move_joints", "move_pose"):
                self._wrap(cell.robot, name, before=True)
        elif phase == "pattern":
            self._wrap(cell.screen, "show_pattern", before=True)
        elif phase == "capture":
            self._wrap(cell.camera, "capture", before=True)
        elif phase == "compare":
            self._wrap(cell.camera, "capture", before=False)
        elif phase == "signal":
            self._undo.append(cell.status.subscribe(self._on_status))

    async def fire_now(self) -> None:
        """For ``wait_part``: inject now, before the part comes."""
        await self._run()

    async def _run(self) -> None:
        if not self._armed:
            return
        self._armed = False
        try:
            await self._inject()
        except Exception as exc:  # a scenario's own failure: reported, the cycle goes on
            self.error = exc
        self.fired_at = time.monotonic()

    def _wrap(self, device: Any, name: str, before: bool) -> None:
        own = getattr(device, name)

        @functools.wraps(own)
        async def wrapper(*args: Any, **kwargs: Any) -> Any:
            if before:
                await self._shielded()  # the fault is in place as the call begins
                return await own(*args, **kwargs)
            result = await own(*args, **kwargs)
            self._frames += 1
            if self._frames >= self._captures:
                await self._shielded()
            return result

        setattr(device, name, wrapper)
        self._undo.append(lambda: delattr(device, name))

    async def _shielded(self) -> None:
        """The injection in a task of its own: the fault it makes may abort the cell, which
        cancels the inspection this call belongs to, and the injection must still finish (a
        killed PLC twin's exit awaited, ``fired_at`` set)."""
        if not self._armed:
            return
        task = asyncio.get_running_loop().create_task(self._run())
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        await asyncio.shield(task)

    def _on_status(self, snapshot: Any) -> None:
        # result_bits: the verdict is decided and goes out on this scan's write
        if self._armed and snapshot.cycle_phase == "result_bits":
            task = asyncio.get_running_loop().create_task(self._run())
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    def remove(self) -> None:
        for undo in reversed(self._undo):
            with contextlib.suppress(AttributeError):
                undo()
        self._undo.clear()
