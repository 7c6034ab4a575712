"""How the false-reject rate moves with the number of taught parts, from a finished shift.

    .venv/bin/python scripts/teach_size_bench.py runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 20 40 60 80
    .venv/bin/python scripts/teach_size_bench.py --spread runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 40
    .venv/bin/python scripts/teach_size_bench.py --envelope=3 runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 40

Teaches each capture from N good parts' stored images (the shift's own production images,
registered as the cell teaches), judges every other part with the recipe's detection settings,
and prints a table (part level: a part is rejected when any capture has a blob). The N parts are
the first N by serial, or with ``--spread`` the N whose placements are most spread out
(farthest-point sampling of their per-capture registration shifts, a proxy for the placement):
a teach set that covers the placement tolerance instead of sampling it. With --spread the
judged parts lie inside the taught spread by construction, so its figure is optimistic.
No rendering: it reads DIR/store. A benchmark, not a test.
"""

from __future__ import annotations

import dataclasses
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import shift_store

from cell.recipe.golden import compare_settings_of, teach_capture, thresholds_of
from cell.recipe.schema import load_recipe
from cell.vision import compare as cmp


def main(argv: list[str]) -> int:
    spread = "--spread" in argv
    envelope = next((a for a in argv if a.startswith("--envelope")), None)
    var = next((a for a in argv if a.startswith("--var=")), None)
    edge = next((a for a in argv if a.startswith("--edge=")), None)
    argv = [
        a for a in argv if a != "--spread" and not a.startswith(("--envelope", "--edge=", "--var="))
    ]
    if len(argv) < 3:
        print(__doc__)
        return 2
    run, recipe = Path(argv[0]), load_recipe(argv[1])
    sizes = [int(n) for n in argv[2:]]
    truth = shift_store.truth(run)
    db = shift_store.connect(run)
    paths = shift_store.image_paths(db)
    # A running shift's store: only the parts finished so far (all their captures stored).
    finished = {s for s, _ in paths}
    truth = {s: bad for s, bad in truth.items() if s in finished}

    def image(serial: int, idx: int) -> np.ndarray:
        return shift_store.read_image(run, paths[(serial, idx)])

    thresholds = thresholds_of(recipe)
    if envelope:  # --envelope or --envelope=DN: the taught range widens the bands
        margin = float(envelope.split("=", 1)[1]) if "=" in envelope else thresholds.envelope_dn
        thresholds = dataclasses.replace(thresholds, envelope=True, envelope_dn=margin)
    if var:  # --var=K: both bands' multiple of the taught standard deviation
        k = float(var.split("=", 1)[1])
        thresholds = dataclasses.replace(thresholds, var_bright=k, var_dark=k)
    if edge:  # --edge=N: the bands' dilation radius instead of the recipe's
        thresholds = dataclasses.replace(thresholds, edge_px=int(edge.split("=", 1)[1]))
    print(f"bands: {thresholds}")
    settings = compare_settings_of(recipe)
    good = sorted(s for s, bad in truth.items() if not bad)
    shifts: dict[int, list[float]] = {}
    for serial, dx, dy in db.execute(
        "SELECT p.serial, c.dx_px, c.dy_px FROM captures c JOIN parts p ON p.id = c.part_id"
        " ORDER BY c.idx"
    ):
        shifts.setdefault(int(serial), []).extend([dx or 0.0, dy or 0.0])
    bad = sorted(s for s, is_bad in truth.items() if is_bad)
    print(f"{'taught':>6} {'good judged':>11} {'rejected':>8} {'rate':>6} {'defective NOK':>13}")
    for n in sizes:
        order = _spread_order(good, shifts, n) if spread else good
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


def _spread_order(good: list[int], shifts: dict[int, list[float]], n: int) -> list[int]:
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


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
