"""``cell diag defect-signal``: the ground-truth signal of seeded defects in a finished shift,
what the cell could have seen.

    cell diag defect-signal runs/s3-shift200 1071 1013 [--recipe PATH]

For each serial, renders the part with its seeded defect and the golden part at the nominal
placement from every capture of the recipe (:mod:`cell.compose.diag.nominal_render`: the
commanded pose, the pattern the screen twin showed, an ideal sensor at the recipe's exposure and
region), and prints per capture the largest change and how many pixels change by >= 6 DN (the
emblem recipe's band floor). A defect with a large change that the shift missed was lost to the
compare's bands, not to the physics. A diagnostic, not a test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.compose.diag.nominal_render import nominal_renders
from cell.recipe.schema import load_recipe
from cell.results import shift_run
from cell.results.shift_run import ShiftRunError

FLOOR_DN = 6


def signal(run: Path, recipe_path: Path, serials: list[int]) -> int:
    """Print each serial's seeded defects and, per capture that changes, the change."""
    recipe = load_recipe(recipe_path)
    parts = shift_run.manifest(run)
    chosen = [p for p in parts if int(p["serial"]) in serials]
    missing = sorted(set(serials) - {int(p["serial"]) for p in chosen})
    if missing:
        raise ShiftRunError(f"serial(s) {missing} are not in {Path(run) / 'manifest.json'}")
    last = None
    for s, i, g, d in nominal_renders(run, recipe, chosen):
        if s != last:
            p = next(p for p in chosen if int(p["serial"]) == s)
            print(s, [(x["kind"], x["size_mm"]) for x in p["truth"]["defects"]])
            last = s
        gi, di = g.astype(int), d.astype(int)
        diff = np.abs(di - gi).max(axis=-1)
        if diff.max() == 0:
            continue
        ys, xs = np.nonzero(diff)
        print(
            f"  capture {i:2d}: max {diff.max():3d} DN, {(diff >= FLOOR_DN).sum():4d} px >= "
            f"{FLOOR_DN} DN, {len(xs):4d} px changed, at ({xs.mean():.0f}, {ys.mean():.0f}) px; "
            f"golden there {gi[ys, xs].mean():.0f} DN, {(gi[ys, xs] >= 255).mean():.0%} saturated"
        )
    return 0
