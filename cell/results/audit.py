"""Consistency audit of a results store: what must hold after any crash and recovery.

- every part has a verdict (none left in progress) and an INCOMPLETE part says why;
- a part with a verdict of OK or NOK has every capture its recipe plans (indexes 0..n-1, each
  once), and an OK part only clean captures;
- no capture or defect row points at a missing part or capture, no defect at a missing defect;
- every image an entry names is on disk and is a whole PNG.

``expected_captures`` maps a recipe id to its number of captures; without an entry the audit
still checks that a finished part's capture indexes are 0..n-1 with n >= 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from cell.results.store import ResultStore

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"


def _whole_png(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            head = f.read(8)
            f.seek(-8, 2)
            tail = f.read(8)
    except OSError:
        return False
    return head == PNG_MAGIC and tail == PNG_END


def audit(store: ResultStore, expected_captures: Mapping[int, int] | None = None) -> list[str]:
    """Every inconsistency found, one line each; an empty list means the store is consistent."""
    db = store.db
    expected = dict(expected_captures or {})
    problems: list[str] = []
    for pid, serial, recipe_id, verdict, reason in db.execute(
        "SELECT id, serial, recipe_id, verdict, reason FROM parts ORDER BY id"
    ):
        who = f"part {pid} (serial {serial})"
        caps = db.execute(
            "SELECT idx, outcome FROM captures WHERE part_id=? ORDER BY idx", (pid,)
        ).fetchall()
        if verdict is None:
            problems.append(f"{who}: still in progress")
            continue
        if verdict == "INCOMPLETE":
            if not (reason or "").strip():
                problems.append(f"{who}: INCOMPLETE without a reason")
            continue
        indexes = [int(i) for i, _ in caps]
        n = expected.get(int(recipe_id), len(indexes) or 1)
        if indexes != list(range(n)):
            problems.append(f"{who}: {verdict} with capture indexes {indexes}, expected 0..{n - 1}")
        if verdict == "OK" and any(outcome != "clean" for _, outcome in caps):
            problems.append(f"{who}: OK with a capture that is not clean")
    for (cid,) in db.execute(
        "SELECT c.id FROM captures c LEFT JOIN parts p ON p.id = c.part_id WHERE p.id IS NULL"
    ):
        problems.append(f"capture {cid}: its part is missing")
    for (did,) in db.execute(
        "SELECT d.id FROM defects d LEFT JOIN parts p ON p.id = d.part_id WHERE p.id IS NULL"
    ):
        problems.append(f"defect {did}: its part is missing")
    for (did,) in db.execute(
        "SELECT d.id FROM defects d LEFT JOIN captures c ON c.id = d.capture_id"
        " WHERE d.capture_id IS NOT NULL AND (c.id IS NULL OR c.part_id != d.part_id)"
    ):
        problems.append(f"defect {did}: its capture is missing or belongs to another part")
    for (did,) in db.execute(
        "SELECT d.id FROM defects d LEFT JOIN defects m ON m.id = d.merged_into"
        " WHERE d.merged_into IS NOT NULL AND m.id IS NULL"
    ):
        problems.append(f"defect {did}: merged into a missing defect")
    for cid, image, overlay in db.execute(
        "SELECT id, image_path, overlay_path FROM captures ORDER BY id"
    ):
        for rel in (image, overlay):
            if rel is not None and not _whole_png(store.dir / rel):
                problems.append(f"capture {cid}: image {rel} is missing or not a whole PNG")
    return problems
