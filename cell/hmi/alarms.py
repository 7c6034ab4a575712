"""The HMI's alarm journal in the ISA-18.2 sense, derived from the status store's snapshots.

The status store holds the *active* alarms (acknowledged or not); an alarm leaves it when a reset
finds its condition gone. The journal adds what an operator needs beside that and the store does
not keep: who acknowledged and when, the priority, alarms that cleared before anyone
acknowledged them (``cleared_unack``), and a searchable history. It never decides whether an
alarm is active: that is the store's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from cell.status import AlarmCode, StatusSnapshot

_PRIORITY: dict[AlarmCode, int] = {  # 1 = urgent (safety, lost control), 2 = high, 3 = medium
    AlarmCode.ESTOP: 1,
    AlarmCode.PLC_LINK_LOST: 1,
    AlarmCode.ROBOT_PROTECTIVE_STOP: 1,
    AlarmCode.DOOR_OPEN: 2,
    AlarmCode.ROBOT_FAULT: 2,
    AlarmCode.CAMERA_FAULT: 2,
    AlarmCode.SCREEN_FAULT: 2,
    AlarmCode.PLC_HEARTBEAT_LOST: 2,
    AlarmCode.CYCLE_TIMEOUT: 3,
    AlarmCode.RESULT_ACK_TIMEOUT: 3,
    AlarmCode.RECIPE_ERROR: 3,
    AlarmCode.PART_LEFT: 3,
}
PRIORITY_NAMES = {1: "urgent", 2: "high", 3: "medium"}


def priority_of(code: AlarmCode) -> int:
    return _PRIORITY.get(code, 3)


@dataclass
class AlarmEntry:
    code: int
    name: str
    text: str
    priority: int
    raised_at: float
    acknowledged_at: float | None = None
    acknowledged_by: str | None = None
    cleared_at: float | None = None

    @property
    def state(self) -> str:
        if self.cleared_at is None:
            return "active_ack" if self.acknowledged_at is not None else "active_unack"
        return "cleared_ack" if self.acknowledged_at is not None else "cleared_unack"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["state"] = self.state
        d["priority_name"] = PRIORITY_NAMES[self.priority]
        return d


class AlarmJournal:
    """Follows the snapshots; :meth:`update` is the status subscriber (cheap: it runs inside the
    scan)."""

    def __init__(self, clock: Callable[[], float] = time.time, keep: int = 1000) -> None:
        self._clock = clock
        self._keep = keep
        self._open: dict[int, AlarmEntry] = {}  # active, or cleared but unacknowledged
        self.history: list[AlarmEntry] = []  # every entry, oldest first (bounded)

    def update(self, snap: StatusSnapshot) -> None:
        now = self._clock()
        active = {int(a.code): a for a in snap.alarms}
        for code, a in active.items():
            entry = self._open.get(code)
            if entry is None or entry.cleared_at is not None:
                entry = AlarmEntry(code, a.code.name, a.text, priority_of(a.code), a.raised_at)
                self._open[code] = entry
                self.history.append(entry)
                del self.history[: max(0, len(self.history) - self._keep)]
            if a.acknowledged and entry.acknowledged_at is None:
                entry.acknowledged_at, entry.acknowledged_by = now, "(elsewhere)"
        for code, entry in list(self._open.items()):
            if code not in active and entry.cleared_at is None:
                entry.cleared_at = now
            if entry.cleared_at is not None and entry.acknowledged_at is not None:
                del self._open[code]

    def acknowledged(self, code: int, by: str) -> AlarmEntry | None:
        """Record an operator's acknowledgement; returns the entry (None: no such open alarm).
        Call it before telling the status store, so the store's change is not taken for an
        acknowledgement made elsewhere (``cell ctl``)."""
        entry = self._open.get(code)
        if entry is None:
            return None
        if entry.acknowledged_at is None:
            entry.acknowledged_at, entry.acknowledged_by = self._clock(), by
        if entry.cleared_at is not None:
            del self._open[code]
        return entry

    def is_open(self, code: int) -> bool:
        return code in self._open

    def open_entries(self) -> list[AlarmEntry]:
        """Active and cleared-unacknowledged alarms, most severe first, then newest."""
        return sorted(self._open.values(), key=lambda e: (e.priority, e.code, -e.raised_at))

    def search(self, text: str = "", last: int = 200) -> list[AlarmEntry]:
        needle = text.lower()
        hits = [e for e in reversed(self.history) if needle in f"{e.name} {e.text}".lower()]
        return hits[:last]
