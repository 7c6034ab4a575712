"""Read a finished (or running) shift's directory: ground truth and stored capture images.

Shared by the offline benchmarks in scripts/ (they run as ``python scripts/NAME.py``, which puts
this folder on the import path).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import cv2
import numpy as np


def manifest(run: Path) -> list[dict[str, Any]]:
    """The PLC twin's parts (DIR/manifest.json): serial, recipe id and the seeded truth."""
    data = json.loads((run / "manifest.json").read_text())
    return list(data["parts"] if isinstance(data, dict) else data)


def truth(run: Path) -> dict[int, bool]:
    """Serial -> whether the PLC twin seeded a defect on it."""
    return {int(p["serial"]): bool(p["truth"]["defects"]) for p in manifest(run)}


def connect(run: Path) -> sqlite3.Connection:
    """The shift's store, read-only (a running shift keeps writing beside it)."""
    return sqlite3.connect(f"file:{run / 'store' / 'results.sqlite'}?mode=ro", uri=True)


def image_paths(db: sqlite3.Connection) -> dict[tuple[int, int], str]:
    """(serial, capture index) -> stored PNG path (relative to DIR/store) of every finished part:
    a running shift's parts in flight are left out."""
    return {
        (int(s), int(i)): p
        for s, i, p in db.execute(
            "SELECT p.serial, c.idx, c.image_path FROM captures c JOIN parts p ON p.id = c.part_id"
            " WHERE p.verdict IS NOT NULL AND c.image_path IS NOT NULL"
        )
    }


def read_image(run: Path, path: str) -> np.ndarray:
    """A stored capture as the camera delivered it (RGB)."""
    raw = cv2.imread(str(run / "store" / path))
    if raw is None:
        raise FileNotFoundError(run / "store" / path)
    return np.ascontiguousarray(raw[..., ::-1])
