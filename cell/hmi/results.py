"""The results pages' data, read from the cell's results store (:class:`ResultStore`: its typed
rows ``parts()``, ``captures_of()``, ``defects_of()`` and ``export_csv()``). A cell without a
store (one that does not inspect, e.g. the backbone cell) has only the status store's history of
this run, which the pages show instead and say so."""

from __future__ import annotations

import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

from cell.results.store import PartRow, ResultStore
from cell.status import PartResult, Verdict

SCAN_LIMIT = 5000  # the newest parts a filter looks through


def part_dict(row: PartRow) -> dict[str, Any]:
    d = asdict(row)
    d["verdict"] = None if row.verdict is None else row.verdict.value
    d.pop("timings", None)
    return d


def history_dict(r: PartResult, index: int) -> dict[str, Any]:
    return {
        "id": None,
        "run_index": index,
        "serial": r.serial,
        "recipe_id": r.recipe_id,
        "verdict": r.verdict.value,
        "reason": r.reason,
        "cycle_s": r.cycle_s,
        "finished_at": None,  # the controller's clock is monotonic, not the time of day
    }


def _matches(
    verdict: str | None,
    serial: int | None,
    since: float | None,
    until: float | None,
    v: str | None,
    s: int,
    t: float | None,
) -> bool:
    if verdict and v != verdict:
        return False
    if serial is not None and s != serial:
        return False
    if since is not None and (t is None or t < since):
        return False
    return not (until is not None and (t is None or t > until))


class Results:
    def __init__(self, store: ResultStore | None, history: list[PartResult]) -> None:
        self.store = store
        self._history = history  # the status store's own list (read only)

    @property
    def source(self) -> str:
        return "store" if self.store is not None else "history"

    def parts(
        self,
        verdict: str | None = None,
        serial: int | None = None,
        since: float | None = None,
        until: float | None = None,
        limit: int = 200,
    ) -> list[dict[str, Any]]:
        if verdict is not None and verdict not in {v.value for v in Verdict}:
            raise ValueError(f"verdict must be one of {', '.join(v.value for v in Verdict)}")
        out: list[dict[str, Any]] = []
        if self.store is not None:
            for row in self.store.parts(limit=SCAN_LIMIT):
                v = None if row.verdict is None else row.verdict.value
                t = row.finished_at or row.started_at
                if _matches(verdict, serial, since, until, v, row.serial, t):
                    out.append(part_dict(row))
                if len(out) >= limit:
                    break
            return out
        if since is not None or until is not None:
            raise ValueError("a time filter needs the results store (this cell has none)")
        for i in range(len(self._history) - 1, -1, -1):
            r = self._history[i]
            if _matches(verdict, serial, None, None, r.verdict.value, r.serial, None):
                out.append(history_dict(r, i))
            if len(out) >= limit:
                break
        return out

    def part(self, part_id: int) -> dict[str, Any] | None:
        if self.store is None:
            return None
        row = next((r for r in self.store.parts() if r.id == part_id), None)
        if row is None:
            return None
        captures = [asdict(c) for c in self.store.captures_of(part_id)]
        defects = [asdict(d) for d in self.store.defects_of(part_id)]
        return {"part": part_dict(row), "captures": captures, "defects": defects}

    def latest_of_serial(self, serial: int) -> dict[str, Any] | None:
        """The store's newest part with this serial, with its captures (the last verdict's
        images)."""
        if self.store is None:
            return None
        row = next((r for r in self.store.parts(limit=50) if r.serial == serial), None)
        return None if row is None else self.part(row.id)

    def image(self, part_id: int, capture_id: int, kind: str) -> Path | None:
        """The PNG of one capture (``kind`` image or overlay), only ever inside the store."""
        if self.store is None or kind not in ("image", "overlay"):
            return None
        cap = next((c for c in self.store.captures_of(part_id) if c.id == capture_id), None)
        rel = None if cap is None else (cap.image_path if kind == "image" else cap.overlay_path)
        if not rel:
            return None
        root = self.store.dir.resolve()
        path = (root / rel).resolve()
        if not path.is_relative_to(root) or not path.is_file():
            return None
        return path

    def csv(self) -> bytes:
        """Every part as the store exports it (``ResultStore.export_csv``)."""
        if self.store is None:
            return b""
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "results.csv"
            self.store.export_csv(path)
            return path.read_bytes()
