"""The line PLC logic (sim.plc.line) on a ManualClock: instant, deterministic."""

from __future__ import annotations

from dataclasses import replace

import pytest

from cell.clock import ManualClock
from cell.hal import PlcOutputs, PlcResult
from sim.plc import Line, LineConfig, Part, Phase, judge

SCAN_S = 0.02
READY = PlcOutputs(cell_ready=True, packml_state=6)


class Rig:
    """A line, its clock, and a scan loop that runs for a while."""

    def __init__(self, **config: float) -> None:
        self.clock = ManualClock()
        self.line = Line(LineConfig(index_s=1.0, result_timeout_s=5.0, **config))

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / SCAN_S)):
            self.clock.advance(SCAN_S)
            self.line.scan(self.clock.now_s())

    def run_until(self, cond, limit_s: float = 30.0) -> None:
        for _ in range(round(limit_s / SCAN_S)):
            if cond():
                return
            self.run(SCAN_S)
        raise AssertionError(f"not reached in {limit_s} s: {self.line.status()}")

    def write(self, outputs: PlcOutputs) -> None:
        self.line.cell = outputs

    def cycle(self, result: PlcOutputs) -> None:
        """Drive one handshake by hand: ready, result bits + valid, then drop valid."""
        self.write(READY)
        self.run_until(lambda: self.line.inputs().start_request)
        self.write(replace(result, result_valid=True))
        self.run_until(lambda: self.line.inputs().result_ack)
        self.write(replace(result, result_valid=False))
        self.run_until(lambda: not self.line.inputs().start_request)


OK = PlcOutputs(result_ok=True, last_result=PlcResult.OK)
NOK = PlcOutputs(result_nok=True, last_result=PlcResult.NOK)


def test_a_part_is_indexed_in_and_presented_with_its_recipe_and_serial() -> None:
    rig = Rig()
    rig.line.feed([Part(70000, 3, {"defect": "crater"})])
    rig.run(0.5)
    assert not rig.line.inputs().part_present
    rig.run(0.6)
    i = rig.line.inputs()
    assert i.part_present and not i.start_request
    assert (i.recipe_id, i.part_serial) == (3, 70000)


def test_start_request_waits_for_ready_door_estop_and_a_low_result_valid() -> None:
    rig = Rig()
    rig.line.feed_generated(1)
    rig.run(1.1)
    rig.write(PlcOutputs(cell_ready=True, result_valid=True))  # a stale result
    rig.run(0.5)
    assert not rig.line.inputs().start_request
    rig.line.open_door()
    rig.write(READY)
    rig.run(0.5)
    assert not rig.line.inputs().start_request
    rig.line.close_door()
    rig.run(0.1)
    assert rig.line.inputs().start_request
    assert rig.line.phase == Phase.REQUESTED


def test_ok_handshake_sends_the_part_to_the_ok_bin_with_its_ground_truth() -> None:
    rig = Rig()
    rig.line.feed([Part(5, 2, {"defect": None})])
    rig.run(1.1)
    rig.cycle(replace(OK, last_cycle_ms=1234))
    assert not rig.line.inputs().part_present  # the part left the sensor as the index began
    assert rig.line.gate == "ok"
    rig.run(1.1)
    assert rig.line.counters() == {
        "fed": 1,
        "queued": 0,
        "ok_bin": 1,
        "reject_bin": 0,
        "through": 1,
    }
    (record,) = rig.line.log()
    assert record["serial"] == 5 and record["truth"] == {"defect": None}
    assert (record["result"], record["reason"], record["bin"]) == ("OK", None, "ok")
    assert record["cell_cycle_ms"] == 1234
    assert record["t_in_s"] < record["t_request_s"] < record["t_result_s"] < record["t_out_s"]
    assert rig.line.idle


@pytest.mark.parametrize(
    ("result", "verdict", "reason"),
    [
        (NOK, "NOK", None),
        (PlcOutputs(last_result=PlcResult.INCOMPLETE), "INCOMPLETE", None),
        (PlcOutputs(result_nok=True, last_result=PlcResult.INCOMPLETE), "INCOMPLETE", None),
        (PlcOutputs(result_ok=True, result_nok=True), "INVALID", "both result bits"),
        (PlcOutputs(), "INVALID", "neither result bit"),
        (PlcOutputs(result_ok=True, last_result=PlcResult.NOK), "INVALID", None),
    ],
)
def test_anything_but_a_clean_ok_goes_to_reject(result, verdict, reason) -> None:
    rig = Rig()
    rig.line.feed_generated(1)
    rig.run(1.1)
    rig.cycle(result)
    rig.run(1.1)
    (record,) = rig.line.log()
    assert record["result"] == verdict
    if reason is not None:
        assert record["reason"] == reason
    assert record["bin"] == "reject"
    assert rig.line.reject_bin == 1 and rig.line.ok_bin == 0


def test_judge_reads_ok_bit_with_no_result_code_as_ok() -> None:
    assert judge(PlcOutputs(result_ok=True)) == ("OK", None)


def test_no_result_within_the_plc_timeout_diverts_the_part_as_incomplete() -> None:
    rig = Rig()
    rig.line.feed_generated(2)
    rig.run(1.1)
    rig.write(READY)
    rig.run_until(lambda: rig.line.inputs().start_request)
    rig.run(5.1)
    assert not rig.line.inputs().start_request
    rig.run(1.1)
    first = rig.line.log()[0]
    assert (first["result"], first["reason"], first["bin"]) == (None, "timeout", "reject")
    assert rig.line.inputs().part_present and rig.line.inputs().part_serial == 2
    assert any(e["event"] == "result_timeout" for e in rig.line.events)


def test_never_ack_latches_the_result_but_rejects_the_part_at_the_timeout() -> None:
    rig = Rig()
    rig.line.never_ack = True
    rig.line.feed_generated(1)
    rig.run(1.1)
    rig.write(READY)
    rig.run_until(lambda: rig.line.inputs().start_request)
    rig.write(replace(OK, result_valid=True))
    rig.run(4.0)
    assert not rig.line.inputs().result_ack
    rig.run(2.5)
    (record,) = rig.line.log()
    assert record["result"] == "OK"
    assert record["reason"] == "timeout (never acknowledged)"
    assert record["bin"] == "reject"


def test_estop_aborts_the_cycle_halts_the_line_and_needs_a_reset() -> None:
    rig = Rig()
    rig.line.feed_generated(2)
    rig.run(1.1)
    rig.write(READY)
    rig.run_until(lambda: rig.line.inputs().start_request)
    rig.line.press_estop()
    i = rig.line.inputs()
    assert not i.estop_ok and not i.start_request and not i.result_ack
    rig.run(3.0)
    assert rig.line.through == 0  # nothing moves while halted
    rig.line.release_estop()
    rig.run(3.0)
    assert rig.line.inputs().estop_ok and rig.line.halted and rig.line.through == 0
    rig.line.reset()
    assert rig.line.inputs().reset_request
    rig.run(0.6)
    assert not rig.line.inputs().reset_request  # a pulse
    rig.run(0.6)
    first = rig.line.log()[0]
    assert (first["reason"], first["bin"]) == ("estop", "reject")
    assert rig.line.inputs().part_serial == 2


def test_reset_while_the_estop_is_still_pressed_keeps_the_line_halted() -> None:
    rig = Rig()
    rig.line.press_estop()
    rig.line.reset()
    assert rig.line.halted and rig.line.inputs().reset_request


def test_an_acknowledged_result_survives_an_estop() -> None:
    rig = Rig()
    rig.line.feed_generated(1)
    rig.run(1.1)
    rig.write(READY)
    rig.run_until(lambda: rig.line.inputs().start_request)
    rig.write(replace(OK, result_valid=True))
    rig.run_until(lambda: rig.line.inputs().result_ack)
    rig.line.press_estop()
    rig.line.release_estop()
    rig.line.reset()
    rig.write(OK)
    rig.run(1.2)
    assert rig.line.log()[0]["bin"] == "ok"


def test_an_open_door_pauses_the_conveyor() -> None:
    rig = Rig()
    rig.line.feed_generated(1)
    rig.run(0.5)
    rig.line.open_door()
    rig.run(2.0)
    assert not rig.line.inputs().part_present
    rig.line.close_door()
    rig.run(0.6)
    assert rig.line.inputs().part_present


def test_plc_heartbeat_counts_every_half_second() -> None:
    rig = Rig()
    rig.run(0.1)
    start = rig.line.inputs().heartbeat
    rig.run(2.0)
    assert rig.line.inputs().heartbeat == start + 4


def test_the_heartbeat_is_as_fresh_as_the_read_not_the_last_scan() -> None:
    """A scan loop starved by a busy host must not look like a frozen PLC (issue 19)."""
    rig = Rig()
    rig.run(0.1)
    start = rig.line.inputs().heartbeat
    now = rig.clock.now_s()
    assert rig.line.inputs(now + 2.0).heartbeat == start + 4  # no scan for 2 s
    assert rig.line.inputs(now - 1.0).heartbeat == start  # never behind the last scan


def test_a_frozen_heartbeat_stays_until_it_counts_again() -> None:
    rig = Rig()
    rig.run(1.0)
    rig.line.freeze_heartbeat()
    stuck = rig.line.inputs().heartbeat
    rig.run(3.0)
    assert rig.line.inputs(rig.clock.now_s() + 5).heartbeat == stuck
    rig.line.freeze_heartbeat(False)
    assert rig.line.inputs().heartbeat == stuck + 6
    assert [e["event"] for e in rig.line.events][-2:] == ["heartbeat_frozen", "heartbeat_counting"]


def test_the_cell_heartbeat_is_watched_once_it_has_toggled() -> None:
    rig = Rig()
    rig.run(5.0)  # never toggled: nothing to report yet
    assert not any(e["event"] == "cell_heartbeat_lost" for e in rig.line.events)
    for beat in (True, False, True, False):
        rig.write(PlcOutputs(heartbeat=beat))
        rig.run(0.5)
    assert rig.line.cell_heartbeat_ok
    rig.run(2.5)
    assert not rig.line.cell_heartbeat_ok
    rig.write(PlcOutputs(heartbeat=True))
    rig.run(0.1)
    names = [e["event"] for e in rig.line.events]
    assert names.index("cell_heartbeat_lost") < names.index("cell_heartbeat_back")


def test_an_endless_infeed_keeps_parts_coming_until_stopped() -> None:
    rig = Rig()
    rig.line.feed_endless(recipe_id=4)
    rig.run(1.1)
    for _ in range(3):
        rig.cycle(OK)
    rig.line.feed_endless(None)
    rig.run_until(lambda: rig.line.phase == Phase.WAIT_READY)
    rig.cycle(NOK)
    rig.run_until(lambda: rig.line.idle)
    assert rig.line.counters()["ok_bin"] == 3 and rig.line.counters()["reject_bin"] == 1
    assert [r["serial"] for r in rig.line.log()] == [1, 2, 3, 4]
    assert {r["recipe_id"] for r in rig.line.log()} == {4}


def test_parts_are_checked() -> None:
    with pytest.raises(ValueError):
        Part(-1, 1)
    with pytest.raises(ValueError):
        Part(1, 70000)
