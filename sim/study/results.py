"""The study's result table, DIR/success.csv: columns, row keys, safe appends, resumption.

The file is appended one chunk at a time by the one process that collects results (never by
the workers), each chunk in a single write followed by flush and fsync, so an interruption
leaves at most an unterminated last line; :func:`read_rows` cuts such a line off before a run
resumes. A row is identified by its :func:`row_key` (the scene's sweep coordinates and the
defect kind); rows already present are never recomputed nor written twice.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

COLUMNS: tuple[str, ...] = (
    "material",
    "pattern",
    "rog_mm",
    "levels",
    "px_per_mm",
    "view_deg",
    "light_deg",
    "defect",
    "success_rate",
    "raw_ratio",
    "diff_pixels",
    "expected_pixels",
    "quality",
    "engine",
    "width_px",
    "height_px",
    "golden_mean_dn",
    "golden_saturated",
)
FLOAT_COLUMNS = frozenset(
    {
        "rog_mm",
        "px_per_mm",
        "view_deg",
        "light_deg",
        "success_rate",
        "raw_ratio",
        "expected_pixels",
        "golden_mean_dn",
        "golden_saturated",
    }
)
INT_COLUMNS = frozenset({"levels", "diff_pixels", "width_px", "height_px"})
CHI_PREFIX = "success_rate_chi"  # success_rate_chi8: the success rate at chi = 8 DN


def chi_column(chi: int) -> str:
    return f"{CHI_PREFIX}{int(chi)}"


def columns(chis: tuple[int, ...] = (1,)) -> tuple[str, ...]:
    """A table's columns for thresholds ``chis``: ``success_rate`` holds the first, one
    ``success_rate_chi{N}`` column each further one (so tables at chi 1 alone keep the old
    columns exactly)."""
    return COLUMNS + tuple(chi_column(c) for c in chis[1:])


def header(path: Path) -> tuple[str, ...] | None:
    """The column names of an existing table, None if absent or empty."""
    if not path.exists() or path.stat().st_size == 0:
        return None
    with path.open(newline="") as f:
        first = f.readline()
    return tuple(next(csv.reader([first]))) if first.endswith("\n") else None


RowKey = tuple[str, str, float, int, float, float, float, str]

CSV_NAME = "success.csv"
RUNS_NAME = "runs.jsonl"  # one JSON line per run: command, timing, machine


def row_key(row: Mapping[str, Any]) -> RowKey:
    """What identifies a result: the sweep coordinates and the defect kind (floats rounded so
    that a value read back from the CSV matches the one the sweep produced)."""
    return (
        str(row["material"]),
        str(row["pattern"]),
        round(float(row["rog_mm"]), 6),
        int(row["levels"]),
        round(float(row["px_per_mm"]), 6),
        round(float(row["view_deg"]), 6),
        round(float(row["light_deg"]), 6),
        str(row["defect"]),
    )


def _typed(row: Mapping[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = dict(row)
    for c in FLOAT_COLUMNS & row.keys():
        out[c] = float(row[c])
    for c in INT_COLUMNS & row.keys():
        out[c] = int(row[c])
    for c in row:
        if c.startswith(CHI_PREFIX):
            out[c] = float(row[c])
    return out


def _cut_unterminated_line(path: Path) -> None:
    """Drop a last line an interrupted write left without its newline."""
    with path.open("rb+") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size == 0:
            return
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return
        # Search backwards for the last complete line (files are small enough to read whole).
        f.seek(0)
        data = f.read()
        f.truncate(data.rfind(b"\n") + 1)


def read_rows(path: Path, repair: bool = False) -> list[dict[str, Any]]:
    """The rows of a success.csv, typed, first occurrence of each key only; [] if absent.

    ``repair=True`` (the runner, the file's only writer, before it appends) cuts off an
    unterminated last line; readers such as the report leave the file alone and skip it, so
    they may read a table while a run is still appending to it.
    """
    if not path.exists():
        return []
    if repair:
        _cut_unterminated_line(path)
    rows: list[dict[str, Any]] = []
    seen: set[RowKey] = set()
    text = path.read_text()
    text = text[: text.rfind("\n") + 1]  # an unterminated last line is not a row (yet)
    with io.StringIO(text, newline="") as f:
        reader = csv.DictReader(f)
        missing = set(COLUMNS) - set(reader.fieldnames or ())
        if reader.fieldnames and missing:
            raise ValueError(f"{path} is not a study table (missing columns {sorted(missing)})")
        for raw in reader:
            if None in raw.values() or None in raw:
                raise ValueError(f"{path}: a row with the wrong number of fields: {raw}")
            row = _typed(raw)
            key = row_key(row)
            if key not in seen:
                seen.add(key)
                rows.append(row)
    return rows


def _format(value: Any) -> str:
    if isinstance(value, float):
        return repr(round(value, 9))
    return str(value)


def append_rows(
    path: Path, rows: Iterable[Mapping[str, Any]], cols: tuple[str, ...] = COLUMNS
) -> int:
    """Append rows in one write (header ``cols`` first if the file is new or empty); returns
    the count. The caller checks that an existing file has these columns (the runner does)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    new = not path.exists() or path.stat().st_size == 0
    if new:
        writer.writerow(cols)
    n = 0
    for row in rows:
        writer.writerow([_format(row[c]) for c in cols])
        n += 1
    if n or new:
        with path.open("a", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
    return n
