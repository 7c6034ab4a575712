"""``cell diag phase-split``: a shift's verdicts from a subset of its exposures, on a tiny store
written and read through the store's API."""

from __future__ import annotations

import json
from pathlib import Path

from cell.cli import main as cell_main
from cell.cycle import CaptureOutcome, Defect
from cell.results import phase_split, shift_run
from cell.results.store import ResultStore
from cell.status import Verdict

ROOT = Path(__file__).resolve().parents[1]


def _capture(store: ResultStore, part_id: int, idx: int) -> int:
    return store.add_capture(
        part_id,
        idx,
        yaw_deg=0.0,
        pitch_deg=0.0,
        image_path=None,
        overlay_path=None,
        dx_px=0.0,
        dy_px=0.0,
        quality=1.0,
        outcome=CaptureOutcome.CLEAN,
        reason="",
    )


def _run(tmp_path: Path) -> tuple[Path, Path]:
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    two = "captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n"
    two += "  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300, pattern_shift: {x: 0.5, y: 0.5}}\n"
    recipe = tmp_path / "r.yaml"
    recipe.write_text(
        text.replace("captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n", two)
    )
    run = tmp_path / "run"
    run.mkdir()
    defect = {"kind": "crack", "size_mm": 0.5, "point_mm": [1.0, 2.0, 3.0]}
    parts = [
        {"serial": 1, "truth": {"defects": []}},
        {"serial": 2, "truth": {"defects": [defect]}},  # seen by the shifted exposure only
        {"serial": 3, "truth": {"defects": [defect]}},  # a fault: INCOMPLETE stays so
        {"serial": 4, "truth": {"defects": []}},  # still in its cycle: left out
    ]
    (run / "manifest.json").write_text(json.dumps({"parts": parts}))
    with ResultStore(run / "store") as store:
        ok = store.begin_part(1, 1)
        _capture(store, ok, 0)
        _capture(store, ok, 1)
        store.finish_part(ok, Verdict.OK, "clean", 1.0)
        nok = store.begin_part(2, 1)
        _capture(store, nok, 0)
        shifted = _capture(store, nok, 1)
        blob = Defect(1, "dark", 9, 20.0, (10.0, 12.0), point_mm=(1.2, 2.0, 3.0))
        store.add_defect(nok, shifted, blob)
        store.finish_part(nok, Verdict.NOK, "1 defect", 1.0)
        fault = store.begin_part(3, 1)
        _capture(store, fault, 0)
        store.finish_part(fault, Verdict.INCOMPLETE, "camera: no frame", 1.0)
    return run, recipe


def _leave_in_cycle(run: Path) -> ResultStore:
    """A controller still writing: serial 4 begun, not finished (the store stays open)."""
    store = ResultStore(run / "store")
    store.open()
    store.begin_part(4, 1)
    return store


def test_subsets_decide_from_their_own_captures(tmp_path: Path) -> None:
    run, recipe = _run(tmp_path)
    subsets = phase_split.subsets(recipe)
    assert subsets == {"unshifted": {0}, "shifted": {1}, "all": {0, 1}}
    writer = _leave_in_cycle(run)
    try:
        stored = shift_run.read_finished(run)  # read-only beside the live writer
    finally:
        writer.close()
    assert sorted(stored) == [1, 2, 3]
    truth = {int(p["serial"]): p["truth"] for p in shift_run.manifest(run)}
    verdicts = {
        name: {p.serial: p.verdict for p in phase_split.parts_for(stored, truth, caps)}
        for name, caps in subsets.items()
    }
    assert verdicts["unshifted"] == {1: "OK", 2: "OK", 3: "INCOMPLETE"}
    assert verdicts["shifted"] == verdicts["all"] == {1: "OK", 2: "NOK", 3: "INCOMPLETE"}


def test_cell_diag_phase_split_prints_a_table_and_json(tmp_path: Path, capsys) -> None:
    run, recipe = _run(tmp_path)
    assert cell_main(["diag", "phase-split", str(run), "--recipe", str(recipe)]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["unshifted"]["escaped_serials"] == [2]
    assert last["all"]["by_kind"]["crack"] == {"found": 1, "seeded": 2}
    assert last["shifted"]["rejected_good_serials"] == []
