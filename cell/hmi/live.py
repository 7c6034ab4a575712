"""Live updates: the status store's subscriber marks the view stale (no work inside the scan),
one task renders it at most every ``min_period_s`` and every open page gets the newest payload
over Server-Sent Events (the browser's EventSource reconnects by itself). A slow page never
queues: it skips to the newest view."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Callable
from typing import Any

from cell.status import StatusSnapshot


class LiveHub:
    def __init__(self, render: Callable[[], dict[str, Any]], min_period_s: float = 0.02) -> None:
        self._render = render
        self._min_period_s = min_period_s
        self._stale = asyncio.Event()
        self._clients: set[asyncio.Event] = set()
        self._task: asyncio.Task[None] | None = None
        self.version = 0
        self.payload = ""
        self.closing = False

    def on_snapshot(self, _: StatusSnapshot) -> None:
        """The status subscriber: called inside the controller's scan, so it only marks."""
        self._stale.set()

    def poke(self) -> None:
        """Something the view shows changed outside the status store (an acknowledgement)."""
        self._stale.set()

    def start(self) -> None:
        self.payload = self._dump()
        self._task = asyncio.create_task(self._run(), name="hmi-live")

    async def close(self) -> None:
        self.closing = True
        for ev in list(self._clients):
            ev.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def _dump(self) -> str:
        return json.dumps(self._render(), default=str)

    async def _run(self) -> None:
        while True:
            await self._stale.wait()
            self._stale.clear()
            self.payload = self._dump()
            self.version += 1
            for ev in list(self._clients):
                ev.set()
            await asyncio.sleep(self._min_period_s)

    @property
    def clients(self) -> int:
        return len(self._clients)

    def join(self) -> asyncio.Event:
        ev = asyncio.Event()
        ev.set()  # the first payload at once
        self._clients.add(ev)
        return ev

    def leave(self, ev: asyncio.Event) -> None:
        self._clients.discard(ev)
