"""A screen, camera or robot fault that ends a part's cycle (issue 19's fault matrix found it
raised no alarm): that device's alarm, latched until an operator's reset; the line runs on for
one such part, and aborts after ``device_fault_abort_after`` of them in a row."""

from __future__ import annotations

from fakes import FakePlc, run_part, scans, start

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.cycle import Outcome, PartInfo
from cell.hal import PlcResult
from cell.packml import Command, State
from cell.status import AlarmCode, CellStatus, Verdict


class Script:
    """Each part's outcome, from a list (the last repeats)."""

    def __init__(self, outcomes: list[Outcome]) -> None:
        self.outcomes = outcomes

    async def inspect(self, part: PartInfo) -> Outcome:
        return self.outcomes.pop(0) if len(self.outcomes) > 1 else self.outcomes[0]


def faulted(device: str) -> Outcome:
    return Outcome(Verdict.INCOMPLETE, f"{device}: no answer in 1.0 s", device_fault=device)


GOOD = Outcome(Verdict.OK, "2 capture(s) clean")


def make(outcomes: list[Outcome], abort_after: int = 3) -> tuple[FakePlc, CellController]:
    plc = FakePlc()
    settings = CellSettings(scan_period_s=0.01, device_fault_abort_after=abort_after)
    ctl = CellController(
        plc, Script(outcomes), CellStatus(), ManualClock(), settings, auto_start=True
    )
    return plc, ctl


async def one_part(plc: FakePlc, ctl: CellController, serial: int) -> None:
    """A part through the whole handshake: judged, acknowledged, taken out."""
    out = await run_part(plc, ctl, serial)
    assert out.result_valid
    plc.set(result_ack=True)
    await scans(ctl, 2)
    plc.set(part_present=False, start_request=False, result_ack=False)
    await scans(ctl, 2)


async def test_each_device_fault_raises_that_devices_alarm_and_the_line_runs_on():
    for device, code in (
        ("screen", AlarmCode.SCREEN_FAULT),
        ("camera", AlarmCode.CAMERA_FAULT),
        ("robot", AlarmCode.ROBOT_FAULT),
    ):
        plc, ctl = make([faulted(device)])
        await start(ctl)
        await one_part(plc, ctl, 7)
        assert ctl.status.has_alarm(code), device
        others = {AlarmCode.SCREEN_FAULT, AlarmCode.CAMERA_FAULT, AlarmCode.ROBOT_FAULT} - {code}
        assert not any(ctl.status.has_alarm(c) for c in others), device
        alarm = next(a for a in ctl.status.snapshot().alarms if a.code is code)
        assert "part 7" in alarm.text and "no answer" in alarm.text  # the reason, shown
        assert plc.outputs.alarm_active and plc.outputs.alarm_code == int(code)
        assert ctl.packml.state is State.EXECUTE  # one faulted part: the line runs on
        assert ctl.status.history[-1].verdict is Verdict.INCOMPLETE
        assert plc.outputs.last_result == PlcResult.INCOMPLETE
        assert not any(w.result_ok for w in plc.writes)


async def test_the_alarm_stays_latched_through_good_parts_until_an_operators_reset():
    plc, ctl = make([faulted("camera"), GOOD])
    await start(ctl)
    await one_part(plc, ctl, 1)
    await one_part(plc, ctl, 2)  # the camera is back: an OK part, the alarm still latched
    assert ctl.status.history[-1].verdict is Verdict.OK
    assert ctl.status.has_alarm(AlarmCode.CAMERA_FAULT)
    ctl.request(Command.STOP)
    await scans(ctl, 3)
    assert ctl.packml.state is State.STOPPED
    assert ctl.status.has_alarm(AlarmCode.CAMERA_FAULT)  # a stop is not a reset
    ctl.request(Command.RESET)
    await scans(ctl, 4)
    assert not ctl.status.has_alarm(AlarmCode.CAMERA_FAULT)
    assert ctl.packml.state is State.EXECUTE  # auto start: nothing latched any more


async def test_the_nth_device_fault_in_a_row_aborts_and_a_clear_resets_it():
    plc, ctl = make([faulted("screen")])
    await start(ctl)
    await one_part(plc, ctl, 1)
    await one_part(plc, ctl, 2)
    assert ctl.packml.state is State.EXECUTE
    out = await run_part(plc, ctl, 3)
    assert out.last_result == PlcResult.INCOMPLETE and not out.result_ok
    await scans(ctl, 3)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.SCREEN_FAULT)
    assert [r.verdict for r in ctl.status.history] == [Verdict.INCOMPLETE] * 3
    assert not any(w.result_ok for w in plc.writes)
    plc.set(part_present=False, start_request=False)
    ctl.request(Command.CLEAR)
    await scans(ctl, 4)
    assert ctl.packml.state is State.STOPPED
    assert not ctl.status.has_alarm(AlarmCode.SCREEN_FAULT)  # its cause is not a condition


async def test_a_good_or_nok_cycle_between_faults_starts_the_count_again():
    nok = Outcome(Verdict.NOK, "1 defect(s) in capture(s) [0]")
    robot, camera, screen = faulted("robot"), faulted("camera"), faulted("screen")
    plc, ctl = make([robot, robot, GOOD, robot, camera, nok, robot, robot, screen])
    await start(ctl)
    for serial in range(1, 8):
        await one_part(plc, ctl, serial)
        assert ctl.packml.state is State.EXECUTE, serial  # never 3 faults in a row
    assert ctl.status.has_alarm(AlarmCode.ROBOT_FAULT)
    assert ctl.status.has_alarm(AlarmCode.CAMERA_FAULT)
    await run_part(plc, ctl, 8)
    await scans(ctl, 3)
    assert ctl.packml.state is State.EXECUTE
    plc.set(result_ack=True)
    await scans(ctl, 2)
    plc.set(part_present=False, start_request=False, result_ack=False)
    await scans(ctl, 2)
    await run_part(plc, ctl, 9)  # the third in a row, of any device: abort
    await scans(ctl, 3)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.SCREEN_FAULT)


async def test_an_incomplete_part_without_a_device_fault_raises_no_device_alarm():
    unalignable = Outcome(Verdict.INCOMPLETE, "capture 0: unalignable (no match)")
    plc, ctl = make([unalignable])
    await start(ctl)
    for serial in range(1, 5):
        await one_part(plc, ctl, serial)
    assert ctl.packml.state is State.EXECUTE
    assert not ctl.status.snapshot().alarms


async def test_abort_after_one_aborts_at_the_first_device_fault():
    plc, ctl = make([faulted("camera")], abort_after=1)
    await start(ctl)
    await run_part(plc, ctl, 1)
    await scans(ctl, 3)
    assert ctl.packml.state is State.ABORTED
    assert ctl.status.has_alarm(AlarmCode.CAMERA_FAULT)


async def test_a_protective_stop_is_not_counted_as_a_device_fault():
    pstop = Outcome(Verdict.INCOMPLETE, "protective stop", protective_stop=True)
    plc, ctl = make([pstop])
    await start(ctl)
    await run_part(plc, ctl, 1)
    await scans(ctl, 3)
    assert ctl.status.has_alarm(AlarmCode.ROBOT_PROTECTIVE_STOP)
    assert not ctl.status.has_alarm(AlarmCode.ROBOT_FAULT)
