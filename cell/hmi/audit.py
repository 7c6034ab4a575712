"""The audit log: one JSON line per command, acknowledgement, unlock, login and user change in
``DATA/audit.log`` (``{"time", "user", "role", "action", ...}``), appended and flushed at once.
Engineers read it through the HMI (``GET /api/audit``)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


class AuditLog:
    def __init__(self, path: str | Path, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self._clock = clock

    @classmethod
    def in_data_dir(cls, data_dir: str | Path, clock: Callable[[], float] = time.time) -> AuditLog:
        return cls(Path(data_dir) / "audit.log", clock)

    def write(self, user: str, role: str, action: str, **fields: Any) -> dict[str, Any]:
        entry = {"time": self._clock(), "user": user, "role": role, "action": action, **fields}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps(entry, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return entry

    def read(self, last: int = 200, search: str = "") -> list[dict[str, Any]]:
        """The newest ``last`` entries (newest first), those containing ``search`` if given."""
        if not self.path.is_file():
            return []
        out: list[dict[str, Any]] = []
        needle = search.lower()
        for line in reversed(self.path.read_text().splitlines()):
            if needle and needle not in line.lower():
                continue
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
            if len(out) >= last:
                break
        return out
