"""The PLC heartbeat watch when a reading is slow before its answer is made (the recipe-authoring
browser test's ABORTED cell, H1): the scan loop asks for a reading and is then kept from sending
the request (a busy host, a blocked loop, a retried request) for longer than
plc_heartbeat_timeout_s, so the PLC answers a fresh heartbeat seconds after the ask; the next
readings, asked promptly, see the same count. Judged from the slow reading's ask, that count
looked frozen for the whole stall and an IDLE/STOPPED cell aborted with PLC_HEARTBEAT_LOST
(reproduced in the browser test at load 8: "PLC heartbeat frozen for 3.1 s" while STOPPED).
A count is only known unchanged from when the reading that first showed it was answered; a
heartbeat that really stops is still caught within plc_heartbeat_timeout_s."""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import replace

from fakes import FakePlc, ScriptedInspector, make

from cell.clock import AcceleratedClock, MonotonicClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hal import PlcInputs
from cell.packml import State
from cell.status import AlarmCode, CellStatus, Verdict
from drivers.plc_modbus import ModbusPlc
from sim.plc import Line, LineConfig, PlcTwin


class SlowAnswerPlc(FakePlc):
    """A PLC whose heartbeat counts every 0.5 s of the cell's clock; ``before_s`` is how long
    the reading takes between the cell's ask and the PLC making its answer (the clock moves)."""

    def __init__(self, clock) -> None:  # type: ignore[no-untyped-def]
        super().__init__()
        self.clock = clock
        self.before_s = 0.0
        self.frozen: int | None = None

    async def read_inputs(self) -> PlcInputs:
        self.clock.advance(self.before_s)
        beat = int(self.clock.now_s() / 0.5) if self.frozen is None else self.frozen
        self.inputs = replace(self.inputs, heartbeat=beat)
        return self.inputs


async def test_a_reading_answered_late_is_no_frozen_heartbeat_while_stopped() -> None:
    _, ctl = make(Verdict.OK)
    clock = ctl._clock
    plc = SlowAnswerPlc(clock)
    ctl._plc = plc
    assert ctl.packml.state is State.STOPPED  # as after a teach: nobody started it
    clock.advance(0.1)
    await ctl.scan()
    # asked at 0.2, answered at 3.0 (the start of a count); then asked every 0.05 s within it
    clock.advance(0.1)
    plc.before_s = 3.0 - clock.now_s()  # 0.45 s on, the same count is 3.25 s from the ask
    await ctl.scan()
    plc.before_s = 0.0
    for _ in range(9):
        clock.advance(0.05)
        await ctl.scan()
    assert plc.inputs.heartbeat == 6  # the readings after the slow one saw its count
    assert not ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
    assert ctl.packml.state is State.STOPPED


async def test_a_frozen_heartbeat_is_caught_when_its_readings_are_slow_too() -> None:
    _, ctl = make(Verdict.OK)
    clock = ctl._clock
    plc = SlowAnswerPlc(clock)
    ctl._plc = plc
    timeout_s = ctl._settings.plc_heartbeat_timeout_s
    clock.advance(0.1)
    await ctl.scan()
    plc.frozen = plc.inputs.heartbeat
    t0 = clock.now_s()  # the frozen count's first answer
    asked = t0
    for i in range(200):  # every other reading answered 0.7 s after its ask
        plc.before_s = 0.7 if i % 2 else 0.0
        clock.advance(0.05)
        asked = clock.now_s()
        await ctl.scan()
        if ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST):
            break
    # caught by the first reading asked more than the timeout after the count was first seen
    assert ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
    assert timeout_s < asked - t0 <= timeout_s + 0.75
    await ctl.scan()
    assert ctl.packml.state is State.ABORTED


class StallingPlc(ModbusPlc):
    """The real driver, whose next reading first blocks the whole event loop (``time.sleep``)
    until the monotonic time ``stall_until``: the loop kept busy right after the cell's ask."""

    stall_until: float | None = None

    async def read_inputs(self) -> PlcInputs:
        if self.stall_until is not None:
            time.sleep(max(0.0, self.stall_until - time.monotonic()))  # noqa: ASYNC251
            self.stall_until = None
        return await super().read_inputs()


async def test_a_loop_stalled_past_the_timeout_while_stopped_does_not_abort_over_modbus() -> None:
    """The PLC twin on loopback, the real driver and controller on wall time: the scan loop is
    blocked 1.3 s (timeout 1 s) right after it asked, ending just after the twin's count moved,
    so the next readings see that count; the cell stays STOPPED. Then the twin's heartbeat
    freezes and the cell aborts."""
    clock = AcceleratedClock(1.0)
    start = clock.now_s()  # the twin's count moves at start + k * period
    line = Line(LineConfig(index_s=0.5), start_s=start)
    line.feed_generated(0, recipe_id=7)
    period = line.config.heartbeat_period_s
    settings = CellSettings(scan_period_s=0.02, plc_heartbeat_timeout_s=1.0)
    async with PlcTwin(line, port=0, clock=clock, scan_s=0.02) as twin:
        plc = StallingPlc("127.0.0.1", twin.port, timeout_s=1.0)
        await plc.connect()
        ctl = CellController(
            plc, ScriptedInspector(Verdict.OK), CellStatus(), MonotonicClock(), settings
        )
        runner = asyncio.create_task(ctl.run())
        try:
            await asyncio.sleep(0.3)
            # the stall ends 0.03 s into a count of the twin's, >= 1.3 s from now
            since = clock.now_s() - start
            moves_in = (int((since + 1.3) / period) + 1) * period - since
            stall_end = time.monotonic() + moves_in + 0.03
            plc.stall_until = stall_end
            for _ in range(200):  # then the readings of most of that count
                await asyncio.sleep(0.02)
                if time.monotonic() > stall_end + 0.45:
                    break
            assert plc.stall_until is None  # the stall happened
            assert not ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
            assert ctl.packml.state is State.STOPPED
            line.freeze_heartbeat()
            for _ in range(250):  # 5 s
                if ctl.packml.state is State.ABORTED:
                    break
                await asyncio.sleep(0.02)
            assert ctl.packml.state is State.ABORTED
            assert ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
        finally:
            ctl.shutdown()
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.wait_for(runner, 5.0)
            await plc.close()
