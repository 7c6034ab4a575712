"""The controller's scan logic against a scripted Fake PLC (the HIL tests use the real twin)."""

from __future__ import annotations

import asyncio
from dataclasses import replace

from fakes import FakePlc, make, run_part, scans, start

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hal import PlcResult
from cell.packml import Command, State
from cell.status import AlarmCode, CellStatus, Verdict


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


async def test_plc_heartbeat_watch_restarts_after_reconnect():
    """A restarted PLC may first report the value the dead one last did: that is not a frozen
    heartbeat (the old value's age includes the outage). Found under load in the HIL test
    test_modbus_server_killed_mid_cycle."""
    plc, ctl = make(Verdict.OK)
    await start(ctl)
    stale = plc.inputs.heartbeat
    plc.down = True
    await scans(ctl, 2)
    ctl._clock.advance(10.0)  # the outage outlasts the 3 s watchdog
    plc.down = False
    plc.set(heartbeat=stale - 1)  # FakePlc counts up on read: the next read returns stale
    await scans(ctl, 1)
    assert not ctl.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
    assert ctl.status.has_alarm(AlarmCode.PLC_LINK_LOST)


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


async def test_part_taken_away_mid_cycle_is_incomplete_and_frees_the_handshake():
    """Regression (shift): the PLC timed out a slow inspection and brought the next part; the
    cell kept result_valid up for the old part and both sides waited for ever."""
    block = asyncio.Event()
    plc, ctl = make(Verdict.OK, block)
    await start(ctl)
    plc.set(part_present=True, start_request=True, part_serial=1)
    await scans(ctl, 2)
    plc.set(part_serial=2, start_request=False)  # the line swapped the part
    await scans(ctl, 2)
    assert ctl.status.has_alarm(AlarmCode.PART_LEFT)
    assert ctl.status.history[-1].verdict is Verdict.INCOMPLETE
    assert not plc.outputs.result_valid and plc.outputs.cell_ready
    block.set()
    plc.set(start_request=True)
    out = await run_part(plc, ctl, serial=2)
    assert out.result_valid and out.result_ok


async def test_an_inspection_reports_device_links_to_the_status_store():
    """The HMI and OPC UA show each device's link: the composition notes what it connected, an
    inspection what it found (here the camera's lost link)."""
    plc, ctl = make(Verdict.INCOMPLETE)
    ctl.note_links({"camera": True, "robot": True, "plc": False})
    assert ctl.status.snapshot().links == {"camera": True, "robot": True}  # PLC: its own
    inner = ctl._inspector

    async def inspect(part):
        out = await inner.inspect(part)
        return replace(out, links={"camera": False, "robot": True})

    ctl._inspector = type("Insp", (), {"inspect": staticmethod(inspect)})()
    await start(ctl)
    await run_part(plc, ctl)
    assert ctl.status.snapshot().links["camera"] is False
    assert ctl.status.snapshot().links["plc"] is True


async def test_a_robot_protective_stop_aborts_and_stays_until_the_robot_is_unlocked():
    """The robot stopped itself mid-cycle: the part is INCOMPLETE, the cell aborts with the
    ROBOT_PROTECTIVE_STOP alarm, and an operator's Clear removes it only once the robot reports
    the stop gone (an engineer's unlock); nothing resets it by itself."""
    from cell.cycle import Outcome
    from cell.hal import RobotSafety

    robot = {"stopped": True}

    async def safety():
        return RobotSafety(protective_stopped=robot["stopped"], emergency_stopped=False)

    plc, ctl = make(Verdict.INCOMPLETE)
    ctl._robot_safety = safety

    class Stops:
        async def inspect(self, part):
            return Outcome(Verdict.INCOMPLETE, "moveJ ended in a protective stop", {}, (), {},
                           protective_stop=True)  # fmt: skip

    ctl._inspector = Stops()
    await start(ctl)
    out = await run_part(plc, ctl)
    assert not out.result_ok and out.last_result == PlcResult.INCOMPLETE  # never an OK
    await scans(ctl, 3)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.ROBOT_PROTECTIVE_STOP)
    ctl.request(Command.CLEAR)
    await scans(ctl, 4)
    assert ctl.status.has_alarm(AlarmCode.ROBOT_PROTECTIVE_STOP)  # still stopped: it stays
    assert ctl.packml.state is State.STOPPED  # cleared, the alarm latched
    robot["stopped"] = False  # an engineer unlocked the robot
    ctl.request(Command.RESET)
    await scans(ctl, 4)
    assert not ctl.status.has_alarm(AlarmCode.ROBOT_PROTECTIVE_STOP)
