"""Where a shift's escapes were lost: the physics (no capture shows the defect beyond its
golden bands) or the shift (the bands show it at the nominal placement, the production image
did not).

    .venv/bin/python scripts/escape_audit.py runs/s4-shift200-v4 [--recipe=PATH] [--serials=A,B]

With --serials, only those parts, each listed with the captures that show it. DIR/golden may be
a link to another run's golden data (another recipe's teach of the same part), e.g. to ask
whether a later recipe would show an earlier shift's escapes.

For every defective part of the run, each capture is rendered at the nominal placement with and
without the part's seeded defects (scripts/defect_signal.py's renders: ideal sensor, the
recipe's exposure and region, the pattern the screen twin showed) and the defective render is
compared with the run's own golden data (DIR/golden), registration included. The defect is
"shown" by a capture when that compare finds a blob within MATCH_PX of the pixels the defect
changes and the golden render has none there. The table crosses shown / not shown with the
shift's own outcome (a reported defect within 1.5 mm of the seeded one, as in the report).
A diagnostic, not a test: about 4 s a part here.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import shift_store
from defect_signal import nominal_renders

from cell.recipe import golden
from cell.recipe.schema import load_recipe
from cell.vision import compare as cmp
from cell.vision.variation import VariationModel

MATCH_PX = 12.0
MATCH_MM = 1.5


def shown(
    model: VariationModel, settings: cmp.CompareSettings, g: np.ndarray, d: np.ndarray
) -> bool:
    diff = np.abs(d.astype(int) - g.astype(int)).max(axis=-1)
    if diff.max() == 0:
        return False
    ys, xs = np.nonzero(diff)

    def near(result: cmp.CompareResult) -> bool:
        for b in result.blobs:
            bx, by, bw, bh = b.bbox_px
            # Distance from the blob's box to the nearest changed pixel.
            dx = np.maximum(0, np.maximum(bx - xs, xs - (bx + bw - 1)))
            dy = np.maximum(0, np.maximum(by - ys, ys - (by + bh - 1)))
            if float(np.hypot(dx, dy).min()) <= MATCH_PX:
                return True
        return False

    return near(cmp.compare(model, d, settings)) and not near(cmp.compare(model, g, settings))


def main(argv: list[str]) -> int:
    recipe_arg = next((a for a in argv if a.startswith("--recipe=")), None)
    serials_arg = next((a for a in argv if a.startswith("--serials=")), None)
    only = {int(x) for x in serials_arg.split("=", 1)[1].split(",")} if serials_arg else None
    argv = [a for a in argv if not a.startswith(("--recipe=", "--serials="))]
    if len(argv) != 1:
        print(__doc__)
        return 2
    run = Path(argv[0])
    rec = load_recipe(
        recipe_arg.split("=", 1)[1] if recipe_arg else "recipes/emblem-interlaced-xy.yaml"
    )
    gs = golden.load(rec, golden.directory_of_run(run, rec))
    if gs is None:
        raise SystemExit(f"escape_audit: no golden data in {run / 'golden'}")
    settings = golden.compare_settings_of(rec)
    manifest = shift_store.manifest(run)
    db = shift_store.connect(run)
    verdict = {int(s): v for s, v in db.execute("SELECT serial, verdict FROM parts")}
    reported: dict[int, list[tuple[float, float, float]]] = {}
    for s, x, y, z in db.execute(
        "SELECT p.serial, d.x_mm, d.y_mm, d.z_mm FROM defects d JOIN parts p ON p.id = d.part_id"
        " WHERE d.x_mm IS NOT NULL"
    ):
        reported.setdefault(int(s), []).append((x, y, z))
    chosen = [
        p
        for p in manifest
        if p["truth"]["defects"]
        and verdict.get(int(p["serial"])) in ("OK", "NOK", "INCOMPLETE")
        and (only is None or int(p["serial"]) in only)
    ]
    by_capture: dict[int, list[int]] = {}
    for s, i, g, d in nominal_renders(run, rec, chosen):
        if shown(gs.models[i], settings, g, d):
            by_capture.setdefault(s, []).append(i)
    table = {(a, b): 0 for a in (True, False) for b in (True, False)}
    print(f"{'serial':>6} {'kind':7} {'size':>5}  {'shown by captures':24} shift")
    for p in chosen:
        s = int(p["serial"])
        point = p["truth"]["defects"][0]["point_mm"]
        found = verdict[s] == "NOK" and (
            s not in reported or any(math.dist(point, r) <= MATCH_MM for r in reported[s])
        )
        caps = by_capture.get(s, [])
        table[(bool(caps), found)] += 1
        if not found or not caps or only is not None:
            d = p["truth"]["defects"][0]
            print(
                f"{s:>6} {d['kind']:7} {d['size_mm']:5.2f}  {caps!s:24} "
                f"{'found' if found else 'ESCAPED'}"
            )
    print()
    print(f"{'':22} {'found':>6} {'escaped':>8}")
    for vis in (True, False):
        label = "shown at nominal" if vis else "not shown at nominal"
        print(f"{label:22} {table[(vis, True)]:>6} {table[(vis, False)]:>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
