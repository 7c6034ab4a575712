"""The controller's scan logic against a scripted Fake PLC (the HIL tests use the real twin)."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, replace

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hal import DeviceDisconnected, PlcInputs, PlcOutputs, PlcResult
from cell.inspection import Outcome, PartInfo
from cell.packml import Command, State
from cell.status import AlarmCode, CellStatus, Verdict


class FakePlc:
    """A scripted PLC image: tests set inputs and read what the cell wrote."""

    name = "plc"

    def __init__(self) -> None:
        self.inputs = PlcInputs(
            part_present=False,
            start_request=False,
            door_closed=True,
            estop_ok=True,
            result_ack=False,
            reset_request=False,
            recipe_id=1,
            part_serial=0,
            heartbeat=0,
        )
        self.outputs = PlcOutputs()
        self.writes: list[PlcOutputs] = []
        self.down = False

    async def connect(self) -> None: ...
    async def close(self) -> None: ...

    async def read_inputs(self) -> PlcInputs:
        if self.down:
            raise DeviceDisconnected("plc", "link down")
        self.inputs = replace(self.inputs, heartbeat=self.inputs.heartbeat + 1)
        return self.inputs

    async def write_outputs(self, outputs: PlcOutputs) -> None:
        if self.down:
            raise DeviceDisconnected("plc", "link down")
        self.outputs = outputs
        self.writes.append(outputs)

    def set(self, **kw) -> None:
        self.inputs = replace(self.inputs, **kw)


@dataclass
class ScriptedInspector:
    verdict: Verdict = Verdict.OK
    block: asyncio.Event | None = None

    async def inspect(self, part: PartInfo) -> Outcome:
        if self.block is not None:
            await self.block.wait()
        return Outcome(self.verdict, "scripted")


def make(verdict=Verdict.OK, block=None):
    plc = FakePlc()
    ctl = CellController(
        plc,
        ScriptedInspector(verdict, block),
        CellStatus(),
        ManualClock(),
        CellSettings(scan_period_s=0.01),
        auto_start=True,
    )
    return plc, ctl


async def scans(ctl, n=1):
    for _ in range(n):
        await ctl.scan()
        await asyncio.sleep(0)


async def start(ctl):
    ctl.request(Command.RESET)
    await scans(ctl, 4)
    assert ctl.packml.state is State.EXECUTE


async def run_part(plc, ctl, serial=7):
    plc.set(part_present=True, part_serial=serial)
    await scans(ctl)
    plc.set(start_request=True)
    for _ in range(10):
        await scans(ctl)
        if plc.outputs.result_valid:
            break
    return plc.outputs


async def test_handshake_ok_bits_before_valid():
    plc, ctl = make(Verdict.OK)
    await start(ctl)
    assert plc.outputs.cell_ready
    out = await run_part(plc, ctl)
    assert out.result_valid and out.result_ok and not out.result_nok
    first_bits = next(w for w in plc.writes if w.result_ok)
    assert not first_bits.result_valid  # result bits are written a scan before result_valid
    plc.set(result_ack=True)
    await scans(ctl)
    assert not plc.outputs.result_valid
    plc.set(part_present=False, start_request=False, result_ack=False)
    await scans(ctl)
    assert plc.outputs.cell_ready
    assert plc.outputs.ok_count == 1 and plc.outputs.last_result == PlcResult.OK


async def test_incomplete_is_diverted_like_nok():
    plc, ctl = make(Verdict.INCOMPLETE)
    await start(ctl)
    out = await run_part(plc, ctl)
    assert out.result_nok and not out.result_ok and out.last_result == PlcResult.INCOMPLETE


async def test_estop_aborts_and_interrupted_part_is_incomplete():
    block = asyncio.Event()
    plc, ctl = make(Verdict.OK, block)
    await start(ctl)
    plc.set(part_present=True, start_request=True)
    await scans(ctl, 2)
    plc.set(estop_ok=False)
    await scans(ctl, 2)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.ESTOP)
    assert not any(w.result_ok for w in plc.writes)
    assert ctl.status.history[-1].verdict is Verdict.INCOMPLETE
    # Clearing with the e-stop still pressed keeps the alarm; nothing resets by itself.
    plc.set(reset_request=True)
    await scans(ctl, 3)
    assert ctl.status.has_alarm(AlarmCode.ESTOP)


async def test_door_open_holds_then_unhold_delivers_incomplete():
    block = asyncio.Event()
    plc, ctl = make(Verdict.OK, block)
    await start(ctl)
    plc.set(part_present=True, start_request=True)
    await scans(ctl, 2)
    plc.set(door_closed=False)
    await scans(ctl, 2)
    assert ctl.packml.state is State.HELD
    plc.set(reset_request=True)  # unhold refused while the door is open
    await scans(ctl, 2)
    assert ctl.packml.state is State.HELD
    plc.set(reset_request=False, door_closed=True)
    await scans(ctl)
    plc.set(reset_request=True)
    await scans(ctl, 4)
    assert ctl.packml.state is State.EXECUTE
    assert plc.outputs.result_valid and plc.outputs.result_nok and not plc.outputs.result_ok


async def test_plc_link_lost_aborts_and_never_writes_ok():
    block = asyncio.Event()
    plc, ctl = make(Verdict.OK, block)
    await start(ctl)
    plc.set(part_present=True, start_request=True)
    await scans(ctl, 2)
    plc.down = True
    await scans(ctl, 2)
    block.set()
    await scans(ctl, 2)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.PLC_LINK_LOST)
    plc.down = False
    await scans(ctl, 2)
    assert ctl.status.snapshot().links["plc"] is True
    assert not any(w.result_ok for w in plc.writes)
    assert ctl.packml.state is State.ABORTED  # stays until cleared


async def test_inspector_exception_is_incomplete():
    class Boom:
        async def inspect(self, part):
            raise RuntimeError("camera exploded")

    plc = FakePlc()
    ctl = CellController(plc, Boom(), CellStatus(), ManualClock(), CellSettings(), auto_start=True)
    await start(ctl)
    out = await run_part(plc, ctl)
    assert out.result_nok and not out.result_ok
    assert "camera exploded" in ctl.status.history[-1].reason


async def test_unhold_in_the_same_scan_as_the_door_closing():
    """Regression: the unhold check used the previous scan's inputs and refused it."""
    block = asyncio.Event()
    plc, ctl = make(Verdict.OK, block)
    await start(ctl)
    plc.set(part_present=True, start_request=True)
    await scans(ctl, 2)
    plc.set(door_closed=False)
    await scans(ctl, 2)
    assert ctl.packml.state is State.HELD
    plc.set(door_closed=True, reset_request=True)
    await scans(ctl, 3)
    assert ctl.packml.state is State.EXECUTE
