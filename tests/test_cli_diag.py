"""``cell diag NAME``: each diagnostic's arguments, and a folder, recipe or setting it cannot use
refused in one line with exit 2 before any rendering or judging."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cell.cli import build_parser
from cell.cli import main as cell_main

ROOT = Path(__file__).resolve().parents[1]
PLATE = str(ROOT / "recipes" / "plate.yaml")
EMBLEM = str(ROOT / "recipes" / "emblem-interlaced-xy.yaml")


def _bare_run(tmp_path: Path, serials: tuple[int, ...] = (1001,)) -> Path:
    """A shift's folder with a manifest only (no store, golden data or screen frame)."""
    run = tmp_path / "run"
    run.mkdir()
    parts = [{"serial": s, "truth": {"defects": []}} for s in serials]
    (run / "manifest.json").write_text(json.dumps({"parts": parts}))
    return run


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        cell_main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert cell_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cell diag {argv[1]}: ") and "\n" not in err
    return err


def test_every_diagnostic_is_a_subcommand_with_its_options(tmp_path: Path) -> None:
    run = _bare_run(tmp_path)
    parse = build_parser().parse_args
    out = str(tmp_path / "a.json")
    a = parse(["diag", "coverage-audit", str(run), out, "--seed", "7", "--size-mm", "0.5",
               "--rounds", "2", "--per-render", "8", "--recipe", PLATE])  # fmt: skip
    assert (a.seed, a.size_mm, a.rounds, a.per_render, a.earlier) == (7, 0.5, 2, 8, None)
    assert a.recipe == Path(PLATE) and a.out == tmp_path / "a.json"
    a = parse(["diag", "escape-audit", str(run), "--serials", "1005,1025"])
    assert a.serials == {1005, 1025} and a.recipe == Path("recipes/emblem-interlaced-xy.yaml")
    a = parse(["diag", "band-sweep", f"{run},{run}", "var=7", "var=6,min_area_px=5"])
    assert a.runs == [run, run] and a.variants == ["var=7", "var=6,min_area_px=5"]
    a = parse(["diag", "defect-signal", str(run), "1071", "1013"])
    assert a.serials == [1071, 1013]
    a = parse(["diag", "pattern-phase", f"{run}:1009,1082", f"{run}:1005"])
    assert a.jobs == [(run, {1009, 1082}), (run, {1005})]
    a = parse(["diag", "teach-size", str(run), PLATE, "20", "40", "--spread", "--envelope"])
    assert (a.sizes, a.spread, a.envelope, a.var, a.edge) == ([20, 40], True, True, None, None)
    a = parse(["diag", "teach-size", "--envelope", "3", str(run), PLATE, "40", "--var", "5"])
    assert (a.envelope, a.var) == (3.0, 5.0)
    assert parse(["diag", "phase-split", str(run)]).run == run


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["diag"], "required: NAME"),
        (["diag", "no-such-diagnostic"], "invalid choice"),
        (["diag", "phase-split", "{tmp}/nowhere"], "no such folder"),
        (["diag", "phase-split", "{run}", "--recipe", "{tmp}/none.yaml"], "no such file"),
        (["diag", "coverage-audit", "{run}", "{tmp}/no/dir/a.json"], "no such folder"),
        (["diag", "coverage-audit", "{run}", "{tmp}/a.json", "--rounds", "0"], ">= 1"),
        (["diag", "coverage-audit", "{run}", "{tmp}/a.json", "--size-mm", "-1"], "> 0"),
        (["diag", "escape-audit", "{run}", "--serials", "10,x"], "serials"),
        (["diag", "band-sweep", "{run}"], "required: VARIANT"),
        (["diag", "band-sweep", "{run},", "var=7"], "RUN[,RUN...]"),
        (["diag", "band-sweep", "{run}", "var7"], "KEY=VALUE"),
        (["diag", "defect-signal", "{run}"], "required: SERIAL"),
        (["diag", "defect-signal", "{run}", "ten"], "part serial"),
        (["diag", "pattern-phase", "{run}"], "RUN:SERIAL"),
        (["diag", "teach-size", "{run}", PLATE, "1"], ">= 2"),
        (["diag", "teach-size", "{run}", PLATE, "20", "--edge", "x"], "integer"),
    ],
)
def test_bad_arguments_exit_2_naming_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    run = _bare_run(tmp_path)
    argv = [a.format(tmp=tmp_path, run=run) for a in argv]
    assert says in _usage_error(argv, capsys)


def test_a_run_folder_lacking_what_a_diagnostic_reads_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _bare_run(tmp_path)
    assert "no golden data" in _refused(
        ["diag", "coverage-audit", str(run), str(tmp_path / "a.json"), "--recipe", EMBLEM], capsys
    )
    assert "no golden data" in _refused(["diag", "escape-audit", str(run)], capsys)
    assert "no results store" in _refused(["diag", "phase-split", str(run)], capsys)
    assert "no results store" in _refused(["diag", "teach-size", str(run), PLATE, "2"], capsys)
    assert "no golden data" in _refused(["diag", "band-sweep", str(run), "var=7"], capsys)
    assert "[42]" in _refused(["diag", "defect-signal", str(run), "42"], capsys)
    assert "[42]" in _refused(["diag", "pattern-phase", f"{run}:1001,42"], capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no manifest" in _refused(["diag", "defect-signal", str(empty), "1"], capsys)


def test_a_band_sweep_variant_is_checked_against_the_settings_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _bare_run(tmp_path)  # no store: a valid variant would fail later, on the store
    base = ["diag", "band-sweep", str(run)]
    assert "unknown setting 'bands'" in _refused(
        [*base, "var=7,bands=2", "--recipe", PLATE], capsys
    )
    assert "'seven' is not a number" in _refused([*base, "var=seven", "--recipe", PLATE], capsys)
    assert "envelope is 0 or 1" in _refused([*base, "envelope=yes", "--recipe", PLATE], capsys)
    assert "edge_px" in _refused([*base, "edge_px=9", "--recipe", PLATE], capsys)
