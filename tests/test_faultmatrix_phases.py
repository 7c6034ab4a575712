"""The fault matrix's phase trigger: it passes every call through unchanged, fires the injection
once, as the phase's call begins (or, for comparing, once the last frame is back), and leaves the
drivers as they were when removed."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

from cell.compose.faultmatrix.phases import PhaseTrigger


class Device:
    def __init__(self, log: list[str], name: str) -> None:
        self.log, self.name = log, name

    async def move_joints(self, *args: Any) -> str:
        self.log.append(f"{self.name} move")
        return "moved"

    async def move_pose(self, *args: Any) -> str:
        return await self.move_joints(*args)

    async def capture(self) -> str:
        self.log.append("capture")
        return "frame"


def cell(log: list[str]) -> Any:
    return SimpleNamespace(
        robot=Device(log, "robot"), screen=Device(log, "screen"), camera=Device(log, "camera")
    )


async def test_moving_fires_once_before_the_move_and_passes_it_through() -> None:
    log: list[str] = []
    c = cell(log)

    async def inject() -> None:
        log.append("fault")

    t = PhaseTrigger(c, "moving", inject, captures=2)
    assert await c.robot.move_joints(1, 2) == "moved"
    assert await c.robot.move_joints(3) == "moved"
    assert log == ["fault", "robot move", "robot move"] and t.fired_at is not None
    t.remove()
    assert "move_joints" not in vars(c.robot)  # the driver's own method again


async def test_compare_fires_after_the_last_frame() -> None:
    log: list[str] = []
    c = cell(log)

    async def inject() -> None:
        log.append("fault")

    t = PhaseTrigger(c, "compare", inject, captures=2)
    await c.camera.capture()
    assert t.fired_at is None
    assert await c.camera.capture() == "frame"
    assert log == ["capture", "capture", "fault"]
    t.remove()


async def test_an_injection_that_fails_is_reported_and_the_call_goes_on() -> None:
    log: list[str] = []
    c = cell(log)

    async def inject() -> None:
        raise RuntimeError("twin gone")

    t = PhaseTrigger(c, "capture", inject, captures=2)
    assert await c.camera.capture() == "frame"
    assert isinstance(t.error, RuntimeError)
    with pytest.raises(ValueError, match="unknown phase"):
        PhaseTrigger(c, "lunch", inject, captures=2)


async def test_the_injection_ends_even_when_the_fault_cancels_the_call() -> None:
    """A fault that aborts the cell cancels the inspection whose call fired it (a killed PLC):
    the injection still ends and says when (it hung the PLC-kill rows before)."""
    import asyncio

    log: list[str] = []
    c = cell(log)
    gate = asyncio.Event()

    async def inject() -> None:
        await gate.wait()  # e.g. the killed twin's exit

    t = PhaseTrigger(c, "capture", inject, captures=2)
    call = asyncio.create_task(c.camera.capture())
    await asyncio.sleep(0.01)
    call.cancel()  # the controller aborts and cancels the inspection
    gate.set()
    with pytest.raises(asyncio.CancelledError):
        await call
    for _ in range(100):
        if t.fired_at is not None:
            break
        await asyncio.sleep(0.01)
    assert t.fired_at is not None and t.error is None
