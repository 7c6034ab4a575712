"""Plots and summary tables of a study run, in the form of the paper's section 5.2.

Every figure shows the mean success rate over all the other sweep variables present in the
table: against scale, viewing angle and lighting angle (one panel per material, one line per
pattern kind), and against the region size (one panel per defect kind; the uniform reference,
which has no region size, as a dashed line). The summary is markdown; the aggregate CSV holds
the mean per lighting configuration, material, scale and defect kind over the angle pairs.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.study import results
from sim.study.sweep import PATTERNS, STUDY_DEFECTS

Row = dict[str, Any]
KIND_STYLE = {
    "reference": ("k", "--"),
    "linear-x": ("tab:blue", "-"),
    "interlaced-x": ("tab:orange", "-"),
    "linear-xy": ("tab:green", "-"),
    "interlaced-xy": ("tab:red", "-"),
}
DETECTED = 0.8  # the threshold the paper's case study assumes for "seen"


def mean_by(rows: Iterable[Row], keys: Sequence[str], value: str = "success_rate") -> dict:
    """{key tuple: (mean, count)} of ``value`` grouped by ``keys``."""
    acc: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        acc[tuple(r[k] for k in keys)].append(float(r[value]))
    return {k: (float(np.mean(v)), len(v)) for k, v in sorted(acc.items())}


def _ordered(values: Iterable[str], order: Sequence[str]) -> list[str]:
    present = set(values)
    return [v for v in order if v in present] + sorted(present - set(order))


# ----------------------------------------------------------------------------------- plots


def _line_panels(rows: list[Row], x: str, xlabel: str, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    materials = _ordered((r["material"] for r in rows), ("metal", "dielectric"))
    fig, axes = plt.subplots(1, len(materials), figsize=(5.2 * len(materials), 4), squeeze=False)
    for ax, mat in zip(axes[0], materials, strict=True):
        sub = [r for r in rows if r["material"] == mat]
        for kind in _ordered((r["pattern"] for r in sub), PATTERNS):
            means = mean_by((r for r in sub if r["pattern"] == kind), [x])
            xs = [k[0] for k in means]
            ys = [100 * v[0] for v in means.values()]
            colour, style = KIND_STYLE.get(kind, (None, "-"))
            ax.plot(xs, ys, style, color=colour, marker="o", ms=3.5, label=kind)
        ax.set_title(f"{mat}")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("mean success rate [%]")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=8, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rog_panels(rows: list[Row], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    defects = _ordered((r["defect"] for r in rows), STUDY_DEFECTS)
    fig, axes = plt.subplots(1, len(defects), figsize=(4.6 * len(defects), 4), squeeze=False)
    for ax, d in zip(axes[0], defects, strict=True):
        sub = [r for r in rows if r["defect"] == d]
        for kind in _ordered((r["pattern"] for r in sub), PATTERNS):
            colour, style = KIND_STYLE.get(kind, (None, "-"))
            means = mean_by((r for r in sub if r["pattern"] == kind), ["rog_mm"])
            if kind == "reference":
                ax.axhline(100 * next(iter(means.values()))[0], color=colour, ls=style, label=kind)
                continue
            xs = [k[0] for k in means]
            ys = [100 * v[0] for v in means.values()]
            ax.plot(xs, ys, style, color=colour, marker="o", ms=3.5, label=kind)
        ax.set_title(f"{d}")
        ax.set_xlabel("region of lighting size [mm]")
        ax.set_ylabel("mean success rate [%]")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=8, loc="best")
    fig.suptitle("Success rate against the size of the lighting regions")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------- tables


def _pct(v: float) -> str:
    return f"{100 * v:.1f}"


def _table(header: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def _config_label(pattern: str, rog: float, levels: int) -> str:
    return "reference" if pattern == "reference" else f"{pattern} {rog:g} mm ({levels})"


def _pivot(
    rows: list[Row],
    row_keys: Sequence[str],
    col_key: str,
    cols: Sequence[Any],
    label: Callable[[tuple], str],
) -> str:
    cells = mean_by(rows, [*row_keys, col_key])
    overall = mean_by(rows, row_keys)
    body = []
    for rk, (mean, _) in overall.items():
        body.append(
            [label(rk)]
            + [_pct(cells[(*rk, c)][0]) if (*rk, c) in cells else "" for c in cols]
            + [_pct(mean)]
        )
    return _table(["", *(str(c) for c in cols), "all"], body)


def chi_columns(rows: list[Row], runs: list[dict[str, Any]]) -> list[tuple[int, str]]:
    """(chi, column) of the table's thresholds: success_rate at the runs' first chi (1 DN for
    runs before --chi-dn), then each success_rate_chi{N} column."""
    first = int(runs[-1].get("chi_dn", [1])[0]) if runs else 1
    extra = [c for c in (rows[0] if rows else {}) if c.startswith(results.CHI_PREFIX)]
    ordered = sorted(((int(c[len(results.CHI_PREFIX) :]), c) for c in extra), key=lambda t: t[0])
    return [(first, "success_rate"), *ordered]


def _chi_section(rows: list[Row], runs: list[dict[str, Any]]) -> list[str]:
    chis = chi_columns(rows, runs)
    if len(chis) < 2:
        return []
    keys = ["material", "defect", "px_per_mm"]
    means = {col: mean_by(rows, keys, col) for _, col in chis}
    groups = sorted(
        means["success_rate"],
        key=lambda k: (k[0], STUDY_DEFECTS.index(k[1]) if k[1] in STUDY_DEFECTS else 9, k[2]),
    )
    return [
        "## By threshold chi [DN] a pixel must differ by (mean over patterns and angles)",
        "",
        "The cell's compare flags a pixel only beyond its noise and variation band (about "
        "6-12 DN for the camera twin), so the column near that band is the one to plan with.",
        "",
        _table(
            ["material", "defect", "px/mm", *(f"chi {c}" for c, _ in chis)],
            (
                [k[0], k[1], f"{k[2]:g}", *(_pct(means[col][k][0]) for _, col in chis)]
                for k in groups
            ),
        ),
        "",
    ]


def summary_markdown(rows: list[Row], runs: list[dict[str, Any]]) -> str:
    engines = sorted({f"{r['engine']}/{r['quality']}" for r in rows})
    out = [
        "# Study summary",
        "",
        f"{len(rows)} success rates (engine/preset: {', '.join(engines)}). Values are mean "
        "success rates in percent over every other sweep variable in the table; a success rate "
        "is clipped to 0-100% per image pair (see sim/study/metric.py for how partial pixels "
        "count).",
        "",
    ]
    if runs:
        wall = sum(float(r["wall_s"]) for r in runs)
        m = runs[-1]["machine"]
        out += [
            f"Wall time {wall:.0f} s ({wall / 60:.1f} min) over {len(runs)} run(s) on "
            f"{m['host']} ({m['cpu']}, {m['cores']} cores); runs (from runs.jsonl):",
            "",
            _table(
                [
                    "started",
                    "engine/preset",
                    "workers",
                    "wall s",
                    "rows written",
                    "images",
                    "complete",
                    "source",
                ],
                [
                    [
                        str(r["started"]),
                        f"{r['engine']}/{r['quality']}",
                        str(r["workers"]),
                        f"{float(r['wall_s']):.0f}",
                        str(r["rows_written"]),
                        str(r["images_planned"]),
                        str(r["complete"]),
                        str(r.get("source", "")),
                    ]
                    for r in runs
                ],
            ),
            "",
        ]
    defects = _ordered((r["defect"] for r in rows), STUDY_DEFECTS)
    out += [
        "## By lighting configuration and defect kind (both materials)",
        "",
        _pivot(
            rows, ["pattern", "rog_mm", "levels"], "defect", defects, lambda k: _config_label(*k)
        ),
        "",
    ]
    for mat in _ordered((r["material"] for r in rows), ("metal", "dielectric")):
        sub = [r for r in rows if r["material"] == mat]
        out += [
            f"## {mat}: by lighting configuration and scale [px/mm]",
            "",
            _pivot(
                sub,
                ["pattern", "rog_mm", "levels"],
                "px_per_mm",
                sorted({r["px_per_mm"] for r in sub}),
                lambda k: _config_label(*k),
            ),
            "",
        ]
    kinds = _ordered((r["pattern"] for r in rows), PATTERNS)
    for var, title in (("view_deg", "viewing angle"), ("light_deg", "lighting angle")):
        out += [
            f"## By {title} [deg] and pattern kind (both materials, all defects)",
            "",
            _pivot(rows, [var], "pattern", kinds, lambda k: f"{k[0]:g}"),
            "",
        ]
    seen = mean_by(
        ({**r, "seen": float(r["success_rate"] >= DETECTED)} for r in rows),
        ["material", "defect", "pattern"],
        "seen",
    )
    out += [
        f"## Share of set-ups (scale x view x light x region size) with success >= {DETECTED:.0%}",
        "",
        _table(
            ["material", "defect", *kinds],
            (
                [mat, d]
                + [_pct(seen[(mat, d, k)][0]) if (mat, d, k) in seen else "" for k in kinds]
                for mat in _ordered((r["material"] for r in rows), ("metal", "dielectric"))
                for d in defects
            ),
        ),
        "",
    ]
    out += _chi_section(rows, runs)
    return "\n".join(out)


def write_aggregate(rows: list[Row], path: Path) -> Path:
    """Per configuration: n, mean/min/max success and the share >= 80 %, then the mean at each
    further threshold (``mean_success_chi{N}``) when the table has them."""
    keys = ["material", "pattern", "rog_mm", "levels", "px_per_mm", "defect"]
    extra = [c for c in (rows[0] if rows else {}) if c.startswith(results.CHI_PREFIX)]
    acc: dict[tuple, list[list[float]]] = defaultdict(list)
    for r in rows:
        acc[tuple(r[k] for k in keys)].append([float(r[c]) for c in ("success_rate", *extra)])
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(
            [*keys, "n", "mean_success", "min_success", "max_success", "share_seen_80"]
            + [f"mean_{c[len('success_rate_') :].replace('chi', 'success_chi')}" for c in extra]
        )
        for k, v in sorted(acc.items()):
            a = np.asarray(v)
            s = a[:, 0]
            w.writerow(
                [
                    *k,
                    len(s),
                    f"{s.mean():.6f}",
                    f"{s.min():.6f}",
                    f"{s.max():.6f}",
                    f"{np.mean(s >= DETECTED):.6f}",
                ]
                + [f"{a[:, i + 1].mean():.6f}" for i in range(len(extra))]
            )
    return path


def read_runs(run_dir: Path) -> list[dict[str, Any]]:
    p = run_dir / results.RUNS_NAME
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def write_report(run_dir: Path, out_dir: Path | None = None) -> list[Path]:
    """Plots, summary.md and aggregate.csv of ``run_dir/success.csv`` into ``out_dir``."""
    rows = results.read_rows(run_dir / results.CSV_NAME)
    if not rows:
        raise ValueError(f"no results in {run_dir / results.CSV_NAME}")
    out = out_dir or run_dir
    out.mkdir(parents=True, exist_ok=True)
    written = [
        _line_panels(
            rows,
            "px_per_mm",
            "scale [px/mm]",
            out / "success_vs_scale.png",
            "Success rate against scale",
        ),
        _line_panels(
            rows,
            "view_deg",
            "viewing angle [deg]",
            out / "success_vs_view.png",
            "Success rate against viewing angle",
        ),
        _line_panels(
            rows,
            "light_deg",
            "lighting angle [deg]",
            out / "success_vs_light.png",
            "Success rate against lighting angle",
        ),
        _rog_panels(rows, out / "success_vs_rog.png"),
        write_aggregate(rows, out / "aggregate.csv"),
    ]
    md = out / "summary.md"
    md.write_text(summary_markdown(rows, read_runs(run_dir)) + "\n")
    written.append(md)
    return written
