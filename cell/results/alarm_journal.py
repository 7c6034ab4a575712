"""The alarm journal: every alarm occurrence in the ISA-18.2 sense, kept in SQLite
(``DATA/alarms.sqlite``) so the history outlives the controller.

One row per occurrence: its code, name, priority and text, when it was raised, when and by whom
it was acknowledged, when and how it cleared (``reset``: an operator's reset found the condition
gone; ``restart``: the controller that held it ended, see :meth:`AlarmJournal.end_previous_run`).
Its state follows from those columns (:attr:`JournalEntry.state`); an occurrence is *closed* when
it is both cleared and acknowledged.

The status store (:class:`cell.status.CellStatus`) is the one writer and the one reader the faces
use: it decides when an alarm is raised, acknowledged or cleared and writes it here at once. This
module knows nothing of alarm codes' meaning (it stores plain values), so the status store can
import it without a cycle.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_DDL = """
CREATE TABLE IF NOT EXISTS alarms (
    id INTEGER PRIMARY KEY,
    code INTEGER NOT NULL,
    name TEXT NOT NULL,
    priority INTEGER NOT NULL,
    text TEXT NOT NULL,
    raised_at REAL NOT NULL,
    acknowledged_at REAL,
    acknowledged_by TEXT,
    cleared_at REAL,
    cleared_by TEXT
);
CREATE INDEX IF NOT EXISTS alarms_raised ON alarms(raised_at);
CREATE INDEX IF NOT EXISTS alarms_open ON alarms(cleared_at, acknowledged_at);
"""
_COLUMNS = (
    "id, code, name, priority, text, raised_at, acknowledged_at, acknowledged_by, cleared_at, "
    "cleared_by"
)
STATES = ("active_unack", "active_ack", "cleared_unack", "cleared_ack")
CLEARED_BY = ("reset", "restart")


@dataclass(frozen=True)
class JournalEntry:
    id: int
    code: int
    name: str
    priority: int
    text: str
    raised_at: float
    acknowledged_at: float | None = None
    acknowledged_by: str | None = None
    cleared_at: float | None = None
    cleared_by: str | None = None

    @property
    def state(self) -> str:
        """``active_unack``, ``active_ack``, ``cleared_unack`` or ``cleared_ack`` (closed)."""
        acked = self.acknowledged_at is not None
        if self.cleared_at is None:
            return "active_ack" if acked else "active_unack"
        return "cleared_ack" if acked else "cleared_unack"

    @property
    def closed(self) -> bool:
        return self.cleared_at is not None and self.acknowledged_at is not None

    @classmethod
    def from_row(cls, row: Sequence[Any]) -> JournalEntry:
        return cls(*row)


class AlarmJournal:
    """``AlarmJournal(path)`` on a file, ``AlarmJournal()`` in memory (a status store without a
    data folder: tests, benchmarks). Safe to call from any thread (one connection, one lock)."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._conn: sqlite3.Connection | None = None
        self._connect()

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(
            ":memory:" if self.path is None else str(self.path),
            check_same_thread=False,
            isolation_level=None,  # autocommit: each change is one statement, durable at once
            timeout=5.0,
        )
        if self.path is not None:
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
        db.executescript(_DDL)
        self._conn = db
        return db

    @property
    def _db(self) -> sqlite3.Connection:
        # A journal used after close() opens its file again: an alarm is never dropped.
        return self._conn if self._conn is not None else self._connect()

    @classmethod
    def in_data_dir(cls, data_dir: str | Path) -> AlarmJournal:
        return cls(Path(data_dir) / "alarms.sqlite")

    def close(self) -> None:
        """Close the file (an in-memory journal keeps its rows: there is nothing to close)."""
        with self._lock:
            if self.path is not None and self._conn is not None:
                self._conn.close()
                self._conn = None

    # ------------------------------------------------------------------ writing
    def raised(self, code: int, name: str, priority: int, text: str, at: float) -> JournalEntry:
        with self._lock:
            cur = self._db.execute(
                "INSERT INTO alarms (code, name, priority, text, raised_at) VALUES (?, ?, ?, ?, ?)",
                (code, name, priority, text, at),
            )
            assert cur.lastrowid is not None
            return self.get(cur.lastrowid)

    def acknowledged(self, entry_id: int, at: float, by: str) -> JournalEntry:
        """Record the first acknowledgement (a second one changes nothing)."""
        with self._lock:
            self._db.execute(
                "UPDATE alarms SET acknowledged_at = ?, acknowledged_by = ? "
                "WHERE id = ? AND acknowledged_at IS NULL",
                (at, by, entry_id),
            )
            return self.get(entry_id)

    def cleared(self, entry_id: int, at: float, how: str = "reset") -> JournalEntry:
        if how not in CLEARED_BY:
            raise ValueError(f"cleared by {how!r}: one of {', '.join(CLEARED_BY)}")
        with self._lock:
            self._db.execute(
                "UPDATE alarms SET cleared_at = ?, cleared_by = ? "
                "WHERE id = ? AND cleared_at IS NULL",
                (at, how, entry_id),
            )
            return self.get(entry_id)

    def end_previous_run(self, at: float) -> list[JournalEntry]:
        """A new controller starts on this journal: the occurrences an earlier one left active
        ended with it (``cleared_by='restart'`` at ``at``; whether the condition is still there
        is for the new run to find, and it raises a new occurrence if so). Unacknowledged ones
        stay open, to be acknowledged. One controller per data folder."""
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_COLUMNS} FROM alarms WHERE cleared_at IS NULL ORDER BY id"
            ).fetchall()
            self._db.execute(
                "UPDATE alarms SET cleared_at = ?, cleared_by = 'restart' WHERE cleared_at IS NULL",
                (at,),
            )
            return [self.get(r[0]) for r in rows]

    # ------------------------------------------------------------------ reading
    def get(self, entry_id: int) -> JournalEntry:
        with self._lock:
            row = self._db.execute(
                f"SELECT {_COLUMNS} FROM alarms WHERE id = ?", (entry_id,)
            ).fetchone()
        if row is None:
            raise KeyError(f"no alarm occurrence {entry_id} in the journal")
        return JournalEntry.from_row(row)

    def open_entries(self) -> list[JournalEntry]:
        """Every occurrence not closed (active, or cleared and not yet acknowledged)."""
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_COLUMNS} FROM alarms "
                "WHERE cleared_at IS NULL OR acknowledged_at IS NULL ORDER BY id"
            ).fetchall()
        return [JournalEntry.from_row(r) for r in rows]

    def search(
        self,
        text: str = "",
        state: str | None = None,
        since: float | None = None,
        until: float | None = None,
        code: int | None = None,
        limit: int = 200,
    ) -> list[JournalEntry]:
        """Occurrences, newest raised first: ``text`` in the name, text or acknowledger (case
        does not matter), in ``state``, raised within [``since``, ``until``], with ``code``."""
        if state is not None and state not in STATES:
            raise ValueError(f"state must be one of {', '.join(STATES)}")
        where: list[str] = []
        args: list[Any] = []
        if text:
            where.append(
                "(instr(lower(name), ?) OR instr(lower(text), ?) "
                "OR instr(lower(coalesce(acknowledged_by, '')), ?))"
            )
            args += [text.lower()] * 3
        if state is not None:
            where.append(
                {
                    "active_unack": "cleared_at IS NULL AND acknowledged_at IS NULL",
                    "active_ack": "cleared_at IS NULL AND acknowledged_at IS NOT NULL",
                    "cleared_unack": "cleared_at IS NOT NULL AND acknowledged_at IS NULL",
                    "cleared_ack": "cleared_at IS NOT NULL AND acknowledged_at IS NOT NULL",
                }[state]
            )
        if since is not None:
            where.append("raised_at >= ?")
            args.append(since)
        if until is not None:
            where.append("raised_at <= ?")
            args.append(until)
        if code is not None:
            where.append("code = ?")
            args.append(code)
        sql = f"SELECT {_COLUMNS} FROM alarms"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY raised_at DESC, id DESC LIMIT ?"
        args.append(max(0, int(limit)))
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        return [JournalEntry.from_row(r) for r in rows]
