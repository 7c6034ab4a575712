"""The study's CSV: appends in one piece, repair of an interrupted write, dedup by key."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.study import results


def _row(view: float, defect: str = "crater", rate: float = 0.5) -> dict:
    return {
        "material": "metal",
        "pattern": "interlaced-xy",
        "rog_mm": 0.1,
        "levels": 120,
        "px_per_mm": 15.0,
        "view_deg": view,
        "light_deg": 30.0,
        "defect": defect,
        "success_rate": rate,
        "raw_ratio": rate,
        "diff_pixels": 10,
        "expected_pixels": 20.0,
        "quality": "standard",
        "engine": "numpy",
        "width_px": 180,
        "height_px": 180,
        "golden_mean_dn": 12.5,
        "golden_saturated": 0.0,
    }


def test_round_trip_types_and_header_once(tmp_path: Path) -> None:
    p = tmp_path / "success.csv"
    assert results.read_rows(p) == []
    assert results.append_rows(p, [_row(0.0), _row(10.0)]) == 2
    assert results.append_rows(p, [_row(20.0, "crack")]) == 1
    text = p.read_text()
    assert text.count("material,pattern") == 1 and text.endswith("\n")
    rows = results.read_rows(p)
    assert [r["view_deg"] for r in rows] == [0.0, 10.0, 20.0]
    assert rows[0] == _row(0.0)
    assert results.row_key(rows[2]) == results.row_key(_row(20.0, "crack"))


def test_interrupted_write_is_cut_off(tmp_path: Path) -> None:
    p = tmp_path / "success.csv"
    results.append_rows(p, [_row(0.0), _row(10.0)])
    with p.open("a") as f:
        f.write("metal,interlaced-xy,0.1,120,15.0,20.0,30")  # killed mid-line
    assert len(results.read_rows(p)) == 2  # a reader skips it and leaves the file alone
    assert not p.read_text().endswith("\n")
    rows = results.read_rows(p, repair=True)
    assert len(rows) == 2
    assert p.read_text().endswith("\n")
    results.append_rows(p, [_row(20.0)])
    assert len(results.read_rows(p)) == 3


def test_duplicate_keys_read_once(tmp_path: Path) -> None:
    p = tmp_path / "success.csv"
    results.append_rows(p, [_row(0.0, rate=0.25)])
    results.append_rows(p, [_row(0.0, rate=0.75)])
    rows = results.read_rows(p)
    assert len(rows) == 1 and rows[0]["success_rate"] == 0.25


def test_refuses_a_foreign_csv(tmp_path: Path) -> None:
    p = tmp_path / "success.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a study table"):
        results.read_rows(p)
