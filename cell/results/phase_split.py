"""``cell diag phase-split``: what each pattern phase of a shift found on its own, the verdicts a
recipe with only the unshifted exposures, only the shifted ones, or all of them would have given
the same parts.

    cell diag phase-split runs/s6-shift200-v6 [--recipe PATH]

Every capture is taught and compared on its own (cell.recipe.golden), so a subset of a shift's
captures is exactly what a recipe with fewer exposures decides from the same images: a part is
NOK when a capture of the subset reported a defect, INCOMPLETE when the shift gave it that (a
fault is not undone by looking at fewer images), else OK. Found and false-reject rates follow the
shift report (cell.results.report: a reported defect within 1.5 mm of the seeded one). Prints a
table and, last, one JSON object.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cell.recipe.schema import load_recipe
from cell.results import shift_run
from cell.results.report import SeededDefect, ShiftPart, summarise
from cell.status import Verdict


def subsets(recipe_path: Path) -> dict[str, set[int]]:
    """Capture indexes of the recipe's unshifted and shifted exposures, and of all of them."""
    recipe = load_recipe(recipe_path)
    shifts = [c.pattern_shift for c in recipe.captures]
    plain = {i for i, s in enumerate(shifts) if s == (0.0, 0.0)}
    return {
        "unshifted": plain,
        "shifted": set(range(len(shifts))) - plain,
        "all": set(range(len(shifts))),
    }


def parts_for(
    stored: dict[int, shift_run.StoredPart], truth: dict[int, dict[str, Any]], captures: set[int]
) -> list[ShiftPart]:
    """The shift's finished parts as a recipe of only ``captures`` would have judged them."""
    out = []
    for serial, part in sorted(stored.items()):
        if serial not in truth:
            continue  # not one of the shift's parts
        index_of = {c.id: c.index for c in part.captures}
        blobs = [
            d
            for d in part.defects
            if d.capture_id is not None and index_of.get(d.capture_id) in captures
        ]
        if blobs:
            verdict = Verdict.NOK
        elif part.row.verdict == Verdict.INCOMPLETE:
            verdict = Verdict.INCOMPLETE
        else:
            verdict = Verdict.OK
        seeded = [
            SeededDefect(d["kind"], d["size_mm"], tuple(d["point_mm"]))
            for d in truth[serial]["defects"]
        ]
        placed = [d.point_mm for d in blobs if d.point_mm is not None]
        out.append(ShiftPart(serial, seeded, verdict, reported_mm=placed))
    return out


def split(run: Path, recipe_path: Path) -> dict[str, Any]:
    """Per subset (unshifted, shifted, all): the shift summary of its verdicts, with the escaped
    and rejected good serials; prints the table."""
    stored = shift_run.read_finished(run)
    truth = {int(p["serial"]): p["truth"] for p in shift_run.manifest(run)}
    result: dict[str, Any] = {}
    print(f"{'exposures':<10} {'n':>3} {'found':>9} {'rate':>7} {'good rejected':>14}  by kind")
    for name, caps in subsets(recipe_path).items():
        parts = parts_for(stored, truth, caps)
        s = summarise(parts)
        bad = [p for p in parts if p.good and p.verdict != Verdict.OK]
        good = [p for p in parts if p.good]
        found = sum(f for f, _ in s.by_kind.values())
        seeded = sum(n for _, n in s.by_kind.values())
        kinds = ", ".join(f"{k} {f}/{n}" for k, (f, n) in s.by_kind.items())
        rate = f"{100 * s.detection_rate:.1f}%" if s.detection_rate is not None else "-"
        print(
            f"{name:<10} {len(caps):>3} {found:>4}/{seeded:<4} {rate:>7} "
            f"{len(bad):>6}/{len(good):<7}  {kinds}"
        )
        result[name] = {
            "captures": len(caps),
            **s.to_dict(),
            "escaped_serials": [p.serial for p in parts if not p.good and p.verdict == Verdict.OK],
            "rejected_good_serials": [p.serial for p in bad],
        }
    return result


def main(run: Path, recipe_path: Path) -> int:
    """The table, then one JSON object (its last line)."""
    print(json.dumps(split(run, recipe_path)))
    return 0
