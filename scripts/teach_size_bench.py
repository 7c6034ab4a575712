"""How the false-reject rate moves with the number of taught parts, from a finished shift.

    .venv/bin/python scripts/teach_size_bench.py runs/s2-shift200 recipes/emblem-interlaced-xy.yaml 20 40 60 80

Teaches each capture from the first N good parts' stored images (the shift's own production
images, registered as the cell teaches), judges every other part with the recipe's detection
settings, and prints a table (part level: a part is rejected when any capture has a blob).
No rendering: it reads DIR/store. A benchmark, not a test.
"""

from __future__ import annotations

import json
import sqlite3
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from cell.recipe.golden import teach_capture, thresholds_of
from cell.recipe.schema import load_recipe
from cell.vision import compare as cmp


def main(argv: list[str]) -> int:
    if len(argv) < 3:
        print(__doc__)
        return 2
    run, recipe = Path(argv[0]), load_recipe(argv[1])
    sizes = [int(n) for n in argv[2:]]
    manifest = json.loads((run / "manifest.json").read_text())
    parts = manifest["parts"] if isinstance(manifest, dict) else manifest
    truth = {int(p["serial"]): bool(p["truth"]["defects"]) for p in parts}
    db = sqlite3.connect(f"file:{run / 'store' / 'results.sqlite'}?mode=ro", uri=True)
    paths = {
        (int(s), int(i)): p
        for s, i, p in db.execute(
            "SELECT p.serial, c.idx, c.image_path FROM captures c JOIN parts p ON p.id = c.part_id"
        )
    }

    def image(serial: int, idx: int) -> np.ndarray:
        raw = cv2.imread(str(run / "store" / paths[(serial, idx)]))
        return np.ascontiguousarray(raw[..., ::-1])

    d = recipe.detection
    settings = cmp.CompareSettings(
        min_quality=d.min_quality,
        max_shift_px=d.max_shift_px,
        min_area_px=d.min_area_px,
        strong_dn=d.strong_dn,
        local_shift_px=d.local_shift_px,
    )
    good = sorted(s for s, bad in truth.items() if not bad)
    bad = sorted(s for s, is_bad in truth.items() if is_bad)
    print(f"{'taught':>6} {'good judged':>11} {'rejected':>8} {'rate':>6} {'defective NOK':>13}")
    for n in sizes:
        train, test = good[:n], good[n:]
        nok = dict.fromkeys(test + bad, False)
        for idx in range(len(recipe.captures)):
            model = teach_capture([image(s, idx) for s in train], thresholds_of(recipe))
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


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
