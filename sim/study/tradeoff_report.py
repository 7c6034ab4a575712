"""The markdown summary of ``cell bench tradeoff`` (tables from its CSV rows)."""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

Row = Mapping[str, Any]


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in body])


def _ms(t: float) -> str:
    return "not reached" if not math.isfinite(t) else f"{1e3 * t:.1f}"


def _by_config(rows: Sequence[Row], emitter: str) -> str:
    groups: dict[tuple[str, str], list[Row]] = defaultdict(list)
    for r in rows:
        if emitter in str(r["scene"]):
            groups[(str(r["engine"]), str(r["preset"]))].append(r)
    body = []
    for (engine, preset), rs in groups.items():
        errs = [float(r["rel_rmse"]) for r in rs]
        body.append(
            [
                engine,
                preset,
                str(len(rs)),
                f"{statistics.median(1e3 * float(r['time_s']) for r in rs):.1f}",
                f"{100 * statistics.median(errs):.3f}",
                f"{100 * max(errs):.3f}",
                f"{sum(e <= 0.01 for e in errs)}/{len(errs)}",
            ]
        )
    return _table(
        [
            "engine",
            "preset",
            "scenes",
            "median ms",
            "median rel RMSE %",
            "max rel RMSE %",
            "scenes <= 1 %",
        ],
        body,
    )


def _success(succ: Sequence[Row]) -> str:
    presets = list(dict.fromkeys(f"{r['engine']}/{r['preset']}" for r in succ))
    cells = {(r["scene"], r["defect"], f"{r['engine']}/{r['preset']}"): r for r in succ}
    keys = list(dict.fromkeys((r["scene"], r["defect"]) for r in succ))
    body = [
        [s, d]
        + [
            f"{100 * float(cells[(s, d, p)]['success_rate']):.1f}" if (s, d, p) in cells else ""
            for p in presets
        ]
        for s, d in keys
    ]
    ref = presets[-1]
    dev = []
    for p in presets[:-1]:
        diffs = [
            abs(float(cells[(s, d, p)]["success_rate"]) - float(cells[(s, d, ref)]["success_rate"]))
            for s, d in keys
            if (s, d, p) in cells and (s, d, ref) in cells
        ]
        if diffs:
            dev.append(
                f"- {p}: mean |difference| to {ref} {100 * statistics.mean(diffs):.2f} points, "
                f"max {100 * max(diffs):.2f} points"
            )
    return _table(["scene", "defect", *presets], body) + "\n\n" + "\n".join(dev)


def markdown(
    rows: Sequence[Row], sp: Sequence[Row], succ: Sequence[Row], reference: str, quick: bool
) -> str:
    out = [
        "# Speed against accuracy of the camera engines",
        "",
        f"`cell bench tradeoff{' --quick' if quick else ''}`: {len({r['scene'] for r in rows})} "
        f"scenes; reference: the mean of the Mitsuba renders {reference} (seeds other than the "
        "measured ones). rel RMSE: over the pixels wholly on the part, after a least-squares "
        "exposure match, divided by the reference's mean (sim/study/tradeoff.py), with the "
        "reference's own noise (from its two seeds) removed in quadrature; tradeoff.csv also has "
        "the raw figure. Times are per image, median of repeated renders after a warm-up, each "
        "engine alone in its own process; Mitsuba's leave its scene building out. CPU time "
        "(all threads of the engine's process) is the steadier figure on a shared machine.",
        "",
    ]
    for em in ("projector", "screen"):
        if any(em in str(r["scene"]) for r in rows):
            out += [f"## {em} scenes", "", _by_config(rows, em), ""]
    if sp:
        out += [
            "## Speed-up of gl over Mitsuba at 1 % rel RMSE",
            "",
            "gl: its cheapest configuration (preset or explicit Quality) at or below 1 %; "
            "Mitsuba: log-log interpolation between the sample counts bracketing 1 % "
            "(extrapolated as 1/sqrt(spp) if none reaches it). In CPU time the cheapest "
            "configuration may differ (speedup.csv: gl_cpu_config).",
            "",
            _table(
                ["scene", "gl config", "gl ms", "mitsuba ms", "speed-up", "same in CPU time"],
                [
                    [
                        str(r["scene"]),
                        str(r.get("gl_config", "")),
                        _ms(float(r["gl_s"])),
                        _ms(float(r["mitsuba_s"])),
                        f"{float(r['speedup']):.1f}x",
                        f"{float(r.get('speedup_cpu', math.nan)):.1f}x",
                    ]
                    for r in sp
                ],
            ),
            "",
        ]
        for em, goal in (("projector", 10), ("screen", 5)):
            ratios = [float(r["speedup"]) for r in sp if r["emitter"] == em]
            if ratios:
                met = sum(x >= goal for x in ratios)
                out.append(
                    f"- {em}: median {statistics.median(ratios):.1f}x, min {min(ratios):.1f}x "
                    f"(target >= {goal}x: met on {met}/{len(ratios)})"
                )
        out.append("")
    if succ:
        out += [
            "## Success rate against quality",
            "",
            "Study success rates [%] (8-bit ideal sensor, chi = 1 DN, V-cavity G as in the study) "
            "of projector scenes at each GL preset and the numpy engine converged (8 x 8 "
            "supersamples, defects at a 0.0125 mm pitch): how far the number users act on moves "
            "with the preset.",
            "",
            _success(succ),
            "",
        ]
    return "\n".join(out)
