"""Judge a finished shift's parts again with other detection settings, on its own golden data.

    .venv/bin/python scripts/band_sweep.py runs/s3-shift100-v3,runs/s3-shift100-v3b \
        var=7 var=7,local_shift_px=1 var=6,min_area_px=5

Each variant is a comma-separated list of KEY=VALUE: the band settings var (both sigma
multiples), abs (both floors), edge_px, envelope (0/1), envelope_dn, or any ThresholdModel field;
the compare settings min_area_px, local_shift_px, strong_dn. Unnamed settings are the recipe's.
For each run the bands are rebuilt from the golden data the shift taught (DIR/golden: mean, std,
taught range), every stored part is judged with every variant, and a table prints good parts
rejected and defective parts found (part level) with the serials that changed side. The settings
are judged on the parts that also chose them: confirm a pick on a fresh seed. No rendering; a
benchmark, not a test.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import shift_store

from cell.recipe import golden
from cell.recipe.schema import load_recipe
from cell.vision import compare as cmp
from cell.vision.variation import ThresholdModel, build

RECIPE = "recipes/emblem-interlaced-xy.yaml"
COMPARE_INT = ("min_area_px", "local_shift_px")


def variant(spec: str, th: ThresholdModel, st: cmp.CompareSettings):
    for item in spec.split(","):
        key, value = item.split("=", 1)
        if key in COMPARE_INT:
            st = dataclasses.replace(st, **{key: int(value)})
        elif key == "strong_dn":
            st = dataclasses.replace(st, strong_dn=float(value))
        elif key == "var":
            th = dataclasses.replace(th, var_bright=float(value), var_dark=float(value))
        elif key == "abs":
            th = dataclasses.replace(th, abs_bright=float(value), abs_dark=float(value))
        elif key == "edge_px":
            th = dataclasses.replace(th, edge_px=int(value))
        elif key == "envelope":
            th = dataclasses.replace(th, envelope=value == "1")
        elif key in {f.name for f in dataclasses.fields(ThresholdModel)}:
            th = dataclasses.replace(th, **{key: float(value)})
        else:
            raise SystemExit(f"band_sweep: unknown setting {key!r} in {spec!r}")
    return th, st


def judge_run(run: Path, rec, variants: dict) -> None:
    """Print the table of one run."""
    t0 = time.time()
    gs = golden.load(rec, golden.directory_of_run(run, rec))
    if gs is None:
        raise SystemExit(f"band_sweep: no golden data for {rec.name} in {run / 'golden'}")
    truth = shift_store.truth(run)
    paths = shift_store.image_paths(shift_store.connect(run))
    serials = sorted({s for s, _ in paths})
    models = {
        k: [
            build(m.mean, m.std, m.samples, th, m.version, m.upper.dtype, m.lo, m.hi)
            for m in gs.models
        ]
        for k, (th, _) in variants.items()
    }
    flagged: dict[str, set[int]] = {k: set() for k in variants}

    def judge(key: tuple[int, int]) -> tuple[int, dict[str, bool]]:
        serial, idx = key
        img = shift_store.read_image(run, paths[key])
        return serial, {
            k: cmp.compare(models[k][idx], img, st).defective for k, (_, st) in variants.items()
        }

    with ThreadPoolExecutor(2) as pool:
        for serial, verdicts in pool.map(judge, sorted(paths)):
            for k, bad in verdicts.items():
                if bad:
                    flagged[k].add(serial)
    good = [s for s in serials if not truth[s]]
    bad = [s for s in serials if truth[s]]
    print(f"{run}: {len(good)} good, {len(bad)} defective ({time.time() - t0:.0f} s)")
    print(f"  {'variant':44s} {'good rejected':>13} {'found':>9}  rejected / escaped serials")
    for k in variants:
        fr = [s for s in good if s in flagged[k]]
        esc = [s for s in bad if s not in flagged[k]]
        print(
            f"  {k:44s} {len(fr):>5} of {len(good):<5} {len(bad) - len(esc):>4}/{len(bad):<4}"
            f"  {fr[:10]} / {esc[:10]}"
        )


def main(argv: list[str]) -> int:
    recipe_arg = next((a for a in argv if a.startswith("--recipe=")), None)
    argv = [a for a in argv if not a.startswith("--recipe=")]
    if len(argv) < 2:
        print(__doc__)
        return 2
    rec = load_recipe(recipe_arg.split("=", 1)[1] if recipe_arg else RECIPE)
    base = golden.compare_settings_of(rec)
    variants = {spec: variant(spec, golden.thresholds_of(rec), base) for spec in argv[1:]}
    for run in (Path(r) for r in argv[0].split(",")):
        judge_run(run, rec, variants)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
