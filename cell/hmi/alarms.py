"""The alarms as the HMI shows them, read from the status store (never kept here): the open ones
(active, and cleared but unacknowledged) from its snapshot, the history from its persistent
journal (``CellStatus.alarm_history``, ``DATA/alarms.sqlite``), so what the HMI, the OPC UA face
and ``cell ctl`` show is one record, across restarts."""

from __future__ import annotations

from typing import Any

from cell.status import PRIORITY_NAMES, Alarm, CellStatus, StatusSnapshot, priority_of

__all__ = ["PRIORITY_NAMES", "alarm_dict", "history", "open_alarms", "priority_of"]


def alarm_dict(alarm: Alarm) -> dict[str, Any]:
    return alarm.to_dict()


def open_alarms(snap: StatusSnapshot) -> list[dict[str, Any]]:
    """Active and cleared-unacknowledged alarms, most severe first, then newest."""
    return [alarm_dict(a) for a in snap.open_alarms]


def history(
    status: CellStatus,
    search: str = "",
    state: str | None = None,
    since: float | None = None,
    until: float | None = None,
    limit: int = 200,
) -> list[dict[str, Any]]:
    """Every occurrence in the journal matching the search, newest first (a bad ``state`` is a
    ValueError)."""
    return [alarm_dict(a) for a in status.alarm_history(search, state, since, until, None, limit)]
