"""Scripted Fake devices for controller unit tests (the HIL tests use the real twins)."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, replace

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.cycle import Outcome, PartInfo
from cell.hal import DeviceDisconnected, PlcInputs, PlcOutputs
from cell.packml import Command, State
from cell.status import CellStatus, Verdict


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
