"""``cell diag teach-size``: how the false-reject rate moves with the number of taught parts, from
a finished shift.

    cell diag teach-size runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 20 40 60 80
    cell diag teach-size --spread runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 40
    cell diag teach-size --envelope 3 runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 40

Teaches each capture from N good parts' stored images (the shift's own production images,
registered as the cell teaches), judges every other part with the recipe's detection settings,
and prints a table (part level: a part is rejected when any capture has a blob). The N parts are
the first N by serial, or with ``--spread`` the N whose placements are most spread out
(farthest-point sampling of their per-capture registration shifts, a proxy for the placement):
a teach set that covers the placement tolerance instead of sampling it. With --spread the
judged parts lie inside the taught spread by construction, so its figure is optimistic.
No rendering: it reads RUN/store. A benchmark, not a test.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from cell.recipe.golden import compare_settings_of, teach_capture, thresholds_of
from cell.recipe.schema import load_recipe
from cell.results import shift_run
from cell.results.shift_run import ShiftRunError
from cell.vision import compare as cmp


def spread_order(good: list[int], shifts: dict[int, list[float]], n: int) -> list[int]:
    """The n most spread-out parts first (farthest-point sampling), then the rest."""
    x = np.array([shifts[s] for s in good])
    chosen = [int(np.argmax(np.linalg.norm(x - x.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(x - x[chosen[0]], axis=1)
    while len(chosen) < min(n, len(good)):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(x - x[k], axis=1))
    rest = [s for k, s in enumerate(good) if k not in set(chosen)]
    return [good[k] for k in chosen] + rest


def bench(
    run: Path,
    recipe_path: Path,
    sizes: list[int],
    *,
    spread: bool = False,
    envelope: bool = False,
    envelope_dn: float | None = None,
    var: float | None = None,
    edge_px: int | None = None,
) -> int:
    """Print the table: one row per teach size in ``sizes``. ``envelope``: the taught range
    widens the bands by ``envelope_dn`` (None: the recipe's margin); ``var``: both bands'
    multiple of the taught standard deviation; ``edge_px``: the bands' dilation radius."""
    recipe = load_recipe(recipe_path)
    truth = shift_run.truth(run)
    stored = shift_run.read_finished(run)
    paths = shift_run.image_paths(stored)
    # A running shift's store: only the parts finished so far (all their captures stored).
    finished = {s for s, _ in paths}
    truth = {s: bad for s, bad in truth.items() if s in finished}
    good = sorted(s for s, bad in truth.items() if not bad)
    if len(good) < max(sizes):
        raise ShiftRunError(
            f"{run} holds {len(good)} finished good part(s) with images: too few to teach "
            f"{max(sizes)}"
        )

    def image(serial: int, idx: int) -> np.ndarray:
        return shift_run.read_image(run, paths[(serial, idx)])

    thresholds = thresholds_of(recipe)
    if envelope:
        margin = thresholds.envelope_dn if envelope_dn is None else envelope_dn
        thresholds = dataclasses.replace(thresholds, envelope=True, envelope_dn=margin)
    if var is not None:
        thresholds = dataclasses.replace(thresholds, var_bright=var, var_dark=var)
    if edge_px is not None:
        thresholds = dataclasses.replace(thresholds, edge_px=edge_px)
    print(f"bands: {thresholds}")
    settings = compare_settings_of(recipe)
    shifts = {
        serial: [v for c in part.captures for v in (c.dx_px or 0.0, c.dy_px or 0.0)]
        for serial, part in stored.items()
    }
    bad = sorted(s for s, is_bad in truth.items() if is_bad)
    print(f"{'taught':>6} {'good judged':>11} {'rejected':>8} {'rate':>6} {'defective NOK':>13}")
    for n in sizes:
        order = spread_order(good, shifts, n) if spread else good
        train, test = order[:n], order[n:]
        nok = dict.fromkeys(test + bad, False)
        for idx in range(len(recipe.captures)):
            model = teach_capture([image(s, idx) for s in train], thresholds)
            with ThreadPoolExecutor(2) as pool:
                verdicts = pool.map(
                    lambda s, i=idx, m=model: (s, cmp.compare(m, image(s, i), settings).defective),
                    list(nok),
                )
                for s, flagged in verdicts:
                    nok[s] |= flagged
        rejected = sum(nok[s] for s in test)
        rate = rejected / len(test) if test else float("nan")
        caught = sum(nok[s] for s in bad)
        print(f"{n:>6} {len(test):>11} {rejected:>8} {rate:>6.1%} {caught:>6}/{len(bad)}")
    return 0
