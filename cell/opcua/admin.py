"""The OPC 30050 Admin figures the cell can give honestly: time in each state and mode (whole
seconds, PackTags' unit), the production counts as PackMLCountDataType, the stop reason and the
active alarms as PackMLAlarmDataType.

Times start when the OPC UA face starts (the cell has no separate admin reset: its counters also
start with the process), so ``AccTimeSinceReset`` is the time since then. The cell has one unit
mode (Produce), so only that row of the [mode][state] arrays ever counts.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

from asyncua import ua

from cell.hmi.alarms import priority_of
from cell.packml import State
from cell.status import Alarm, CellStatus, PartResult, StatusSnapshot

log = logging.getLogger(__name__)

MODES = 4  # ProductionMaintenanceModeEnum: 0 Invalid, 1 Produce, 2 Maintenance, 3 Manual
PRODUCE = 1
STATES = max(State) + 1  # PackTags state numbers 0..17 index the state dimension

# UNECE Rec 20 "H87" (piece), encoded as OPC UA Part 8 says (the code's bytes as one integer).
_UNECE = "http://www.opcfoundation.org/UA/units/un/cefact"


def _unit(code: str, name: str) -> ua.EUInformation:
    unit_id = 0
    for ch in code:
        unit_id = (unit_id << 8) | ord(ch)
    return ua.EUInformation(NamespaceUri=_UNECE, UnitId=unit_id, DisplayName=ua.LocalizedText(name))


PIECES = _unit("H87", "pcs")
SECONDS = _unit("SEC", "s")
_NULL_TIME = datetime(1601, 1, 1, tzinfo=UTC)  # OPC UA's "no time"
HISTORY = 20  # Admin.AlarmHistory: the journal's newest occurrences (AlarmHistoryExtent)


class StateClock:
    """Seconds spent in each (mode, state), from a monotonic clock."""

    def __init__(self, state: State, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._start = clock()
        self._state = state
        self._since = self._start
        self._acc = [[0.0] * STATES for _ in range(MODES)]

    def enter(self, state: State) -> None:
        if state is self._state:
            return
        now = self._clock()
        self._acc[PRODUCE][int(self._state)] += now - self._since
        self._state, self._since = state, now

    def figures(self) -> dict[str, Any]:
        """StateCurrentTime, StateCumulativeTime (Int32[mode][state]), ModeCurrentTime,
        ModeCumulativeTime (Int32[mode]) and AccTimeSinceReset, in whole seconds."""
        now = self._clock()
        in_state = now - self._since
        current = [[0] * STATES for _ in range(MODES)]
        current[PRODUCE][int(self._state)] = int(in_state)
        cumulative = [[int(t) for t in row] for row in self._acc]
        cumulative[PRODUCE][int(self._state)] = int(self._acc[PRODUCE][int(self._state)] + in_state)
        mode = [0] * MODES
        mode[PRODUCE] = int(now - self._start)
        return {
            "StateCurrentTime": current,
            "StateCumulativeTime": cumulative,
            "ModeCurrentTime": mode,
            "ModeCumulativeTime": list(mode),
            "AccTimeSinceReset": int(now - self._start),
        }


def counts(figures: dict[str, Any], classes: Any) -> dict[str, list[Any]]:
    """ProdProcessedCount, ProdDefectiveCount (one entry per reason: NOK found a defect,
    INCOMPLETE could not judge) and ProdConsumedCount (parts the cell took in: every part it
    takes in is judged, so it equals the processed count once the part in the cell is done).
    Count and AccCount are the same: both count since the cell started."""
    make = classes.PackMLCountDataType

    def c(ident: int, name: str, n: int) -> Any:
        return make(ID=ident, Name=name, Unit=PIECES, Count=int(n), AccCount=int(n))

    return {
        "ProdProcessedCount": [c(1, "judged", figures["processed"])],
        "ProdDefectiveCount": [
            c(1, "NOK", figures["nok"]),
            c(2, "INCOMPLETE", figures["incomplete"]),
        ],
        "ProdConsumedCount": [c(1, "parts in", figures["processed"])],
    }


def alarm_record(alarm: Alarm | None, acked_at: float | None) -> Any:
    """A PackMLAlarmDataType: ID the alarm code, Category its HMI priority, Trigger whether it
    is active (still, for a journal entry); None: the empty record (no stop reason)."""
    make = ua.PackMLAlarmDataType  # type: ignore[attr-defined]  # made by the nodeset import
    if alarm is None:
        return make(
            ID=0,
            Value=0,
            Message="",
            Category=0,
            DateTime=_NULL_TIME,
            AckDateTime=_NULL_TIME,
            Trigger=False,
        )
    return make(
        ID=int(alarm.code),
        Value=0,
        Message=alarm.text,
        Category=priority_of(alarm.code),
        DateTime=datetime.fromtimestamp(alarm.raised_at, UTC),
        AckDateTime=_NULL_TIME if acked_at is None else datetime.fromtimestamp(acked_at, UTC),
        Trigger=bool(getattr(alarm, "active", True)),
    )


def alarm_records(snap: StatusSnapshot) -> tuple[Any, list[Any]]:
    """Admin.StopReason (the most severe active alarm) and Admin.Alarm (every active one)."""
    top = snap.top_alarm
    stop = alarm_record(top, None if top is None else _acked_at(top))
    return stop, [alarm_record(a, _acked_at(a)) for a in snap.alarms]


def _acked_at(alarm: Alarm) -> float | None:
    at = getattr(alarm, "acknowledged_at", None)
    return at  # None: the store does not say (the null date is served)


def recipe_of(snap: StatusSnapshot) -> tuple[int, str, str] | None:
    """(id, name, version) of the recipe the PLC asks for, as the status store has it with the
    recipe book's name and version; before the PLC has asked, the last part's recipe id (name
    and version as its result says, empty where it does not)."""
    ref = getattr(snap, "recipe", None)
    if ref is not None:
        name = "" if ref.name is None else str(ref.name)
        return int(ref.id), name, "" if ref.version is None else str(ref.version)
    last = snap.last_result
    if last is None:
        return None
    return int(last.recipe_id), str(last.details.get("recipe_name") or ""), recipe_version(last)


def recipe_version(result: PartResult) -> str:
    """The recipe's version as the part's result carries it (a field of its own where the
    store has one, else the engine's details; empty where neither says)."""
    version = getattr(result, "recipe_version", None)
    if version is None:
        version = result.details.get("recipe_version")
    return "" if version is None else str(version)


class AlarmHistory:
    """Admin.AlarmHistory: the journal's newest occurrences (across restarts), read again only
    when an open alarm changed."""

    def __init__(self) -> None:
        self._key: tuple[Any, ...] | None = None

    def records(self, snap: StatusSnapshot, status: CellStatus) -> list[Any] | None:
        """The records, or None: nothing changed (or a journal that cannot be read, logged;
        the last history stays served)."""
        key = tuple((a.code, a.raised_at, a.acknowledged, a.active) for a in snap.open_alarms)
        if key == self._key:
            return None
        self._key = key
        try:
            history = status.alarm_history(limit=HISTORY)
        except Exception:
            log.exception("OPC UA: the alarm journal could not be read")
            return None
        return [alarm_record(a, a.acknowledged_at) for a in history]
