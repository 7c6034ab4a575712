"""``cell diag escape-audit``: where a shift's escapes were lost, the physics (no capture shows
the defect beyond its golden bands) or the shift (the bands show it at the nominal placement,
the production image did not).

    cell diag escape-audit runs/s4-shift200-v4 [--recipe PATH] [--serials A,B]

With --serials, only those parts, each listed with the captures that show it. RUN/golden may be
a link to another run's golden data (another recipe's teach of the same part), e.g. to ask
whether a later recipe would show an earlier shift's escapes.

For every defective part of the run, each capture is rendered at the nominal placement with and
without the part's seeded defects (:mod:`cell.compose.diag.nominal_render`: ideal sensor, the
recipe's exposure and region, the pattern the screen twin showed) and the defective render is
compared with the run's own golden data, registration included. The defect is "shown" by a
capture when that compare finds a blob within MATCH_PX of the pixels the defect changes and the
golden render has none there. The table crosses shown / not shown with the shift's own outcome
(a reported defect within 1.5 mm of the seeded one, as in the report). A diagnostic, not a
test: about 4 s a part here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cell.compose.diag.nominal_render import nominal_renders
from cell.recipe import golden
from cell.recipe.schema import load_recipe
from cell.results import shift_run
from cell.status import Verdict
from cell.vision import compare as cmp
from cell.vision.variation import VariationModel

MATCH_PX = 12.0
MATCH_MM = 1.5


def shown(
    model: VariationModel, settings: cmp.CompareSettings, g: np.ndarray, d: np.ndarray
) -> bool:
    """Whether the compare shows the change from golden ``g`` to defective ``d``: a blob near
    the changed pixels in ``d``'s compare and none there in ``g``'s."""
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


def audit(run: Path, recipe_path: Path, only: set[int] | None = None) -> int:
    """Print the escapes (with ``only``: those parts) and the shown x found table."""
    recipe = load_recipe(recipe_path)
    gs = shift_run.golden_of(run, recipe)
    settings = golden.compare_settings_of(recipe)
    manifest = shift_run.manifest(run)
    stored = shift_run.read_finished(run)
    reported = {
        serial: [d.point_mm for d in part.defects if d.point_mm is not None]
        for serial, part in stored.items()
    }
    chosen = [
        p
        for p in manifest
        if p["truth"]["defects"]
        and int(p["serial"]) in stored
        and (only is None or int(p["serial"]) in only)
    ]
    by_capture: dict[int, list[int]] = {}
    for s, i, g, d in nominal_renders(run, recipe, chosen):
        if shown(gs.models[i], settings, g, d):
            by_capture.setdefault(s, []).append(i)
    table = {(a, b): 0 for a in (True, False) for b in (True, False)}
    print(f"{'serial':>6} {'kind':7} {'size':>5}  {'shown by captures':24} shift")
    for p in chosen:
        s = int(p["serial"])
        point = p["truth"]["defects"][0]["point_mm"]
        found = stored[s].row.verdict == Verdict.NOK and (
            not reported[s] or any(math.dist(point, r) <= MATCH_MM for r in reported[s])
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
