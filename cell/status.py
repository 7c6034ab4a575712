"""The one source of truth for the cell's state, counters, alarms and last result.

The PLC mirror, the CLI and (later) the HMI and OPC UA face all read this store, and only the
controller writes it. Every change notifies subscribers with a fresh immutable
:class:`StatusSnapshot`, which is also what gets serialised (``to_dict``) for logs and the HMI.

Alarms latch: a raised alarm stays active until the operator resets it *and* its condition is
gone (:meth:`CellStatus.reset_alarms` with the set of conditions still present).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from enum import IntEnum, StrEnum
from typing import TYPE_CHECKING, Any

from cell.packml import State

if TYPE_CHECKING:  # cell.cycle imports Verdict from here
    from cell.cycle import Defect


class Verdict(StrEnum):
    OK = "OK"
    NOK = "NOK"
    INCOMPLETE = "INCOMPLETE"


class AlarmCode(IntEnum):
    """Alarm codes, as written to holding register 9 (0 = none). Lower code = more severe."""

    ESTOP = 1
    PLC_LINK_LOST = 2
    ROBOT_PROTECTIVE_STOP = 3
    DOOR_OPEN = 4
    ROBOT_FAULT = 5
    CAMERA_FAULT = 6
    SCREEN_FAULT = 7
    CYCLE_TIMEOUT = 8
    RESULT_ACK_TIMEOUT = 9
    PLC_HEARTBEAT_LOST = 10
    RECIPE_ERROR = 11
    PART_LEFT = 12


@dataclass(frozen=True)
class Alarm:
    code: AlarmCode
    text: str
    raised_at: float
    acknowledged: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "code": int(self.code),
            "name": self.code.name,
            "text": self.text,
            "raised_at": self.raised_at,
            "acknowledged": self.acknowledged,
        }


@dataclass(frozen=True)
class PartResult:
    """The outcome of one part's cycle."""

    serial: int
    recipe_id: int
    verdict: Verdict
    reason: str
    cycle_s: float
    finished_at: float
    details: dict[str, Any] = field(default_factory=dict)
    defects: tuple[Defect, ...] = ()  # the distinct defects, where on the part each lies


@dataclass(frozen=True)
class Counters:
    inspected: int = 0
    ok: int = 0
    nok: int = 0
    incomplete: int = 0


@dataclass(frozen=True)
class StatusSnapshot:
    state: State
    counters: Counters
    alarms: tuple[Alarm, ...]
    last_result: PartResult | None
    links: dict[str, bool]
    cycle_phase: str
    updated_at: float

    @property
    def alarm_active(self) -> bool:
        return bool(self.alarms)

    @property
    def top_alarm(self) -> Alarm | None:
        return min(self.alarms, key=lambda a: int(a.code)) if self.alarms else None

    def to_dict(self) -> dict[str, Any]:
        last = None
        if self.last_result is not None:
            last = asdict(self.last_result)
            last["verdict"] = self.last_result.verdict.value
        return {
            "state": self.state.name,
            "state_number": int(self.state),
            "counters": asdict(self.counters),
            "alarms": [a.to_dict() for a in self.alarms],
            "last_result": last,
            "links": dict(self.links),
            "cycle_phase": self.cycle_phase,
            "updated_at": self.updated_at,
        }


Subscriber = Callable[[StatusSnapshot], None]


class CellStatus:
    """The mutable store behind the snapshots. Only the controller calls the mutators."""

    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self._clock = clock
        self._state = State.STOPPED
        self._counters = Counters()
        self._alarms: dict[AlarmCode, Alarm] = {}
        self._last: PartResult | None = None
        self._links: dict[str, bool] = {}
        self._phase = "idle"
        self._subscribers: list[Subscriber] = []
        self.history: list[PartResult] = []

    # ------------------------------------------------------------------ reading
    def snapshot(self) -> StatusSnapshot:
        return StatusSnapshot(
            state=self._state,
            counters=self._counters,
            alarms=tuple(sorted(self._alarms.values(), key=lambda a: int(a.code))),
            last_result=self._last,
            links=dict(self._links),
            cycle_phase=self._phase,
            updated_at=self._clock(),
        )

    def subscribe(self, subscriber: Subscriber) -> Callable[[], None]:
        """Call ``subscriber`` on every change; returns a function that unsubscribes."""
        self._subscribers.append(subscriber)
        return lambda: self._subscribers.remove(subscriber)

    def has_alarm(self, code: AlarmCode) -> bool:
        return code in self._alarms

    # ------------------------------------------------------------------ writing
    def set_state(self, state: State) -> None:
        if state != self._state:
            self._state = state
            self._notify()

    def set_phase(self, phase: str) -> None:
        if phase != self._phase:
            self._phase = phase
            self._notify()

    def set_link(self, device: str, up: bool) -> None:
        if self._links.get(device) != up:
            self._links[device] = up
            self._notify()

    def raise_alarm(self, code: AlarmCode, text: str) -> bool:
        """Raise (latch) an alarm; returns True if it was not active before."""
        if code in self._alarms:
            return False
        self._alarms[code] = Alarm(code, text, self._clock())
        self._notify()
        return True

    def acknowledge(self, codes: Iterable[AlarmCode] | None = None) -> None:
        """The operator has seen these alarms (all if None); they stay until reset."""
        for code in list(self._alarms) if codes is None else codes:
            if code in self._alarms:
                self._alarms[code] = replace(self._alarms[code], acknowledged=True)
        self._notify()

    def reset_alarms(self, still_present: Iterable[AlarmCode] = ()) -> list[AlarmCode]:
        """The operator's reset: clear every alarm whose condition is gone; return those left."""
        keep = set(still_present)
        for code in [c for c in self._alarms if c not in keep]:
            del self._alarms[code]
        self._notify()
        return sorted(self._alarms)

    def record_result(self, result: PartResult) -> None:
        c = self._counters
        self._counters = Counters(
            inspected=c.inspected + 1,
            ok=c.ok + (result.verdict is Verdict.OK),
            nok=c.nok + (result.verdict is Verdict.NOK),
            incomplete=c.incomplete + (result.verdict is Verdict.INCOMPLETE),
        )
        self._last = result
        self.history.append(result)
        self._notify()

    def _notify(self) -> None:
        snap = self.snapshot()
        for subscriber in list(self._subscribers):
            subscriber(snap)
