"""scripts/phase_split.py: a shift's verdicts from a subset of its exposures, on a tiny store."""

from __future__ import annotations

import json
import sqlite3
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import phase_split  # noqa: E402


def _run(tmp_path: Path) -> tuple[Path, Path]:
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    two = "captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n"
    two += "  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300, pattern_shift: {x: 0.5, y: 0.5}}\n"
    recipe = tmp_path / "r.yaml"
    recipe.write_text(
        text.replace("captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n", two)
    )
    run = tmp_path / "run"
    (run / "store").mkdir(parents=True)
    defect = {"kind": "crack", "size_mm": 0.5, "point_mm": [1.0, 2.0, 3.0]}
    parts = [
        {"serial": 1, "truth": {"defects": []}},
        {"serial": 2, "truth": {"defects": [defect]}},  # seen by the shifted exposure only
        {"serial": 3, "truth": {"defects": [defect]}},  # a fault: INCOMPLETE stays so
    ]
    (run / "manifest.json").write_text(json.dumps({"parts": parts}))
    db = sqlite3.connect(run / "store" / "results.sqlite")
    db.executescript(
        "CREATE TABLE parts (id INTEGER PRIMARY KEY, serial INTEGER, verdict TEXT);"
        "CREATE TABLE captures (id INTEGER PRIMARY KEY, part_id INTEGER, idx INTEGER);"
        "CREATE TABLE defects (id INTEGER PRIMARY KEY, part_id INTEGER, capture_id INTEGER,"
        " x_mm REAL, y_mm REAL, z_mm REAL);"
        "INSERT INTO parts VALUES (1, 1, 'OK'), (2, 2, 'NOK'), (3, 3, 'INCOMPLETE');"
        "INSERT INTO captures VALUES (1, 1, 0), (2, 1, 1), (3, 2, 0), (4, 2, 1), (5, 3, 0);"
        "INSERT INTO defects VALUES (1, 2, 4, 1.2, 2.0, 3.0);"
    )
    db.commit()
    db.close()
    return run, recipe


def test_subsets_decide_from_their_own_captures(tmp_path: Path) -> None:
    run, recipe = _run(tmp_path)
    subsets = phase_split.subsets(recipe)
    assert subsets == {"unshifted": {0}, "shifted": {1}, "all": {0, 1}}
    verdicts = {
        name: {p.serial: p.verdict for p in phase_split.parts_for(run, caps)}
        for name, caps in subsets.items()
    }
    assert verdicts["unshifted"] == {1: "OK", 2: "OK", 3: "INCOMPLETE"}
    assert verdicts["shifted"] == verdicts["all"] == {1: "OK", 2: "NOK", 3: "INCOMPLETE"}


def test_main_prints_a_table_and_json(tmp_path: Path, capsys) -> None:
    run, recipe = _run(tmp_path)
    assert phase_split.main([str(run), f"--recipe={recipe}"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["unshifted"]["escaped_serials"] == [2]
    assert last["all"]["by_kind"]["crack"] == {"found": 1, "seeded": 2}
