"""The PLC heartbeat watch on a busy host (issue 19 s2): a reading the loop takes late (the
answer came, the starved loop got to it seconds later) is as fresh as when it was asked for, so
it raises no PLC_HEARTBEAT_LOST; a heartbeat that really stops is still caught within
plc_heartbeat_timeout_s."""

from __future__ import annotations

from dataclasses import replace

from fakes import FakePlc, make, start

from cell.hal import PlcInputs
from cell.status import AlarmCode, Verdict


class LatePlc(FakePlc):
    """A PLC whose heartbeat counts every 0.5 s of the cell's clock; ``late_s`` is how long
    the loop takes, after the answer came, to get back to it (the clock moves meanwhile)."""

    def __init__(self, clock) -> None:  # type: ignore[no-untyped-def]
        super().__init__()
        self.clock = clock
        self.late_s = 0.0
        self.frozen: int | None = None

    async def read_inputs(self) -> PlcInputs:
        beat = int(self.clock.now_s() / 0.5) if self.frozen is None else self.frozen
        self.inputs = replace(self.inputs, heartbeat=beat)
        self.clock.advance(self.late_s)
        return self.inputs


async def test_a_late_scan_is_no_frozen_heartbeat_and_a_frozen_one_is_caught() -> None:
    _, ctl = make(Verdict.OK)
    clock = ctl._clock
    plc = LatePlc(clock)
    ctl._plc = plc
    await start(ctl)
    for _ in range(3):  # two readings in one heartbeat period, the second taken 3.5 s late
        clock.advance(0.1)
        plc.late_s = 3.5 if _ == 1 else 0.0
        await ctl.scan()
    assert not ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
    plc.frozen = plc.inputs.heartbeat
    timeout_s = ctl._settings.plc_heartbeat_timeout_s
    t0 = clock.now_s()
    while not ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST):
        clock.advance(0.05)
        await ctl.scan()
        assert clock.now_s() - t0 <= timeout_s + 0.1
    assert clock.now_s() - t0 > timeout_s - 0.5  # not before its time either
