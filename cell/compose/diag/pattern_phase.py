"""``cell diag pattern-phase``: does the pattern's phase hide small defects? The largest change a
seeded defect makes in each capture under the pattern the screen twin showed and under the same
pattern rolled by a few projector pixels.

    cell diag pattern-phase runs/s4-shift200-v4:1009,1082,1189 \\
        runs/s5-shift200-v5:1005,1025 [--recipe PATH]

Renders at the nominal placement, ideal sensor, the recipe's exposure and regions
(:mod:`cell.compose.diag.nominal_render`), golden and defective, for each roll in ROLLS (dy, dx)
of the framebuffer (RUN/.frames/frame.npy: 7 px regions of the 0.6 mm interlaced-xy here). A
diagnostic for the next design step (a second exposure at another phase), not a test: no golden
bands exist for the rolled patterns, so the figures are raw changes in DN.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.compose.diag.nominal_render import NominalCamera, view_of
from cell.compose.shift_world import World
from cell.recipe.schema import load_recipe
from cell.results import shift_run
from cell.results.shift_run import ShiftRunError

ROLLS = [(0, 0), (0, 3), (3, 0), (3, 3), (0, 7), (7, 7)]


def phases(jobs: list[tuple[Path, set[int]]], recipe_path: Path) -> int:
    """Print, per run and serial, each capture's largest change under every roll."""
    rec = load_recipe(recipe_path)
    print(f"largest change [DN] per capture, for rolls (dy, dx) of the pattern: {ROLLS}")
    cam: NominalCamera | None = None  # one camera and renderer for every run
    for run, serials in jobs:
        chosen = [p for p in shift_run.manifest(run) if int(p["serial"]) in serials]
        missing = sorted(serials - {int(p["serial"]) for p in chosen})
        if missing:
            raise ShiftRunError(f"serial(s) {missing} are not in {Path(run) / 'manifest.json'}")
        fb = shift_run.frame(run)
        world = World.build(rec, chosen)
        cam = cam or NominalCamera(rec, world.golden)
        views = [view_of(np.roll(fb, r, axis=(0, 1)), rec.pattern.brightness_pct) for r in ROLLS]
        for p in chosen:
            s = int(p["serial"])
            if not p["truth"]["defects"]:
                print(f"{Path(run).name} {s}: a good part (no seeded defect)")
                continue
            d = p["truth"]["defects"][0]
            print(f"{Path(run).name} {s} {d['kind']} {d['size_mm']} mm")
            for i in range(len(rec.captures)):
                row = []
                for view in views:
                    g = cam.render(world.golden, i, view).astype(int)
                    dft = cam.render(world.by_serial[s], i, view).astype(int)
                    row.append(int(np.abs(dft - g).max()))
                if max(row) > 0:
                    print(f"   capture {i:2d}: {row}")
    return 0
