"""A shift's folder as the ``cell diag`` diagnostics read it: the PLC twin's manifest (the
seeded truth), the parts the results store holds with their captures and reported defects (read
through :class:`cell.results.store.ResultStore`), and the stored capture images.

Layout (``cell line --out DIR``): ``DIR/manifest.json``, ``DIR/store/`` (results.sqlite and the
PNGs), ``DIR/golden/...`` (cell.recipe.golden.directory_of_run) and ``DIR/.frames/frame.npy``
(the pattern the screen twin last showed).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cell.recipe import golden
from cell.recipe.schema import Recipe
from cell.results.store import CaptureRow, DefectRow, PartRow, ResultStore


class ShiftRunError(ValueError):
    """A shift's folder lacks what a diagnostic needs (the message says what and where)."""


@dataclass(frozen=True)
class StoredPart:
    """One finished part of the store: its row, its captures (by index) and reported defects."""

    row: PartRow
    captures: list[CaptureRow]
    defects: list[DefectRow]


def manifest(run: Path) -> list[dict[str, Any]]:
    """The PLC twin's parts (RUN/manifest.json): serial, recipe id and the seeded truth."""
    path = Path(run) / "manifest.json"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ShiftRunError(f"no manifest in {run} (expected {path})") from None
    except json.JSONDecodeError as exc:
        raise ShiftRunError(f"{path} is not JSON: {exc}") from None
    return list(data["parts"] if isinstance(data, dict) else data)


def truth(run: Path) -> dict[int, bool]:
    """Serial -> whether the PLC twin seeded a defect on it."""
    return {int(p["serial"]): bool(p["truth"]["defects"]) for p in manifest(run)}


def store_dir(run: Path) -> Path:
    return Path(run) / "store"


@contextlib.contextmanager
def open_store(run: Path) -> Iterator[ResultStore]:
    """The shift's results store, open for reading (read-only while a controller writes to it;
    otherwise, as ``cell results`` does, a stopped controller's part in progress is recovered
    as INCOMPLETE first)."""
    store = ResultStore(store_dir(run))
    try:
        store.open_for_reading()
    except FileNotFoundError:
        raise ShiftRunError(f"no results store in {run} (expected {store_dir(run)})") from None
    try:
        yield store
    finally:
        store.close()


def finished_parts(store: ResultStore) -> dict[int, StoredPart]:
    """Serial -> the part's latest finished row (a verdict given: parts still in their cycle
    are left out), with its captures and reported defects."""
    out: dict[int, StoredPart] = {}
    for row in reversed(store.parts()):  # oldest first, so a serial's latest row wins
        if row.verdict is None:
            continue
        out[row.serial] = StoredPart(row, store.captures_of(row.id), store.defects_of(row.id))
    return out


def read_finished(run: Path) -> dict[int, StoredPart]:
    """:func:`finished_parts` of the shift's store (opened and closed here)."""
    with open_store(run) as store:
        return finished_parts(store)


def image_paths(parts: dict[int, StoredPart]) -> dict[tuple[int, int], str]:
    """(serial, capture index) -> stored PNG path (relative to RUN/store) of every capture of
    the parts that has an image."""
    return {
        (serial, c.index): c.image_path
        for serial, part in parts.items()
        for c in part.captures
        if c.image_path is not None
    }


def read_image(run: Path, path: str) -> np.ndarray:
    """A stored capture as the camera delivered it (RGB)."""
    raw = cv2.imread(str(store_dir(run) / path))
    if raw is None:
        raise ShiftRunError(f"capture image {store_dir(run) / path} is missing or unreadable")
    return np.ascontiguousarray(raw[..., ::-1])


def frame(run: Path) -> np.ndarray:
    """The framebuffer the screen twin last showed in the shift (RUN/.frames/frame.npy)."""
    path = Path(run) / ".frames" / "frame.npy"
    if not path.exists():
        raise ShiftRunError(f"no screen frame in {run} (expected {path})")
    return np.asarray(np.load(path))


def golden_of(run: Path, recipe: Recipe) -> golden.GoldenSet:
    """The golden data the shift taught for ``recipe`` (cell.recipe.golden.directory_of_run; it
    may be a link to another run's teach of the same part), one model per capture."""
    directory = golden.directory_of_run(Path(run), recipe)
    gs = golden.load(recipe, directory)
    if gs is None:
        raise ShiftRunError(f"no golden data for {recipe.name} v{recipe.version} in {directory}")
    if len(gs.models) != len(recipe.captures):
        raise ShiftRunError(
            f"golden data in {directory} has {len(gs.models)} capture(s), recipe "
            f"{recipe.name} v{recipe.version} {len(recipe.captures)}: give the recipe it was "
            "taught for (--recipe)"
        )
    return gs
