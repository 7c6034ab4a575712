"""The inspection line's PLC program as a pure, clock-driven scan (no I/O, no sleeping).

The line is an indexing conveyor with one inspection station, a part-present sensor, a door
switch, an e-stop chain and a reject gate in front of two bins. Every scan reads the cell's
outputs (the coils and holding registers the cell last wrote) and updates the PLC's inputs to the
cell. The handshake (docs/plc-register-map.md):

    part indexed in -> part_present; cell_ready & door closed & e-stop ok & result_valid low
    -> start_request; result_valid -> latch result, result_ack; result_valid low -> drop ack and
    start_request; index: part out through the gate (part_present drops), next part in.

Only a clean OK (result_ok alone) reaches the ok bin: NOK, INCOMPLETE, both or neither result
bit, a PLC-side timeout or an e-stop all divert the part to reject, so a fault never turns into
OK. Every part fed gets a :class:`PartRecord` (the ground-truth log).
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from cell.hal import PlcInputs, PlcOutputs, PlcResult

from .parts import CellVerdict, Part, PartRecord


class Phase(StrEnum):
    EMPTY = "empty"  # no part at the station and none to feed (starved)
    INDEXING = "indexing"  # conveyor moving: a part out through the gate and/or the next one in
    WAIT_READY = "wait_ready"  # part present; waiting for the cell (and door, e-stop) to allow
    REQUESTED = "requested"  # start_request high; waiting for result_valid
    ACKED = "acked"  # result latched, result_ack high; waiting for result_valid to drop
    DONE = "done"  # verdict known; waiting for the conveyor to be allowed to move


@dataclass(frozen=True)
class LineConfig:
    """Times are on the line's clock, in seconds."""

    index_s: float = 2.0  # one conveyor index (part out and next part in)
    result_timeout_s: float = 30.0  # start_request -> result_valid, and ack -> result_valid low
    heartbeat_period_s: float = 0.5  # the PLC heartbeat register increments this often
    cell_heartbeat_timeout_s: float = 2.0  # no toggle of the cell's heartbeat coil this long
    reset_pulse_s: float = 0.5  # how long reset_request stays high after the operator's reset
    max_events: int = 1000


def judge(cell: PlcOutputs) -> tuple[CellVerdict, str | None]:
    """The cell's verdict from the result bits (primary) and the last-result register."""
    if cell.result_ok and cell.result_nok:
        return "INVALID", "both result bits"
    if cell.result_ok:
        if cell.last_result in (PlcResult.NONE, PlcResult.OK):
            return "OK", None
        return "INVALID", f"result_ok bit but last_result={cell.last_result.name}"
    if cell.result_nok:  # a cell may flag INCOMPLETE as nok plus the register
        return ("INCOMPLETE" if cell.last_result == PlcResult.INCOMPLETE else "NOK"), None
    if cell.last_result == PlcResult.INCOMPLETE:
        return "INCOMPLETE", None
    return "INVALID", "neither result bit"


class Line:
    """The line logic. Call :meth:`scan` with the clock's time; read :meth:`inputs`."""

    def __init__(self, config: LineConfig | None = None, *, start_s: float = 0.0) -> None:
        self.config = config or LineConfig()
        self.cell = PlcOutputs()  # what the cell last wrote
        self.never_ack = False  # fault: latch results but never raise result_ack
        self.frozen_heartbeat: int | None = None  # fault: the heartbeat register stuck here
        self.estop_ok = True
        self.door_closed = True
        self.halted = False  # after an e-stop, until the operator's reset
        self.phase = Phase.EMPTY
        self.gate = "reject"  # the gate rests on reject: a part that slips by is not passed
        self._t0 = start_s
        self._now = start_s
        self._queue: deque[PartRecord] = deque()
        self._records: list[PartRecord] = []
        self._endless_recipe: int | None = None
        self._serials = itertools.count(1)
        self._station: PartRecord | None = None
        self._outgoing: PartRecord | None = None
        self._incoming: PartRecord | None = None
        self._motion_left_s = 0.0
        self._start_request = False
        self._result_ack = False
        self._reset_until: float | None = None
        self._t_phase = start_s
        self._last_hb: bool | None = None
        self._hb_seen = False
        self._hb_lost = False
        self._t_hb = start_s
        self.events: deque[dict[str, Any]] = deque(maxlen=self.config.max_events)
        self.ok_bin = 0
        self.reject_bin = 0

    # ------------------------------------------------------------------------------- feeding

    def feed(self, parts: Iterable[Part]) -> int:
        """Queue parts at the infeed; returns how many were queued."""
        n = 0
        for part in parts:
            self._queue.append(
                PartRecord(part.serial, part.recipe_id, dict(part.truth), t_fed_s=self._now)
            )
            n += 1
        return n

    def feed_generated(self, count: int, recipe_id: int = 1) -> int:
        """Queue ``count`` parts with consecutive serials and no truth."""
        return self.feed(Part(next(self._serials), recipe_id) for _ in range(count))

    def feed_endless(self, recipe_id: int | None) -> None:
        """Keep the infeed supplied forever with generated parts (None stops it)."""
        self._endless_recipe = recipe_id

    def _next_part(self) -> PartRecord | None:
        if not self._queue and self._endless_recipe is not None:
            self.feed_generated(1, self._endless_recipe)
        if not self._queue:
            return None
        record = self._queue.popleft()
        self._records.append(record)
        return record

    # --------------------------------------------------------------------- operator actions

    def press_estop(self) -> None:
        """The e-stop chain opens: everything stops, a cycle without a result is aborted."""
        if not self.estop_ok:
            return
        self.estop_ok = False
        self.halted = True
        self._event("estop")
        if self.phase in (Phase.REQUESTED, Phase.ACKED):
            part = self._station
            if part is not None and self.phase == Phase.REQUESTED:
                # No acknowledged result yet (never_ack may have latched one): not a clean OK.
                part.reason = "estop" if part.result is None else "estop (not acknowledged)"
            self._start_request = self._result_ack = False
            self._enter(Phase.DONE)

    def release_estop(self) -> None:
        """The e-stop button is pulled out; the line stays halted until a reset."""
        if not self.estop_ok:
            self.estop_ok = True
            self._event("estop_released")

    def open_door(self) -> None:
        if self.door_closed:
            self.door_closed = False
            self._event("door_opened")

    def close_door(self) -> None:
        if not self.door_closed:
            self.door_closed = True
            self._event("door_closed")

    def reset(self) -> None:
        """The operator's reset: a reset_request pulse; it also ends a halt if e-stop is ok."""
        self._reset_until = self._now + self.config.reset_pulse_s
        if self.estop_ok and self.halted:
            self.halted = False
        self._event("reset", halted=self.halted)

    # ------------------------------------------------------------------------------- the scan

    def scan(self, now_s: float) -> None:
        dt = max(0.0, now_s - self._now)
        self._now = now_s
        cell = self.cell
        self._watch_cell_heartbeat(cell.heartbeat)
        if self._reset_until is not None and now_s >= self._reset_until:
            self._reset_until = None
        running = self.estop_ok and not self.halted
        may_move = running and self.door_closed
        timeout = self.config.result_timeout_s
        phase = self.phase
        if phase == Phase.EMPTY:
            if may_move:
                self._start_index()
        elif phase == Phase.INDEXING:
            if may_move:
                self._motion_left_s -= dt
            if self._motion_left_s <= 1e-9:
                self._finish_index()
        elif phase == Phase.WAIT_READY:
            if running and self.door_closed and cell.cell_ready and not cell.result_valid:
                self._start_request = True
                self._part().t_request_s = now_s
                self._enter(Phase.REQUESTED)
        elif phase == Phase.REQUESTED:
            part = self._part()
            if cell.result_valid and part.result is None:
                part.result, part.reason = judge(cell)
                part.t_result_s = now_s
                part.cell_cycle_ms = cell.last_cycle_ms
                if not self.never_ack:
                    self._result_ack = True
                    self._enter(Phase.ACKED)
            if self.phase == Phase.REQUESTED and now_s - self._t_phase > timeout:
                part.reason = "timeout (never acknowledged)" if part.result else "timeout"
                self._start_request = False
                self._event("result_timeout", serial=part.serial)
                self._enter(Phase.DONE)
        elif phase == Phase.ACKED and (not cell.result_valid or now_s - self._t_phase > timeout):
            if cell.result_valid:
                self._event("result_valid_held", serial=self._part().serial)
            self._result_ack = self._start_request = False
            self._enter(Phase.DONE)
        if self.phase == Phase.DONE and may_move:
            self._start_index()

    def _start_index(self) -> None:
        """One index: the station's part (if any) goes out through the gate, the next comes in."""
        outgoing = self._station
        incoming = self._next_part()
        if outgoing is None and incoming is None:
            self._enter(Phase.EMPTY)
            return
        self._outgoing, self._incoming, self._station = outgoing, incoming, None
        if outgoing is not None:
            self.gate = outgoing.goes_to
        self._motion_left_s = self.config.index_s
        self._enter(Phase.INDEXING)

    def _finish_index(self) -> None:
        out = self._outgoing
        if out is not None:
            out.bin = out.goes_to
            out.t_out_s = self._now
            if out.bin == "ok":
                self.ok_bin += 1
            else:
                self.reject_bin += 1
            self._event("binned", serial=out.serial, bin=out.bin)
        self._outgoing = None
        self._station, self._incoming = self._incoming, None
        if self._station is not None:
            self._station.t_in_s = self._now
            self._enter(Phase.WAIT_READY)
        else:
            self._enter(Phase.EMPTY)

    def _part(self) -> PartRecord:
        assert self._station is not None, f"phase {self.phase} without a part at the station"
        return self._station

    def _enter(self, phase: Phase) -> None:
        self.phase = phase
        self._t_phase = self._now

    def _watch_cell_heartbeat(self, beat: bool) -> None:
        """Log when the cell's heartbeat coil stops toggling (only once it has toggled)."""
        if self._last_hb is None:
            self._last_hb = beat
            return
        if beat != self._last_hb:
            self._last_hb = beat
            self._t_hb = self._now
            if not self._hb_seen:
                self._hb_seen = True
                self._event("cell_heartbeat_seen")
            if self._hb_lost:
                self._hb_lost = False
                self._event("cell_heartbeat_back")
        elif (
            self._hb_seen
            and not self._hb_lost
            and self._now - self._t_hb > self.config.cell_heartbeat_timeout_s
        ):
            self._hb_lost = True
            self._event("cell_heartbeat_lost")

    def _event(self, name: str, **fields: Any) -> None:
        self.events.append({"t_s": round(self._now, 6), "event": name, **fields})

    # ------------------------------------------------------------------------------- reading

    @property
    def cell_heartbeat_ok(self) -> bool:
        return self._hb_seen and not self._hb_lost

    @property
    def part_present(self) -> bool:
        return self._station is not None

    @property
    def heartbeat(self) -> int:
        return self.heartbeat_at(self._now)

    def heartbeat_at(self, now_s: float) -> int:
        """The heartbeat register at ``now_s``: a free-running count of the PLC's own clock,
        so a read served between scans is as fresh as the clock (a twin whose scan loop is
        starved by a busy host does not look frozen); stuck where ``frozen_heartbeat`` says."""
        if self.frozen_heartbeat is not None:
            return self.frozen_heartbeat
        return int((max(now_s, self._now) - self._t0) / self.config.heartbeat_period_s) & 0xFFFF

    def freeze_heartbeat(self, frozen: bool = True) -> None:
        """Fault: the PLC's heartbeat stops counting (frozen at its value now) or counts again."""
        self.frozen_heartbeat = self.heartbeat if frozen else None
        self._event("heartbeat_frozen" if frozen else "heartbeat_counting")

    def inputs(self, now_s: float | None = None) -> PlcInputs:
        """What the PLC serves to the cell now (``now_s``: the time of the read, for the
        heartbeat; the rest is the last scan's)."""
        station = self._station
        return PlcInputs(
            part_present=station is not None,
            start_request=self._start_request,
            door_closed=self.door_closed,
            estop_ok=self.estop_ok,
            result_ack=self._result_ack,
            reset_request=self._reset_until is not None,
            recipe_id=station.recipe_id if station else 0,
            part_serial=station.serial if station else 0,
            heartbeat=self.heartbeat if now_s is None else self.heartbeat_at(now_s),
        )

    @property
    def fed(self) -> int:
        return len(self._records) + len(self._queue)

    @property
    def through(self) -> int:
        return self.ok_bin + self.reject_bin

    @property
    def idle(self) -> bool:
        """No part anywhere in the line and none waiting to be fed."""
        return self.phase == Phase.EMPTY and not self._queue and self._endless_recipe is None

    def counters(self) -> dict[str, int]:
        return {
            "fed": self.fed,
            "queued": len(self._queue),
            "ok_bin": self.ok_bin,
            "reject_bin": self.reject_bin,
            "through": self.through,
        }

    def log(self) -> list[dict[str, Any]]:
        """Ground truth for every part fed, in feed order (queued ones last, bin None)."""
        return [r.as_dict() for r in (*self._records, *self._queue)]

    def status(self) -> dict[str, Any]:
        station = self._station
        return {
            "now_s": round(self._now, 6),
            "phase": str(self.phase),
            "conveyor_running": self.phase == Phase.INDEXING
            and self.estop_ok
            and not self.halted
            and self.door_closed,
            "gate": self.gate,
            "station": station.serial if station else None,
            "estop_ok": self.estop_ok,
            "door_closed": self.door_closed,
            "halted": self.halted,
            "endless": self._endless_recipe is not None,
            "never_ack": self.never_ack,
            "cell_heartbeat_ok": self.cell_heartbeat_ok,
            "inputs": _as_dict(self.inputs()),
            "cell": {**_as_dict(self.cell), "last_result": self.cell.last_result.name},
            "counters": self.counters(),
        }


def _as_dict(obj: PlcInputs | PlcOutputs) -> dict[str, Any]:
    return {k: getattr(obj, k) for k in obj.__dataclass_fields__}
