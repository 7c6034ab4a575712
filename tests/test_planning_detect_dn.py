"""The planner can plan with the study's success rate at the cell's pixel threshold."""

import csv

import pytest

from cell.planning.admissible import rate_column, read_study_rows, success_maps

COLS = ["material", "pattern", "rog_mm", "levels", "px_per_mm", "view_deg", "light_deg", "defect"]


def _write(path, with_chi8: bool):
    fields = COLS + ["success_rate"] + (["success_rate_chi8"] if with_chi8 else [])
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for view in (0, 10):
            for defect in ("crater", "colour"):
                row = dict(
                    zip(
                        COLS,
                        ["metal", "interlaced-xy", 0.1, 120, 15, view, 30, defect],
                        strict=True,
                    )
                )
                row["success_rate"] = 1.0
                if with_chi8:
                    row["success_rate_chi8"] = 0.9 if defect == "crater" else 0.1
                w.writerow(row)
    return path


def test_rate_column_names():
    assert rate_column(1) == "success_rate"
    assert rate_column(8) == "success_rate_chi8"
    with pytest.raises(ValueError):
        rate_column(0)


def test_maps_read_the_chosen_threshold(tmp_path):
    path = _write(tmp_path / "s.csv", with_chi8=True)
    loose = success_maps(read_study_rows(path), "metal", "interlaced-xy")[0]
    strict = success_maps(read_study_rows(path, rate_column(8)), "metal", "interlaced-xy")[0]
    assert float(loose.rate.max()) == pytest.approx(1.0)
    assert float(strict.rate.max()) == pytest.approx(0.5)  # mean of 0.9 and 0.1


def test_a_study_without_the_column_is_refused_with_a_hint(tmp_path):
    path = _write(tmp_path / "s.csv", with_chi8=False)
    with pytest.raises(ValueError, match=r"success_rate_chi8.*--chi-dn"):
        read_study_rows(path, rate_column(8))
