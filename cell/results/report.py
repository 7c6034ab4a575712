"""The shift report: verdicts against the line's ground truth, as HTML with PNG figures.

Inputs are plain rows, so the report can be rebuilt from a results store and a PLC twin's log:
one :class:`ShiftPart` per part with its seeded truth, the cell's verdict, the bin the line
sent it to and the defects the cell reported (positions on the part in mm where known).

Figures: confusion matrix (truth good/defective x verdict OK/NOK/INCOMPLETE), detection rate by
defect kind and by size, false-reject rate, cycle-time distribution, and (given the rows of
:func:`cell.results.timing.stage_timings`) where a capture's time goes against the targets.
"""

from __future__ import annotations

import html
import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from cell.status import Verdict

VERDICTS = ("OK", "NOK", "INCOMPLETE")


@dataclass(frozen=True)
class SeededDefect:
    kind: str
    size_mm: float
    point_mm: tuple[float, float, float]
    covered: bool = True


@dataclass(frozen=True)
class SurfaceView:
    """The part's surface for the escape map: its mesh (mm), its inspectable faces and the faces
    the recipe covers (face indexes)."""

    vertices_mm: Any  # (V, 3)
    faces: Any  # (F, 3)
    inspectable: Any  # face indexes
    covered: Any  # face indexes


@dataclass
class ShiftPart:
    serial: int
    seeded: list[SeededDefect]
    verdict: Verdict | None  # None when the cell gave no result
    reason: str = ""
    bin: str | None = None
    cycle_s: float | None = None
    reported_mm: list[tuple[float, float, float]] = field(default_factory=list)
    overlay: str | None = None  # path of an overlay picture, relative to the report

    @property
    def good(self) -> bool:
        return not self.seeded

    @property
    def verdict_text(self) -> str:
        return "none" if self.verdict is None else str(self.verdict)


@dataclass(frozen=True)
class ShiftSummary:
    parts: int
    ok: int
    nok: int
    incomplete: int
    detection_rate: float | None  # seeded defects found, wherever on the part they were
    detection_rate_covered: float | None  # those on faces the recipe covers
    part_detection_rate: float | None  # defective parts not passed as OK
    false_reject_rate: float | None  # good parts not passed as OK
    escapes: int  # seeded defects on parts the cell passed as OK
    escapes_covered: int  # those of them on faces the recipe covers
    missed: int  # seeded defects not found (escapes, and rejected parts not matched)
    seeded: int
    seeded_covered: int
    mean_cycle_s: float | None
    by_kind: dict[str, tuple[int, int]]  # kind -> (found, seeded)
    by_size: dict[str, tuple[int, int]]

    def to_dict(self) -> dict[str, Any]:
        return {
            "parts": self.parts,
            "ok": self.ok,
            "nok": self.nok,
            "incomplete": self.incomplete,
            "detection_rate": self.detection_rate,
            "detection_rate_covered": self.detection_rate_covered,
            "part_detection_rate": self.part_detection_rate,
            "false_reject_rate": self.false_reject_rate,
            "escapes": self.escapes,
            "escapes_covered": self.escapes_covered,
            "missed": self.missed,
            "seeded": self.seeded,
            "seeded_covered": self.seeded_covered,
            "mean_cycle_s": self.mean_cycle_s,
            "by_kind": {k: {"found": f, "seeded": n} for k, (f, n) in self.by_kind.items()},
            "by_size": {k: {"found": f, "seeded": n} for k, (f, n) in self.by_size.items()},
        }


def _found(defect: SeededDefect, part: ShiftPart, match_mm: float) -> bool:
    """A seeded defect counts as found when the cell reported one within ``match_mm`` of it;
    where the cell could not place its findings on the part, a NOK part counts as found."""
    if part.verdict != "NOK":
        return False
    if not part.reported_mm:
        return True
    return any(math.dist(defect.point_mm, p) <= match_mm for p in part.reported_mm)


def _size_bin(size_mm: float) -> str:
    lo = math.floor(size_mm / 0.2) * 0.2
    return f"{lo:.1f}-{lo + 0.2:.1f} mm"


def summarise(parts: list[ShiftPart], match_mm: float = 1.5) -> ShiftSummary:
    counts = Counter(p.verdict_text for p in parts)
    seeded = found = seeded_cov = found_cov = escapes = escapes_cov = 0
    by_kind: dict[str, list[int]] = {}
    by_size: dict[str, list[int]] = {}
    for p in parts:
        for d in p.seeded:
            hit = _found(d, p, match_mm)
            seeded += 1
            found += hit
            seeded_cov += d.covered
            found_cov += hit and d.covered
            passed = p.verdict == "OK"
            escapes += passed
            escapes_cov += passed and d.covered
            for table, key in ((by_kind, d.kind), (by_size, _size_bin(d.size_mm))):
                row = table.setdefault(key, [0, 0])
                row[0] += hit
                row[1] += 1
    good = [p for p in parts if p.good]
    bad = [p for p in parts if not p.good]
    cycles = [p.cycle_s for p in parts if p.cycle_s is not None]
    return ShiftSummary(
        parts=len(parts),
        ok=counts["OK"],
        nok=counts["NOK"],
        incomplete=counts["INCOMPLETE"],
        detection_rate=found / seeded if seeded else None,
        detection_rate_covered=found_cov / seeded_cov if seeded_cov else None,
        part_detection_rate=(sum(p.verdict != "OK" for p in bad) / len(bad)) if bad else None,
        false_reject_rate=(sum(p.verdict != "OK" for p in good) / len(good)) if good else None,
        escapes=escapes,
        escapes_covered=escapes_cov,
        missed=seeded - found,
        seeded=seeded,
        seeded_covered=seeded_cov,
        mean_cycle_s=sum(cycles) / len(cycles) if cycles else None,
        by_kind={k: (v[0], v[1]) for k, v in sorted(by_kind.items())},
        by_size={k: (v[0], v[1]) for k, v in sorted(by_size.items())},
    )


def _figures(parts: list[ShiftPart], s: ShiftSummary, out: Path) -> list[str]:
    names = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    # confusion matrix
    rows = ("good", "defective")
    mat = [
        [sum(1 for p in parts if (p.good == (r == "good")) and p.verdict == v) for v in VERDICTS]
        for r in rows
    ]
    ax = axes[0]
    ax.imshow(mat, cmap="Blues")
    ax.set_xticks(range(3), VERDICTS)
    ax.set_yticks(range(2), rows)
    for i in range(2):
        for j in range(3):
            ax.text(j, i, str(mat[i][j]), ha="center", va="center", fontsize=14)
    ax.set_title("truth x verdict")
    # detection by kind and size
    ax = axes[1]
    labels = [*s.by_kind, *s.by_size]
    rates = [f / n if n else 0 for f, n in [*s.by_kind.values(), *s.by_size.values()]]
    ax.bar(
        range(len(labels)),
        rates,
        color=["tab:orange"] * len(s.by_kind) + ["tab:green"] * len(s.by_size),
    )
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_title("detection rate by kind (orange) and size (green)")
    # cycle times
    ax = axes[2]
    cycles = [p.cycle_s for p in parts if p.cycle_s is not None]
    if cycles:
        ax.hist(cycles, bins=min(30, max(5, len(cycles) // 3)), color="tab:gray")
    ax.set_xlabel("cycle time [s]")
    ax.set_title("cycle-time distribution")
    fig.tight_layout()
    fig.savefig(out / "shift.png", dpi=110)
    plt.close(fig)
    names.append("shift.png")
    return names


def _escape_map(parts: list[ShiftPart], surface: SurfaceView, out: Path) -> str:
    """The part seen from above (its z axis), covered faces shaded, with every seeded defect:
    found (green), escaped on a covered face (orange), escaped where the recipe does not look
    (red), missed on a rejected part (purple)."""
    import numpy as np
    from matplotlib.collections import PolyCollection

    v = np.asarray(surface.vertices_mm, float)
    f = np.asarray(surface.faces, int)
    covered = np.zeros(len(f), bool)
    covered[np.asarray(surface.covered, int)] = True
    inspectable = np.zeros(len(f), bool)
    inspectable[np.asarray(surface.inspectable, int)] = True
    # draw low faces first so the top surface stays on top in the projection
    order = np.argsort(v[f][:, :, 2].mean(axis=1))
    colours = np.where(covered, "#9bc99b", np.where(inspectable, "#d9d9d9", "#f4f4f4"))
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    ax.add_collection(
        PolyCollection(
            v[f[order]][:, :, :2],
            facecolors=colours[order],
            edgecolors="none",
            linewidths=0,
        )
    )
    groups: dict[str, tuple[list[Any], str, str]] = {
        "found": ([], "o", "tab:green"),
        "escaped, covered face": ([], "X", "tab:orange"),
        "escaped, not covered": ([], "X", "tab:red"),
        "missed on a rejected part": ([], "^", "tab:purple"),
    }
    for p in parts:
        for d in p.seeded:
            if _found(d, p, 1.5):
                key = "found"
            elif p.verdict == "OK":
                key = "escaped, covered face" if d.covered else "escaped, not covered"
            else:
                key = "missed on a rejected part"
            groups[key][0].append(d.point_mm[:2])
    for label, (pts, marker, colour) in groups.items():
        if pts:
            xy = np.asarray(pts)
            ax.scatter(
                xy[:, 0],
                xy[:, 1],
                marker=marker,
                c=colour,
                s=60,
                label=f"{label} ({len(pts)})",
                edgecolors="black",
                linewidths=0.5,
                zorder=3,
            )
    ax.set_xlim(v[:, 0].min() - 1, v[:, 0].max() + 1)
    ax.set_ylim(v[:, 1].min() - 1, v[:, 1].max() + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("seeded defects on the part (green faces: covered by the recipe; grey: not)")
    if any(pts for pts, _, _ in groups.values()):
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "escapes.png", dpi=110)
    plt.close(fig)
    return "escapes.png"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _timing_html(timing: list[dict[str, Any]]) -> str:
    if not timing:
        return ""

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    def verdict(r: dict[str, Any]) -> str:
        if not r["n"]:
            return "not recorded"
        return {True: "met", False: "<b>missed</b>", None: ""}[r["met"]]

    rows = "".join(
        f"<tr><td>{html.escape(r['label'])}</td><td>{r['n']}</td><td>{ms(r['median_ms'])}</td>"
        f"<td>{ms(r['p95_ms'])}</td><td>{ms(r['max_ms'])}</td><td>{ms(r['target_ms'])}</td>"
        f"<td>{verdict(r)}</td></tr>"
        for r in timing
    )
    return (
        "<h2>Time per capture</h2><p>From the store's timings; a per-cycle timing is its mean "
        "over the cycle's captures. A target is met when the p95 is within it.</p><table><tr>"
        "<th>stage</th><th>n</th><th>median [ms]</th><th>p95 [ms]</th><th>max [ms]</th>"
        f"<th>target [ms]</th><th></th></tr>{rows}</table>"
    )


def write_report(
    parts: list[ShiftPart],
    out: Path,
    meta: dict[str, Any],
    timing: list[dict[str, Any]] | None = None,
    surface: SurfaceView | None = None,
) -> Path:
    """Write DIR/report.html, DIR/shift.png and DIR/summary.json; returns the HTML path.
    ``timing``: :meth:`cell.results.timing.StageTiming.to_dict` rows, if known; ``surface``:
    the part's mesh and covered faces, for the escape map (DIR/escapes.png)."""
    out.mkdir(parents=True, exist_ok=True)
    s = summarise(parts)
    figures = _figures(parts, s, out)
    if surface is not None:
        figures.append(_escape_map(parts, surface, out))
    summary = {**s.to_dict(), "meta": meta}
    if timing is not None:
        summary["timing_per_capture"] = timing
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    e = html.escape
    rows = "\n".join(
        f"<tr class='{e(p.verdict_text)}'><td>{p.serial}</td><td>"
        + (e(", ".join(f"{d.kind} {d.size_mm:.2f} mm" for d in p.seeded)) or "good")
        + f"</td><td>{e(p.verdict_text)}</td><td>{e(p.bin or '-')}</td>"
        f"<td>{'' if p.cycle_s is None else f'{p.cycle_s:.2f}'}</td><td>{e(p.reason)}</td>"
        + (f"<td><a href='{e(p.overlay)}'>overlay</a></td>" if p.overlay else "<td></td>")
        + "</tr>"
        for p in parts
    )
    kinds = "".join(
        f"<tr><td>{e(k)}</td><td>{f}/{n}</td><td>{_pct(f / n if n else None)}</td></tr>"
        for k, (f, n) in {**s.by_kind, **s.by_size}.items()
    )
    meta_rows = "".join(
        f"<tr><td>{e(str(k))}</td><td>{e(str(v))}</td></tr>" for k, v in meta.items()
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>Shift report</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}} tr.NOK td{{background:#fde}}
tr.INCOMPLETE td{{background:#ffd}} .big td{{font-size:1.2em}}</style></head><body>
<h1>Shift report</h1>
<table>{meta_rows}</table>
<h2>Summary</h2>
<table class="big">
<tr><td>parts</td><td>{s.parts}</td></tr>
<tr><td>OK / NOK / INCOMPLETE</td><td>{s.ok} / {s.nok} / {s.incomplete}</td></tr>
<tr><td>seeded defects detected, anywhere on the part</td><td>{_pct(s.detection_rate)} ({s.seeded - s.missed} of {s.seeded})</td></tr>
<tr><td>seeded defects detected on faces the recipe covers</td><td>{_pct(s.detection_rate_covered)} (of {s.seeded_covered})</td></tr>
<tr><td>defective parts rejected</td><td>{_pct(s.part_detection_rate)}</td></tr>
<tr><td>escapes (seeded defects on parts passed OK)</td><td>{s.escapes} ({s.escapes_covered} on covered faces)</td></tr>
<tr><td>false-reject rate (good parts rejected)</td><td>{_pct(s.false_reject_rate)}</td></tr>
<tr><td>mean cycle time</td><td>{"n/a" if s.mean_cycle_s is None else f"{s.mean_cycle_s:.2f} s"}</td></tr>
</table>
{"".join(f'<p><img src="{e(f)}" style="max-width:100%"></p>' for f in figures)}
{_timing_html(timing or [])}
<h2>Detection by kind and size</h2><table><tr><th>group</th><th>found/seeded</th><th>rate</th></tr>{kinds}</table>
<h2>Parts</h2>
<table><tr><th>serial</th><th>seeded</th><th>verdict</th><th>bin</th><th>cycle [s]</th><th>reason</th><th></th></tr>
{rows}</table></body></html>"""
    path = out / "report.html"
    path.write_text(page)
    return path
