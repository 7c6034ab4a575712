"""What each pattern phase of a shift found on its own: the verdicts a recipe with only the
unshifted exposures, only the shifted ones, or all of them would have given the same parts.

    .venv/bin/python scripts/phase_split.py runs/s6-shift200-v6 [--recipe=PATH]

Every capture is taught and compared on its own (cell.recipe.golden), so a subset of a shift's
captures is exactly what a recipe with fewer exposures decides from the same images: a part is
NOK when a capture of the subset reported a defect, INCOMPLETE when the shift gave it that (a
fault is not undone by looking at fewer images), else OK. Found and false-reject rates follow the
shift report (cell.results.report: a reported defect within 1.5 mm of the seeded one). Prints a
table and, last, one JSON object.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import shift_store

from cell.recipe.schema import load_recipe
from cell.results.report import SeededDefect, ShiftPart, summarise

DEFAULT_RECIPE = Path("recipes/emblem-interlaced-xy.yaml")


def subsets(recipe_path: Path) -> dict[str, set[int]]:
    recipe = load_recipe(recipe_path)
    shifts = [c.pattern_shift for c in recipe.captures]
    plain = {i for i, s in enumerate(shifts) if s == (0.0, 0.0)}
    return {
        "unshifted": plain,
        "shifted": set(range(len(shifts))) - plain,
        "all": set(range(len(shifts))),
    }


def parts_for(run: Path, captures: set[int]) -> list[ShiftPart]:
    db = shift_store.connect(run)
    found: dict[int, list[tuple[float, float, float] | None]] = defaultdict(list)
    rows = db.execute(
        "SELECT p.serial, c.idx, d.x_mm, d.y_mm, d.z_mm FROM defects d"
        " JOIN captures c ON c.id = d.capture_id JOIN parts p ON p.id = d.part_id"
    )
    for serial, idx, x, y, z in rows:
        if idx in captures:
            found[int(serial)].append(None if x is None else (x, y, z))
    truth = {int(p["serial"]): p["truth"] for p in shift_store.manifest(run)}
    out = []
    for serial, verdict in db.execute(
        "SELECT serial, verdict FROM parts WHERE verdict IS NOT NULL"
    ):
        blobs = found.get(int(serial), [])
        if blobs:
            v = "NOK"
        elif verdict == "INCOMPLETE":
            v = "INCOMPLETE"
        else:
            v = "OK"
        seeded = [
            SeededDefect(d["kind"], d["size_mm"], tuple(d["point_mm"]))
            for d in truth[int(serial)]["defects"]
        ]
        placed = [b for b in blobs if b is not None]
        out.append(ShiftPart(int(serial), seeded, v, reported_mm=placed))
    return out


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith("--")]
    opts = dict(a[2:].split("=", 1) for a in argv if a.startswith("--") and "=" in a)
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    run = Path(args[0])
    recipe = Path(opts.get("recipe", DEFAULT_RECIPE))
    result = {}
    print(f"{'exposures':<10} {'n':>3} {'found':>9} {'rate':>7} {'good rejected':>14}  by kind")
    for name, caps in subsets(recipe).items():
        parts = parts_for(run, caps)
        s = summarise(parts)
        bad = [p for p in parts if p.good and p.verdict != "OK"]
        good = [p for p in parts if p.good]
        found = sum(f for f, _ in s.by_kind.values())
        seeded = sum(n for _, n in s.by_kind.values())
        kinds = ", ".join(f"{k} {f}/{n}" for k, (f, n) in s.by_kind.items())
        rate = f"{100 * s.detection_rate:.1f}%" if s.detection_rate is not None else "-"
        print(
            f"{name:<10} {len(caps):>3} {found:>4}/{seeded:<4} {rate:>7} "
            f"{len(bad):>6}/{len(good):<7}  {kinds}"
        )
        escaped = [p.serial for p in parts if not p.good and p.verdict == "OK"]
        result[name] = {
            "captures": len(caps),
            **s.to_dict(),
            "escaped_serials": escaped,
            "rejected_good_serials": [p.serial for p in bad],
        }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
