"""The results store: SQLite (WAL) for parts, captures, defects and verdicts, images beside it.

Crash rule: a part's row is written when its cycle *starts* (verdict NULL = in progress) and
completed in one transaction when it ends. On opening, :meth:`ResultStore.recover` marks every
part still in progress INCOMPLETE with the reason, so after any crash each record is either
complete or INCOMPLETE — never silently missing or OK. Images are written to a temporary name
and renamed, so a PNG on disk is always whole.

One writer: the controller that opens a store holds an exclusive ``flock`` on ``writer.lock``
for as long as it is open (the kernel drops it when the process dies, however it dies). Only the
holder may recover, so a reader (``cell results`` during a shift) never marks a live cycle
INCOMPLETE; :meth:`ResultStore.open_for_reading` recovers when no writer is alive and otherwise
opens the database read-only.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import os
import sqlite3
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cell.cycle import CaptureOutcome, Defect
from cell.status import Verdict

SCHEMA_VERSION = 1

_DDL = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS parts (
    id INTEGER PRIMARY KEY,
    serial INTEGER NOT NULL,
    recipe_id INTEGER NOT NULL,
    recipe_name TEXT,
    recipe_version INTEGER,
    golden_version TEXT,
    started_at REAL NOT NULL,
    finished_at REAL,
    verdict TEXT CHECK (verdict IN ('OK', 'NOK', 'INCOMPLETE')),
    reason TEXT,
    cycle_s REAL,
    timings TEXT
);
CREATE INDEX IF NOT EXISTS parts_serial ON parts(serial);
CREATE TABLE IF NOT EXISTS captures (
    id INTEGER PRIMARY KEY,
    part_id INTEGER NOT NULL REFERENCES parts(id),
    idx INTEGER NOT NULL,
    yaw_deg REAL, pitch_deg REAL,
    image_path TEXT, overlay_path TEXT,
    dx_px REAL, dy_px REAL, quality REAL,
    outcome TEXT, reason TEXT,
    timings TEXT
);
CREATE TABLE IF NOT EXISTS defects (
    id INTEGER PRIMARY KEY,
    part_id INTEGER NOT NULL REFERENCES parts(id),
    capture_id INTEGER REFERENCES captures(id),
    polarity TEXT, area_px INTEGER, contrast_dn REAL,
    x_px REAL, y_px REAL,
    x_mm REAL, y_mm REAL, z_mm REAL,
    merged_into INTEGER REFERENCES defects(id)
);
"""


@dataclass(frozen=True)
class PartRow:
    id: int
    serial: int
    recipe_id: int
    recipe_name: str | None
    recipe_version: int | None
    golden_version: str | None
    started_at: float
    finished_at: float | None
    verdict: Verdict | None
    reason: str | None
    cycle_s: float | None
    timings: str | None

    @classmethod
    def from_row(cls, row: Sequence[Any]) -> PartRow:
        values = list(row)
        values[8] = None if values[8] is None else Verdict(values[8])
        return cls(*values)


@dataclass(frozen=True)
class CaptureRow:
    """One stored capture (``captures`` table; ``index`` is its column ``idx``)."""

    id: int
    part_id: int
    index: int
    yaw_deg: float | None
    pitch_deg: float | None
    image_path: str | None
    overlay_path: str | None
    dx_px: float | None
    dy_px: float | None
    quality: float | None
    outcome: CaptureOutcome | None
    reason: str | None
    timings: str | None

    @classmethod
    def from_row(cls, row: Sequence[Any]) -> CaptureRow:
        values = list(row)
        values[10] = None if values[10] is None else CaptureOutcome(values[10])
        return cls(*values)

    def timings_dict(self) -> dict[str, float]:
        return dict(json.loads(self.timings or "{}"))


@dataclass(frozen=True)
class DefectRow:
    """One stored defect; ``merged_into`` is the row id of the defect it repeats."""

    id: int
    part_id: int
    capture_id: int | None
    polarity: str | None
    area_px: int | None
    contrast_dn: float | None
    x_px: float | None
    y_px: float | None
    x_mm: float | None
    y_mm: float | None
    z_mm: float | None
    merged_into: int | None

    @property
    def point_mm(self) -> tuple[float, float, float] | None:
        if self.x_mm is None or self.y_mm is None or self.z_mm is None:
            return None
        return (self.x_mm, self.y_mm, self.z_mm)


class StoreBusy(RuntimeError):
    """Another live process holds the store's writer lock."""


class ResultStore:
    """One store per cell: ``DIR/results.sqlite`` and ``DIR/images/``."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)
        self._db: sqlite3.Connection | None = None
        self._writer_fd: int | None = None
        self.read_only = False
        # The engine writes from worker threads and the event loop alike: one connection shared
        # across threads, every transaction under this lock.
        self._lock = threading.RLock()

    # ----------------------------------------------------------------- lifecycle
    def open(self, lock_wait_s: float = 5.0) -> list[int]:
        """Open as the store's one writer (creating it if needed) and recover; returns the ids
        of recovered parts. :class:`StoreBusy` when another live process holds the writer lock
        after ``lock_wait_s`` (a ``cell results`` listing holds it only for a moment)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "images").mkdir(exist_ok=True)
        deadline = time.monotonic() + lock_wait_s
        while not self._take_writer_lock():
            if time.monotonic() >= deadline:
                raise StoreBusy(f"another process is writing to the result store {self.dir}")
            time.sleep(0.1)
        try:
            self._connect_writer()
            return self.recover()
        except BaseException:
            self.close()
            raise

    def open_for_reading(self) -> list[int]:
        """Open to read: as the writer (recovering what a dead controller left in progress) when
        no writer is alive, otherwise read-only so a live cycle is left alone. Returns the ids
        of recovered parts (none when read-only)."""
        if not (self.dir / "results.sqlite").exists():
            raise FileNotFoundError(self.dir / "results.sqlite")
        if self._take_writer_lock():
            try:
                self._connect_writer()
                return self.recover()
            except BaseException:
                self.close()
                raise
        uri = (self.dir / "results.sqlite").resolve().as_uri() + "?mode=ro"
        self._db = sqlite3.connect(
            uri, uri=True, isolation_level=None, timeout=10, check_same_thread=False
        )
        self.read_only = True
        return []

    def _take_writer_lock(self) -> bool:
        try:
            fd = os.open(self.dir / "writer.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except PermissionError:  # a store on read-only media: nobody can be writing to it
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self._writer_fd = fd
        return True

    def _connect_writer(self) -> None:
        db = sqlite3.connect(
            self.dir / "results.sqlite", isolation_level=None, timeout=10, check_same_thread=False
        )
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")  # a finished verdict survives power loss
        db.execute("PRAGMA foreign_keys=ON")
        db.executescript(_DDL)
        db.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
            (str(SCHEMA_VERSION),),
        )
        self._db = db

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None
        if self._writer_fd is not None:
            os.close(self._writer_fd)  # releases the flock
            self._writer_fd = None
        self.read_only = False

    def __enter__(self) -> ResultStore:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def db(self) -> sqlite3.Connection:
        if self._db is None:
            raise RuntimeError("result store is not open")
        return self._db

    def recover(self) -> list[int]:
        """Mark every part left in progress INCOMPLETE (saying how many of its captures were
        stored) and delete half-written PNGs. Only the writer may do this."""
        if self._writer_fd is None:
            raise RuntimeError("only the store's writer may recover it")
        with self._tx():
            rows = self.db.execute(
                "SELECT p.id, COUNT(c.id) FROM parts p LEFT JOIN captures c ON c.part_id = p.id"
                " WHERE p.verdict IS NULL GROUP BY p.id"
            ).fetchall()
            now = time.time()
            for pid, stored in rows:
                self.db.execute(
                    "UPDATE parts SET verdict='INCOMPLETE', finished_at=?, reason=? WHERE id=?",
                    (
                        now,
                        "controller stopped during the cycle (recovered at start-up; "
                        f"{stored} capture(s) stored)",
                        pid,
                    ),
                )
        for tmp in (self.dir / "images").glob("*/*.tmp.png"):
            with contextlib.suppress(OSError):
                tmp.unlink()
        return [int(r[0]) for r in rows]

    # ----------------------------------------------------------------- writing
    def begin_part(
        self,
        serial: int,
        recipe_id: int,
        recipe_name: str | None = None,
        recipe_version: int | None = None,
        golden_version: str | None = None,
    ) -> int:
        with self._tx():
            cur = self.db.execute(
                "INSERT INTO parts(serial, recipe_id, recipe_name, recipe_version, golden_version,"
                " started_at) VALUES (?, ?, ?, ?, ?, ?)",
                (serial, recipe_id, recipe_name, recipe_version, golden_version, time.time()),
            )
        return int(cur.lastrowid or 0)

    def save_image(self, part_id: int, name: str, image: np.ndarray) -> str:
        """Write a PNG under images/PART/ atomically; returns its path relative to the store."""
        rel = Path("images") / f"{part_id:08d}" / f"{name}.png"
        path = self.dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp.png")
        bgr = image[..., ::-1] if image.ndim == 3 and image.shape[2] == 3 else image
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(bgr)):
            raise OSError(f"could not write {tmp}")
        tmp.replace(path)
        return str(rel)

    def add_capture(
        self,
        part_id: int,
        idx: int,
        *,
        yaw_deg: float,
        pitch_deg: float,
        image_path: str | None,
        overlay_path: str | None,
        dx_px: float | None,
        dy_px: float | None,
        quality: float | None,
        outcome: CaptureOutcome,
        reason: str,
        timings: dict[str, float] | None = None,
    ) -> int:
        with self._tx():
            cur = self.db.execute(
                "INSERT INTO captures(part_id, idx, yaw_deg, pitch_deg, image_path, overlay_path,"
                " dx_px, dy_px, quality, outcome, reason, timings)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    part_id,
                    idx,
                    yaw_deg,
                    pitch_deg,
                    image_path,
                    overlay_path,
                    dx_px,
                    dy_px,
                    quality,
                    CaptureOutcome(outcome).value,
                    reason,
                    json.dumps(timings or {}),
                ),
            )
        return int(cur.lastrowid or 0)

    def add_defect(
        self,
        part_id: int,
        capture_id: int | None,
        defect: Defect,
        merged_into: int | None = None,
    ) -> int:
        """Store one defect; ``merged_into`` is the row id of the defect it repeats."""
        x, y, z = defect.point_mm if defect.point_mm is not None else (None, None, None)
        with self._tx():
            cur = self.db.execute(
                "INSERT INTO defects(part_id, capture_id, polarity, area_px, contrast_dn,"
                " x_px, y_px, x_mm, y_mm, z_mm, merged_into)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    part_id,
                    capture_id,
                    defect.polarity,
                    defect.area_px,
                    defect.contrast_dn,
                    defect.centroid_px[0],
                    defect.centroid_px[1],
                    x,
                    y,
                    z,
                    merged_into,
                ),
            )
        return int(cur.lastrowid or 0)

    def finish_part(
        self,
        part_id: int,
        verdict: Verdict,
        reason: str,
        cycle_s: float,
        timings: dict[str, float] | None = None,
    ) -> None:
        if verdict not in tuple(Verdict):
            raise ValueError(f"verdict must be OK, NOK or INCOMPLETE, got {verdict!r}")
        verdict = Verdict(verdict)
        with self._tx():
            self.db.execute(
                "UPDATE parts SET verdict=?, reason=?, cycle_s=?, finished_at=?, timings=?"
                " WHERE id=? AND verdict IS NULL",
                (verdict.value, reason, cycle_s, time.time(), json.dumps(timings or {}), part_id),
            )

    # ----------------------------------------------------------------- reading
    def parts(self, limit: int | None = None) -> list[PartRow]:
        q = "SELECT * FROM parts ORDER BY id DESC" + (f" LIMIT {int(limit)}" if limit else "")
        return [PartRow.from_row(row) for row in self.db.execute(q).fetchall()]

    def defects_of(self, part_id: int) -> list[DefectRow]:
        cur = self.db.execute(
            "SELECT id, part_id, capture_id, polarity, area_px, contrast_dn, x_px, y_px, x_mm,"
            " y_mm, z_mm, merged_into FROM defects WHERE part_id=? ORDER BY id",
            (part_id,),
        )
        return [DefectRow(*row) for row in cur.fetchall()]

    def captures_of(self, part_id: int) -> list[CaptureRow]:
        cur = self.db.execute(
            "SELECT id, part_id, idx, yaw_deg, pitch_deg, image_path, overlay_path, dx_px, dy_px,"
            " quality, outcome, reason, timings FROM captures WHERE part_id=? ORDER BY idx",
            (part_id,),
        )
        return [CaptureRow.from_row(row) for row in cur.fetchall()]

    def export_csv(self, path: str | Path) -> int:
        rows = list(reversed(self.parts()))
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(
                [
                    "id",
                    "serial",
                    "recipe_id",
                    "recipe_name",
                    "recipe_version",
                    "golden_version",
                    "started_at",
                    "finished_at",
                    "verdict",
                    "reason",
                    "cycle_s",
                    "defects",
                ]
            )
            for r in rows:
                n = self.db.execute(
                    "SELECT COUNT(*) FROM defects WHERE part_id=? AND merged_into IS NULL", (r.id,)
                ).fetchone()[0]
                w.writerow(
                    [
                        r.id,
                        r.serial,
                        r.recipe_id,
                        r.recipe_name,
                        r.recipe_version,
                        r.golden_version,
                        r.started_at,
                        r.finished_at,
                        None if r.verdict is None else r.verdict.value,
                        r.reason,
                        r.cycle_s,
                        n,
                    ]
                )
        return len(rows)

    # ----------------------------------------------------------------- helpers
    def _tx(self) -> _Transaction:
        return _Transaction(self.db, self._lock)


class _Transaction:
    def __init__(self, db: sqlite3.Connection, lock: threading.RLock) -> None:
        self.db = db
        self.lock = lock

    def __enter__(self) -> None:
        self.lock.acquire()
        try:
            self.db.execute("BEGIN IMMEDIATE")
        except BaseException:
            self.lock.release()
            raise

    def __exit__(self, exc_type: object, *_: object) -> None:
        # SQLite may have rolled back already (SQLITE_FULL, SQLITE_BUSY): a ROLLBACK then would
        # hide the real error behind 'no transaction is active'; a failed COMMIT must not leave
        # the transaction open, or every later BEGIN fails (found by the fault matrix).
        try:
            if exc_type is not None:
                if self.db.in_transaction:
                    self.db.execute("ROLLBACK")
                return
            try:
                self.db.execute("COMMIT")
            except BaseException:
                if self.db.in_transaction:
                    self.db.execute("ROLLBACK")
                raise
        finally:
            self.lock.release()
