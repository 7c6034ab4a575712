"""The cell controller: one scan loop that reads the PLC, applies the interlocks and operator
commands to the PackML machine, runs the part handshake in Execute, and mirrors the status to
the PLC.

Handshake (docs/plc-register-map.md): the PLC raises part_present, then start_request; the cell
inspects, writes result_ok or result_nok, then result_valid; the PLC raises result_ack; the cell
drops result_valid; the PLC moves the part out and drops part_present.

Safety of verdicts: a part is only ever reported OK when its inspection returned OK. Anything
else — a failed, timed-out or interrupted step, a lost link — makes it INCOMPLETE, which the PLC
diverts like NOK (result_nok is set for both; holding register 1 tells them apart).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum

from cell.clock import Clock
from cell.config import CellSettings
from cell.cycle import Inspector, Outcome, PartInfo
from cell.device_faults import DeviceFaultCount
from cell.hal import DeviceError, Plc, PlcInputs, PlcOutputs, PlcResult, RobotSafety
from cell.packml import Command, InvalidCommand, PackML, State
from cell.status import Alarm, AlarmCode, CellStatus, Interlocks, PartResult, RecipeRef, Verdict

log = logging.getLogger(__name__)

_PLC_RESULT = {
    Verdict.OK: PlcResult.OK,
    Verdict.NOK: PlcResult.NOK,
    Verdict.INCOMPLETE: PlcResult.INCOMPLETE,
}


class Phase(StrEnum):
    """Where the part handshake is, inside Execute."""

    WAIT_PART = "wait_part"
    INSPECTING = "inspecting"
    RESULT_BITS = "result_bits"
    RESULT_VALID = "result_valid"
    WAIT_PART_OUT = "wait_part_out"


@dataclass
class _Cycle:
    part: PartInfo
    started_s: float
    task: asyncio.Task[Outcome] | None = None
    outcome: Outcome | None = None
    valid_since_s: float = 0.0


class CellController:
    """Runs the cell. Only this class writes :class:`CellStatus`."""

    def __init__(
        self,
        plc: Plc,
        inspector: Inspector,
        status: CellStatus,
        clock: Clock,
        settings: CellSettings | None = None,
        auto_start: bool = False,
        robot_safety: Callable[[], Awaitable[RobotSafety]] | None = None,
        recipe_info: Callable[[int], tuple[str, int] | None] | None = None,
    ) -> None:
        self._plc = plc
        # The recipe book's name and version for the id the PLC asks for (the status store
        # shows them); None: the cell has no book (the ids alone are shown).
        self._recipe_info = recipe_info
        self._recipe_shown = 0
        # The robot's safety state, asked only when a protective stop's alarm needs it (a
        # clear or reset checks the stop is gone; nothing resets it by itself).
        self._robot_safety = robot_safety
        self._robot_stopped = False
        self._settings = settings or CellSettings()
        self._device_faults = DeviceFaultCount(self._settings.device_fault_abort_after)
        self._inspector = inspector
        self.status = status
        self._clock = clock
        self._auto_start = auto_start
        self.packml = PackML()
        self.packml.subscribe(self._on_state_change)
        self._pending: list[tuple[Command, str]] = []
        self._phase = Phase.WAIT_PART
        self._cycle: _Cycle | None = None
        self._inputs: PlcInputs | None = None  # this scan's
        self._last_inputs: PlcInputs | None = None  # the previous scan's, for edges
        self._heartbeat = False
        self._heartbeat_at = 0.0
        self._plc_beat: tuple[int, float] | None = None  # a count, when first answered
        self._read_s = (0.0, 0.0)  # when the last good PLC reading was asked for, answered
        self._stop = asyncio.Event()

    # -------------------------------------------------------------- operator interface
    def note_links(self, links: dict[str, bool]) -> None:
        """Each device's link as the composition or an inspection found it (the PLC's is the
        controller's own: every scan reads it)."""
        for device, up in links.items():
            if device != "plc":
                self.status.set_link(device, up)

    def request(self, command: Command, why: str = "operator") -> None:
        """Queue a PackML command (CLI, HMI); it is applied at the next scan."""
        self._pending.append((command, why))

    def acknowledge(
        self, codes: Iterable[AlarmCode] | None, by: str, ids: Iterable[int] | None = None
    ) -> list[Alarm]:
        """An operator ``by`` acknowledges these alarms (all if None), from whichever face (HMI,
        OPC UA, ``cell ctl``): every open occurrence of each code (or only the occurrences
        ``ids``), active or cleared, is marked at once in the status store and its journal;
        returns those acknowledged now. An acknowledgement changes no condition and no state: a
        latched alarm stays until reset."""
        done = self.status.acknowledge(codes, by, ids)
        for alarm in done:
            log.info("alarm %s acknowledged by %s", alarm.code.name, alarm.acknowledged_by)
        return done

    def shutdown(self) -> None:
        self._stop.set()

    # -------------------------------------------------------------- main loop
    async def run(self) -> None:
        """Scan until :meth:`shutdown`; cancels any inspection in flight on the way out."""
        period = self._settings.scan_period_s
        try:
            while not self._stop.is_set():
                t0 = self._clock.now_s()
                await self.scan()
                await self._clock.sleep(max(0.0, period - (self._clock.now_s() - t0)))
        finally:
            await self._cancel_cycle("controller shut down")

    async def scan(self) -> None:
        inputs = await self._read_plc()
        self._inputs = inputs
        self._show_inputs(inputs)
        if inputs is not None:
            self._watch_plc_heartbeat(inputs)
            self._interlocks(inputs)
            self._plc_commands(inputs)
        self._apply_pending()
        await self._act(inputs)
        if inputs is not None and self.packml.state is State.EXECUTE:
            await self._handshake(inputs)
        self._last_inputs = inputs
        await self._write_plc()

    # -------------------------------------------------------------- PLC link
    async def _read_plc(self) -> PlcInputs | None:
        # The PLC made its answer between the ask and its arrival, however long a busy host
        # kept this loop from sending or taking it (the heartbeat watch judges on both).
        asked_s = self._clock.now_s()
        try:
            inputs = await self._plc.read_inputs()
        except DeviceError as exc:
            self._plc_lost(str(exc))
            return None
        self._read_s = (asked_s, self._clock.now_s())
        self.status.set_link("plc", True)
        return inputs

    def _show_inputs(self, inputs: PlcInputs | None) -> None:
        """The interlock inputs (not available without a reading) and the recipe the PLC asks
        for, in the status store; the recipe of the last part stays shown between parts."""
        if inputs is None:
            self.status.set_interlocks(Interlocks())
            return
        self.status.set_interlocks(Interlocks(inputs.estop_ok, inputs.door_closed))
        if inputs.recipe_id and inputs.recipe_id != self._recipe_shown:
            self._recipe_shown = inputs.recipe_id
            info = None if self._recipe_info is None else self._recipe_info(inputs.recipe_id)
            name, version = info if info is not None else (None, None)
            self.status.set_recipe(RecipeRef(inputs.recipe_id, name, version))

    def _plc_lost(self, why: str) -> None:
        self.status.set_link("plc", False)
        # A dead link's last heartbeat says nothing about the PLC that answers next (a restarted
        # one may report the same count first): the watch starts again on the next good read.
        self._plc_beat = None
        if self.status.raise_alarm(AlarmCode.PLC_LINK_LOST, f"PLC link lost: {why}"):
            log.error("PLC link lost: %s", why)
        self._abort(f"PLC link lost: {why}")

    def _watch_plc_heartbeat(self, inputs: PlcInputs) -> None:
        # A count is known unchanged only from the answer that first showed it to this ask: a
        # reading the starved loop took late (issue 19 s2) or sent late (H1: a STOPPED cell
        # aborted in the authoring browser test at load 8) says nothing of the PLC.
        now, answered = self._read_s
        if self._plc_beat is None or inputs.heartbeat != self._plc_beat[0]:
            self._plc_beat = (inputs.heartbeat, answered)
        elif now - self._plc_beat[1] > self._settings.plc_heartbeat_timeout_s:
            age = now - self._plc_beat[1]
            if self.status.raise_alarm(
                AlarmCode.PLC_HEARTBEAT_LOST, f"PLC heartbeat frozen for {age:.1f} s"
            ):
                log.error("PLC heartbeat frozen for %.1f s", age)
            self._abort("PLC heartbeat lost")

    async def _write_plc(self) -> None:
        now = self._clock.now_s()
        if now - self._heartbeat_at >= self._settings.heartbeat_period_s:
            self._heartbeat, self._heartbeat_at = not self._heartbeat, now
        try:
            await self._plc.write_outputs(self.outputs())
        except DeviceError as exc:
            self._plc_lost(str(exc))

    def outputs(self) -> PlcOutputs:
        """The full output image for the PLC, derived from status and handshake phase."""
        snap = self.status.snapshot()
        state = self.packml.state
        cycle = self._cycle
        showing = self._phase in (Phase.RESULT_BITS, Phase.RESULT_VALID) and cycle is not None
        verdict = cycle.outcome.verdict if showing and cycle and cycle.outcome else None
        last = snap.last_result
        top = snap.top_alarm
        return PlcOutputs(
            cell_ready=state is State.EXECUTE and self._phase is Phase.WAIT_PART,
            cycle_busy=self._phase in (Phase.INSPECTING, Phase.RESULT_BITS, Phase.RESULT_VALID),
            result_ok=verdict is Verdict.OK,
            result_nok=verdict in (Verdict.NOK, Verdict.INCOMPLETE),
            result_valid=self._phase is Phase.RESULT_VALID and verdict is not None,
            alarm_active=snap.alarm_active,
            heartbeat=self._heartbeat,
            packml_state=int(state),
            last_result=_PLC_RESULT[last.verdict] if last else PlcResult.NONE,
            parts_inspected=snap.counters.inspected,
            ok_count=snap.counters.ok,
            nok_count=snap.counters.nok,
            last_cycle_ms=round(last.cycle_s * 1000) if last else 0,
            alarm_code=int(top.code) if top else 0,
        )

    # -------------------------------------------------------------- interlocks and commands
    def _interlocks(self, inputs: PlcInputs) -> None:
        if not inputs.estop_ok:
            if self.status.raise_alarm(AlarmCode.ESTOP, "emergency stop"):
                log.error("e-stop")
            self._abort("e-stop")
        door_matters = self.packml.state in (State.EXECUTE, State.STARTING, State.UNHOLDING)
        if not inputs.door_closed and door_matters:
            if self.status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened while running"):
                log.warning("door opened while running: holding")
            self._command(Command.HOLD, "door opened")

    def _plc_commands(self, inputs: PlcInputs) -> None:
        """reset_request (a pulse from the line panel) takes the next step toward running."""
        rising = inputs.reset_request and not (
            self._last_inputs is not None and self._last_inputs.reset_request
        )
        if not rising:
            return
        step = {
            State.ABORTED: Command.CLEAR,
            State.STOPPED: Command.RESET,
            State.COMPLETE: Command.RESET,
            State.HELD: Command.UNHOLD,
        }
        command = step.get(self.packml.state)
        if command is not None:
            self.request(command, "PLC reset_request")

    def _apply_pending(self) -> None:
        pending, self._pending = self._pending, []
        for command, why in pending:
            self._command(command, why)

    def _command(self, command: Command, why: str) -> None:
        if command is Command.UNHOLD and self._blocking_conditions():
            log.warning("unhold refused: %s", self._blocking_conditions())
            return
        if not self.packml.accepts(command):
            if self.packml.state is not State.HOLDING or command is not Command.HOLD:
                log.info("%s ignored in %s", command.name, self.packml.state.name)
            return
        try:
            self.packml.command(command, why)
        except InvalidCommand as exc:  # accepts() said yes; keep the loop alive regardless
            log.error("%s", exc)

    def _abort(self, why: str) -> None:
        if self.packml.accepts(Command.ABORT):
            self.packml.command(Command.ABORT, why)

    def _present_conditions(self) -> set[AlarmCode]:
        i = self._inputs
        present: set[AlarmCode] = set()
        if i is None or not self.status.snapshot().links.get("plc", False):
            present.add(AlarmCode.PLC_LINK_LOST)
        if i is not None and not i.estop_ok:
            present.add(AlarmCode.ESTOP)
        if i is not None and not i.door_closed:
            present.add(AlarmCode.DOOR_OPEN)
        if self._robot_stopped:
            present.add(AlarmCode.ROBOT_PROTECTIVE_STOP)
        return present

    async def _check_robot_stop(self) -> None:
        """Before a clear or reset: is the robot's protective stop still there? (Unknown when
        the robot cannot be asked: then it stays, as any alarm whose condition is not known to
        be gone.)"""
        if not self._robot_stopped or self._robot_safety is None:
            return
        try:
            safety = await asyncio.wait_for(self._robot_safety(), 5.0)
        except (DeviceError, TimeoutError) as exc:
            log.warning("robot safety unknown (%s): the protective stop stays", exc)
            return
        self._robot_stopped = safety.protective_stopped

    def _blocking_conditions(self) -> list[str]:
        return sorted(c.name for c in self._present_conditions())

    # -------------------------------------------------------------- acting states
    async def _act(self, inputs: PlcInputs | None) -> None:
        state = self.packml.state
        if state in (State.ABORTING, State.STOPPING):
            await self._cancel_cycle(f"{state.name.lower()}")
            self._phase = Phase.WAIT_PART
            self.packml.state_complete()
        elif state is State.HOLDING:
            await self._cancel_cycle("held (door opened)", keep_part=True)
            self.packml.state_complete()
        elif state is State.CLEARING:
            self._device_faults.reset()
            await self._check_robot_stop()
            left = self.status.reset_alarms(self._present_conditions())
            if left:
                log.warning("alarms still present after clear: %s", [c.name for c in left])
            self.packml.state_complete()
        elif state is State.RESETTING:
            self._device_faults.reset()
            await self._check_robot_stop()
            self.status.reset_alarms(self._present_conditions())
            self._phase = Phase.WAIT_PART
            self._cycle = None
            self.packml.state_complete()
        elif state is State.STARTING or state is State.UNHOLDING:
            if inputs is not None and not self._blocking_conditions():
                self.packml.state_complete()
        elif state is State.IDLE and self._auto_start and not self.status.snapshot().alarms:
            self._command(Command.START, "auto start")

    def _on_state_change(self, old: State, new: State, why: str) -> None:
        log.info("PackML %s -> %s (%s)", old.name, new.name, why)
        self.status.set_state(new)

    # -------------------------------------------------------------- the part handshake
    async def _handshake(self, inputs: PlcInputs) -> None:
        now = self._clock.now_s()
        cycle = self._cycle
        in_cycle = self._phase in (Phase.INSPECTING, Phase.RESULT_BITS, Phase.RESULT_VALID)
        if (
            in_cycle
            and cycle is not None
            and (not inputs.part_present or inputs.part_serial != cycle.part.serial)
        ):
            await self._part_left(cycle)
            return
        if self._phase is Phase.WAIT_PART:
            if inputs.part_present and inputs.start_request:
                part = PartInfo(serial=inputs.part_serial, recipe_id=inputs.recipe_id)
                self._cycle = _Cycle(part, started_s=now)
                self._cycle.task = asyncio.create_task(
                    self._inspect(part), name=f"inspect-{part.serial}"
                )
                self._set_phase(Phase.INSPECTING)
                log.info("part %d (recipe %d): inspecting", part.serial, part.recipe_id)
        elif self._phase is Phase.INSPECTING:
            cycle = self._cycle
            assert cycle is not None
            if cycle.outcome is None and cycle.task is not None and cycle.task.done():
                cycle.outcome = self._outcome_of(cycle.task)
            if cycle.outcome is not None:
                self._finish(cycle, cycle.outcome)
                self._set_phase(Phase.RESULT_BITS)
        elif self._phase is Phase.RESULT_BITS:
            # Bits were written on the previous scan; raise result_valid only now.
            assert self._cycle is not None
            self._cycle.valid_since_s = now
            self._set_phase(Phase.RESULT_VALID)
        elif self._phase is Phase.RESULT_VALID:
            assert self._cycle is not None
            if inputs.result_ack:
                self._set_phase(Phase.WAIT_PART_OUT)
            elif now - self._cycle.valid_since_s > self._settings.result_ack_timeout_s:
                self.status.raise_alarm(
                    AlarmCode.RESULT_ACK_TIMEOUT,
                    f"PLC has not acknowledged the result of part {self._cycle.part.serial}",
                )
        elif self._phase is Phase.WAIT_PART_OUT and not inputs.part_present:
            self._cycle = None
            self._set_phase(Phase.WAIT_PART)

    async def _part_left(self, cycle: _Cycle) -> None:
        """The line took the part away (its own result timeout, an operator) before the
        handshake ended: the cycle is dropped and the part, if not yet judged, is INCOMPLETE."""
        why = f"part {cycle.part.serial} left the cell before its result was acknowledged"
        self.status.raise_alarm(AlarmCode.PART_LEFT, why)
        log.error("%s (phase %s)", why, self._phase.value)
        if self._phase is Phase.INSPECTING:
            await self._cancel_cycle("the part left the cell")
        self._cycle = None
        self._set_phase(Phase.WAIT_PART)

    async def _inspect(self, part: PartInfo) -> Outcome:
        try:
            return await asyncio.wait_for(
                self._inspector.inspect(part), self._settings.cycle_timeout_s
            )
        except TimeoutError:
            self.status.raise_alarm(AlarmCode.CYCLE_TIMEOUT, f"part {part.serial} timed out")
            return Outcome(
                Verdict.INCOMPLETE, f"inspection timed out after {self._settings.cycle_timeout_s} s"
            )

    @staticmethod
    def _outcome_of(task: asyncio.Task[Outcome]) -> Outcome:
        if task.cancelled():
            return Outcome(Verdict.INCOMPLETE, "inspection cancelled")
        exc = task.exception()
        if exc is not None:
            log.error("inspection failed: %r", exc)
            return Outcome(Verdict.INCOMPLETE, f"inspection failed: {type(exc).__name__}: {exc}")
        return task.result()

    def _finish(self, cycle: _Cycle, outcome: Outcome) -> None:
        now = self._clock.now_s()
        result = PartResult(
            serial=cycle.part.serial,
            recipe_id=cycle.part.recipe_id,
            verdict=outcome.verdict,
            reason=outcome.reason,
            cycle_s=now - cycle.started_s,
            finished_at=now,
            details=dict(outcome.details),
            defects=outcome.defects,
        )
        self.note_links(outcome.links)
        self.status.record_result(result)
        if outcome.protective_stop:
            # the robot stopped itself: the cell stops too, until an engineer has unlocked the
            # robot and an operator clears the alarm (nothing here unlocks or resets it)
            self._robot_stopped = True
            if self.status.raise_alarm(
                AlarmCode.ROBOT_PROTECTIVE_STOP, f"robot protective stop: {outcome.reason}"
            ):
                log.error("robot protective stop (part %d): %s", result.serial, outcome.reason)
            self._abort("robot protective stop")
        self._device_fault(result, outcome)
        log.info("part %d: %s (%s)", result.serial, result.verdict.value, result.reason)

    def _device_fault(self, result: PartResult, outcome: Outcome) -> None:
        """A device's fault that ended a part's cycle: its alarm (cell.device_faults)."""
        code = self._device_faults.note(outcome)
        if code is None:
            return
        why = f"{outcome.device_fault} fault (part {result.serial}): {outcome.reason}"
        if self.status.raise_alarm(code, why):
            log.error("%s", why)
        else:
            log.warning("%s (%d in a row)", why, self._device_faults.in_a_row)
        if self._device_faults.reached():
            log.error("%d parts in a row ended by device faults", self._device_faults.in_a_row)
            self._device_faults.reset()
            self._abort(f"device faults in {self._device_faults.limit:g} parts in a row")

    async def _cancel_cycle(self, why: str, keep_part: bool = False) -> None:
        """Stop an inspection in flight. Its part becomes INCOMPLETE, never OK.

        With ``keep_part`` (hold) the INCOMPLETE result is delivered to the PLC after unhold;
        otherwise (stop, abort) the cycle is dropped and the PLC's own timeout diverts the part.
        """
        cycle = self._cycle
        if cycle is None or self._phase is not Phase.INSPECTING:
            if not keep_part:
                self._cycle = None
            return
        if cycle.task is not None and not cycle.task.done():
            cycle.task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await cycle.task
        cycle.outcome = Outcome(Verdict.INCOMPLETE, f"interrupted: {why}")
        self._finish(cycle, cycle.outcome)
        if keep_part:
            self._set_phase(Phase.RESULT_BITS)
        else:
            self._cycle = None

    def _set_phase(self, phase: Phase) -> None:
        self._phase = phase
        self.status.set_phase(phase.value)
