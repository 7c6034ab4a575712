"""Success rates at several thresholds (cell study run --chi-dn): columns, values, resumption."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cell.cli import main
from sim.study import metric, results, runner
from sim.study.sweep import Sweep

SMALL = Sweep(
    materials=("metal",),
    patterns=("interlaced-xy",),
    rog_mm=(0.6,),
    scales=(2.0,),
    view_deg=(0.0, 30.0),
    light_deg=(30.0,),
)


def test_counts_at_several_thresholds_match_one_at_a_time() -> None:
    rng = np.random.default_rng(3)
    golden = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    defective = np.clip(golden.astype(int) + rng.integers(-20, 21, golden.shape), 0, 255)
    defective = defective.astype(np.uint8)
    chis = (1, 4, 8, 16)
    got = metric.different_pixels_at(golden, defective, chis)
    assert got == [metric.different_pixels(golden, defective, c) for c in chis]
    assert got == sorted(got, reverse=True)
    with pytest.raises(ValueError):
        metric.different_pixels_at(golden, defective, (0, 4))


def test_parse_chis() -> None:
    assert metric.parse_chis("1,4,8,16") == (1, 4, 8, 16)
    assert metric.parse_chis("8") == (8,)
    for bad in ("", "0,4", "1,1", "a"):
        with pytest.raises(ValueError):
            metric.parse_chis(bad)


def test_extra_columns_hold_the_rates_at_each_threshold(tmp_path: Path) -> None:
    one, many = tmp_path / "one", tmp_path / "many"
    runner.run_study(SMALL, one, engine="numpy", workers=0, progress=False)
    runner.run_study(SMALL, many, engine="numpy", workers=0, progress=False, chi_dn=(1, 4, 8, 16))
    assert results.header(one / results.CSV_NAME) == results.COLUMNS  # unchanged by default
    assert results.header(many / results.CSV_NAME) == (
        *results.COLUMNS,
        "success_rate_chi4",
        "success_rate_chi8",
        "success_rate_chi16",
    )
    a = {results.row_key(r): r for r in results.read_rows(one / results.CSV_NAME)}
    b = {results.row_key(r): r for r in results.read_rows(many / results.CSV_NAME)}
    assert a.keys() == b.keys() and len(a) == 6
    for k, r in b.items():
        assert r["success_rate"] == a[k]["success_rate"]  # the first chi keeps its meaning
        rates = [r["success_rate"], *(r[f"success_rate_chi{c}"] for c in (4, 8, 16))]
        assert rates == sorted(rates, reverse=True)
        assert all(0.0 <= x <= 1.0 for x in rates)
    assert any(r["success_rate_chi16"] < r["success_rate"] for r in b.values())


def test_resume_only_with_the_tables_thresholds(tmp_path: Path) -> None:
    half = replace(SMALL, view_deg=(0.0,))
    runner.run_study(half, tmp_path, engine="numpy", workers=0, progress=False, chi_dn=(1, 8))
    s = runner.run_study(SMALL, tmp_path, engine="numpy", workers=0, progress=False, chi_dn=(1, 8))
    assert s.rows_skipped == 3 and s.rows_written == 3
    for chis in ((1,), (1, 4, 8), (8, 1)):
        with pytest.raises(ValueError, match="--chi-dn"):
            runner.run_study(
                SMALL, tmp_path, engine="numpy", workers=0, progress=False, chi_dn=chis
            )


def test_an_old_table_without_the_columns_is_refused_clearly(tmp_path: Path) -> None:
    runner.run_study(SMALL, tmp_path, engine="numpy", workers=0, progress=False)
    (tmp_path / results.RUNS_NAME).write_text('{"wall_s": 1}\n')  # a record from before --chi-dn
    with pytest.raises(ValueError, match="another --out"):
        runner.run_study(SMALL, tmp_path, engine="numpy", workers=0, progress=False, chi_dn=(1, 8))
    # ...while it resumes as before at the default.
    s = runner.run_study(SMALL, tmp_path, engine="numpy", workers=0, progress=False)
    assert s.rows_written == 0


def test_cli_writes_the_columns_and_the_report_lists_them(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    rc = main(["study", "run", "--out", str(out), "--materials", "metal", "--patterns",
               "interlaced-xy", "--rog-mm", "0.6", "--scales", "2", "--view-deg", "0",
               "--light-deg", "30", "--engine", "numpy", "--workers", "0", "--no-progress",
               "--chi-dn", "1,8", "--report"])  # fmt: skip
    assert rc == 0
    with (out / results.CSV_NAME).open() as f:
        assert "success_rate_chi8" in next(csv.reader(f))
    assert "chi" in (out / "summary.md").read_text()
    with pytest.raises(SystemExit):
        main(["study", "run", "--out", str(out), "--chi-dn", "0"])
