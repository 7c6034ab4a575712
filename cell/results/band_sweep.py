"""``cell diag band-sweep``: judge a finished shift's parts again with other detection settings,
on its own golden data.

    cell diag band-sweep runs/s3-shift100-v3,runs/s3-shift100-v3b \\
        var=7 var=7,local_shift_px=1 var=6,min_area_px=5

Each variant is a comma-separated list of KEY=VALUE: the band settings var (both sigma
multiples), abs (both floors), edge_px, envelope (0/1), envelope_dn, or any ThresholdModel field;
the compare settings min_area_px, local_shift_px, strong_dn. Unnamed settings are the recipe's.
For each run the bands are rebuilt from the golden data the shift taught (RUN/golden: mean, std,
taught range), every stored part is judged with every variant, and a table prints good parts
rejected and defective parts found (part level) with the serials that changed side. The settings
are judged on the parts that also chose them: confirm a pick on a fresh seed. No rendering; a
benchmark, not a test.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from cell.recipe import golden
from cell.recipe.schema import Recipe, load_recipe
from cell.results import shift_run
from cell.vision import compare as cmp
from cell.vision.variation import ThresholdModel, VariationModel, build

COMPARE_INT = ("min_area_px", "local_shift_px")
Variant = tuple[ThresholdModel, cmp.CompareSettings]


class VariantError(ValueError):
    """A variant spec that names an unknown setting or gives a bad value."""


def variant(spec: str, th: ThresholdModel, st: cmp.CompareSettings) -> Variant:
    """The bands and compare settings of one variant spec; :class:`VariantError` naming the bad
    item (the settings' own checks included)."""
    try:
        return _apply(spec, th, st)
    except VariantError:
        raise
    except ValueError as exc:  # ThresholdModel's / CompareSettings' own checks
        raise VariantError(f"variant {spec!r}: {exc}") from None


def _apply(spec: str, th: ThresholdModel, st: cmp.CompareSettings) -> Variant:
    fields = {f.name for f in dataclasses.fields(ThresholdModel)}
    for item in spec.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise VariantError(f"variant {spec!r}: {item!r} is not KEY=VALUE")

        def number(kind: type[float] | type[int], key: str = key, value: str = value) -> float:
            try:
                return kind(value)
            except ValueError:
                what = "an integer" if kind is int else "a number"
                raise VariantError(f"variant {spec!r}: {key}={value!r} is not {what}") from None

        if key in COMPARE_INT:
            st = dataclasses.replace(st, **{key: int(number(int))})
        elif key == "strong_dn":
            st = dataclasses.replace(st, strong_dn=number(float))
        elif key == "var":
            th = dataclasses.replace(th, var_bright=number(float), var_dark=number(float))
        elif key == "abs":
            th = dataclasses.replace(th, abs_bright=number(float), abs_dark=number(float))
        elif key == "edge_px":
            th = dataclasses.replace(th, edge_px=int(number(int)))
        elif key == "envelope":
            if value not in ("0", "1"):
                raise VariantError(f"variant {spec!r}: envelope is 0 or 1, not {value!r}")
            th = dataclasses.replace(th, envelope=value == "1")
        elif key in fields:
            other: dict[str, Any] = {key: number(float)}
            th = dataclasses.replace(th, **other)
        else:
            raise VariantError(f"variant {spec!r}: unknown setting {key!r}")
    return th, st


def variants_of(recipe: Recipe, specs: list[str]) -> dict[str, Variant]:
    base = golden.compare_settings_of(recipe)
    return {spec: variant(spec, golden.thresholds_of(recipe), base) for spec in specs}


def judge_run(run: Path, recipe: Recipe, variants: dict[str, Variant]) -> None:
    """Print the table of one run."""
    t0 = time.monotonic()
    gs = shift_run.golden_of(run, recipe)
    truth = shift_run.truth(run)
    paths = {  # the shift's parts (those of the manifest)
        k: v
        for k, v in shift_run.image_paths(shift_run.read_finished(run)).items()
        if k[0] in truth
    }
    serials = sorted({s for s, _ in paths})
    models: dict[str, list[VariationModel]] = {
        k: [
            build(m.mean, m.std, m.samples, th, m.version, m.upper.dtype, m.lo, m.hi)
            for m in gs.models
        ]
        for k, (th, _) in variants.items()
    }
    flagged: dict[str, set[int]] = {k: set() for k in variants}

    def judge(key: tuple[int, int]) -> tuple[int, dict[str, bool]]:
        serial, idx = key
        img = shift_run.read_image(run, paths[key])
        return serial, {
            k: cmp.compare(models[k][idx], img, st).defective for k, (_, st) in variants.items()
        }

    with ThreadPoolExecutor(2) as pool:
        for serial, verdicts in pool.map(judge, sorted(paths)):
            for k, rejected in verdicts.items():
                if rejected:
                    flagged[k].add(serial)
    good = [s for s in serials if not truth[s]]
    bad = [s for s in serials if truth[s]]
    print(f"{run}: {len(good)} good, {len(bad)} defective ({time.monotonic() - t0:.0f} s)")
    print(f"  {'variant':44s} {'good rejected':>13} {'found':>9}  rejected / escaped serials")
    for k in variants:
        fr = [s for s in good if s in flagged[k]]
        esc = [s for s in bad if s not in flagged[k]]
        print(
            f"  {k:44s} {len(fr):>5} of {len(good):<5} {len(bad) - len(esc):>4}/{len(bad):<4}"
            f"  {fr[:10]} / {esc[:10]}"
        )


def sweep(runs: list[Path], recipe_path: Path, specs: list[str]) -> int:
    """The table of every run for every variant (:class:`VariantError` on a bad variant, before
    any judging)."""
    recipe = load_recipe(recipe_path)
    variants = variants_of(recipe, specs)
    for run in runs:
        judge_run(run, recipe, variants)
    return 0
