"""Where a capture's time goes, from the timings the results store holds, against issue 6's
targets: controller overhead per capture (everything but motion, settling and exposure) at most
50 ms, the compare step at most 30 ms (on a 1455 x 1455 image; the recipe's regions are of that
order, and the stage is reported for the images the shift took).

What the engine records (cell/recipe/engine.py): per cycle ``motion_s`` (waiting for the move,
with the pattern upload and camera configuration overlapping it), ``settle_s``, ``compare_wait_s``
(the part of the compares not hidden behind motion) and ``cycle_s``; per capture ``capture_s``
(the exposure; for the camera twin its render). Per-capture figures of a per-cycle timing are the
cycle's mean over its captures (one value per part). ``pattern_s`` and ``compare_s`` per capture
are reported when a capture's timings hold them, and as not recorded otherwise.

overhead per capture = (cycle - motion - settle - sum of exposures) / captures.

Storing a cycle (capture PNGs, overlays, rows) happens after the engine's cycle but before the
verdict goes to the PLC, so the line waits for it too: the part row's span (``finished_at -
started_at``, from before the cycle to after its last write) minus ``cycle_s`` is reported per
capture, and the overhead with it against the same target.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from cell.results.store import ResultStore

OVERHEAD_TARGET_MS = 50.0
COMPARE_TARGET_MS = 30.0


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 2)


@dataclass(frozen=True)
class StageTiming:
    stage: str
    label: str
    values_ms: tuple[float, ...]
    target_ms: float | None = None

    @property
    def n(self) -> int:
        return len(self.values_ms)

    def _q(self, q: float) -> float | None:
        return float(np.percentile(self.values_ms, q)) if self.values_ms else None

    @property
    def median_ms(self) -> float | None:
        return self._q(50)

    @property
    def p95_ms(self) -> float | None:
        return self._q(95)

    @property
    def max_ms(self) -> float | None:
        return max(self.values_ms) if self.values_ms else None

    @property
    def met(self) -> bool | None:
        """Target met by the p95; None without a target or without data."""
        p95 = self.p95_ms
        return None if self.target_ms is None or p95 is None else p95 <= self.target_ms

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "label": self.label,
            "n": self.n,
            "median_ms": _round(self.median_ms),
            "p95_ms": _round(self.p95_ms),
            "max_ms": _round(self.max_ms),
            "target_ms": self.target_ms,
            "met": self.met,
        }


def stage_timings(store: ResultStore) -> list[StageTiming]:
    """Per-capture distributions over every part the engine finished (recovered parts, which
    hold no timings, are left out)."""
    acc: dict[str, list[float]] = {
        k: []
        for k in (
            "motion",
            "pattern",
            "screen",
            "settle",
            "render",
            "compare",
            "wait",
            "overhead",
            "store",
            "overhead_store",
        )
    }
    for row in reversed(store.parts()):  # in shift order
        t = json.loads(row.timings) if row.timings else {}
        if "cycle_s" not in t:
            continue
        caps = [c.timings_dict() for c in store.captures_of(row.id)]
        n = len(caps)
        if n == 0:
            continue
        exposures = [c["capture_s"] for c in caps if "capture_s" in c]
        acc["render"] += [1e3 * v for v in exposures]
        acc["pattern"] += [1e3 * c["pattern_s"] for c in caps if "pattern_s" in c]
        acc["compare"] += [1e3 * c["compare_s"] for c in caps if "compare_s" in c]
        acc["motion"].append(1e3 * t.get("motion_s", 0.0) / n)
        acc["settle"].append(1e3 * t.get("settle_s", 0.0) / n)
        acc["screen"].append(1e3 * t.get("screen_s", 0.0) / n)
        acc["wait"].append(1e3 * t.get("compare_wait_s", 0.0) / n)
        if len(exposures) == n:  # a capture that failed has no exposure time to subtract
            waits = t.get("motion_s", 0.0) + t.get("screen_s", 0.0) + t.get("settle_s", 0.0)
            rest = t["cycle_s"] - waits - sum(exposures)
            acc["overhead"].append(1e3 * max(0.0, rest) / n)
            if row.finished_at is not None:
                storing = max(0.0, row.finished_at - row.started_at - t["cycle_s"])
                acc["store"].append(1e3 * storing / n)
                acc["overhead_store"].append(1e3 * (max(0.0, rest) + storing) / n)
    labels = {
        "motion": ("motion (pattern upload and configure overlap it)", None),
        "pattern": ("pattern upload", None),
        "screen": ("pattern switch not hidden behind motion (same pose)", None),
        "settle": ("settle", None),
        "render": ("exposure (camera twin: render)", None),
        "compare": ("compare (register, difference, blobs)", COMPARE_TARGET_MS),
        "wait": ("compare not hidden behind motion", None),
        "overhead": (
            "controller overhead (cycle - motion - switch - settle - exposure)",
            OVERHEAD_TARGET_MS,
        ),
        "store": ("storing the results (the verdict waits for it)", None),
        "overhead_store": ("controller overhead with storing", OVERHEAD_TARGET_MS),
    }
    return [StageTiming(k, labels[k][0], tuple(v), labels[k][1]) for k, v in acc.items()]


def table(rows: list[StageTiming]) -> str:
    """The printed table: one line per stage, ms per capture."""

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    w = max([58, *(len(r.label) for r in rows)])
    lines = [
        f"{'per capture [ms]':<{w}} {'n':>4} {'median':>8} {'p95':>8} {'max':>8} {'target':>7}"
    ]
    for r in rows:
        verdict = " not recorded" if not r.n else {True: " met", False: " MISSED", None: ""}[r.met]
        lines.append(
            f"{r.label:<{w}} {r.n:>4} {f(r.median_ms):>8} {f(r.p95_ms):>8} {f(r.max_ms):>8} "
            f"{f(r.target_ms):>7}{verdict}"
        )
    return "\n".join(lines)


def headline(rows: list[StageTiming]) -> dict[str, float | None]:
    """Keys for the shift's final JSON line."""
    by = {r.stage: r for r in rows}
    return {
        "overhead_ms_median": _round(by["overhead"].median_ms),
        "overhead_ms_p95": _round(by["overhead"].p95_ms),
        "overhead_with_store_ms_p95": _round(by["overhead_store"].p95_ms),
        "compare_ms_p95": _round(by["compare"].p95_ms),
        "compare_wait_ms_p95": _round(by["wait"].p95_ms),
    }
