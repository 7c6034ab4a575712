"""Injectable time, so twins and the controller run instantly in unit tests and at real speed
(or accelerated) in HIL tests and shifts. No bare ``sleep`` inside twins."""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    def now_s(self) -> float:
        """Seconds on a monotonic scale (simulated seconds for an accelerated clock)."""
        ...

    async def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """Wall time: ``time.monotonic``."""

    def now_s(self) -> float:
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


class AcceleratedClock:
    """Simulated time that runs ``factor`` times faster than wall time.

    ``now_s`` reports simulated seconds; ``sleep(s)`` waits ``s / factor`` wall seconds.
    """

    def __init__(self, factor: float = 1.0, start_s: float = 0.0) -> None:
        if factor <= 0:
            raise ValueError(f"clock factor must be > 0, got {factor}")
        self.factor = factor
        self._t0_wall = time.monotonic()
        self._t0_sim = start_s

    def now_s(self) -> float:
        return self._t0_sim + (time.monotonic() - self._t0_wall) * self.factor

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds) / self.factor)


class ManualClock:
    """Time that moves only when told to: ``sleep`` advances it at once. For unit tests."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s

    def now_s(self) -> float:
        return self._now

    def advance(self, seconds: float) -> None:
        self._now += max(0.0, seconds)

    async def sleep(self, seconds: float) -> None:
        self.advance(seconds)
        await asyncio.sleep(0)
