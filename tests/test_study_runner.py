"""The study runner: resumable after an interruption, end to end through Dask (numpy engine)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell.cli import main
from sim.study import results, runner
from sim.study.sweep import Sweep

# Small images only (1 and 2 px/mm): the machinery is under test here, not the physics.
TINY = Sweep(
    materials=("metal",),
    patterns=("reference", "interlaced-xy"),
    rog_mm=(0.6,),
    scales=(1.0, 2.0),
    view_deg=(0.0, 30.0),
    light_deg=(30.0,),
)


class Interrupt(Exception):
    pass


def test_resume_after_interruption_recomputes_nothing(tmp_path: Path) -> None:
    calls: list[int] = []

    def stop_after_two(chunk: runner.Chunk, written: int) -> None:
        calls.append(chunk.index)
        if len(calls) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        # One case per chunk (tiny pixel budget), in this process.
        runner.run_study(
            TINY,
            tmp_path,
            engine="numpy",
            workers=0,
            progress=False,
            max_pixels_per_chunk=1,
            on_chunk=stop_after_two,
        )
    first = results.read_rows(tmp_path / "success.csv")
    assert len(first) == 2 * len(TINY.defects)  # two whole chunks, nothing half-written

    recomputed: list[runner.Chunk] = []
    summary = runner.run_study(
        TINY,
        tmp_path,
        engine="numpy",
        workers=0,
        progress=False,
        max_pixels_per_chunk=1,
        on_chunk=lambda chunk, _: recomputed.append(chunk),
    )
    rows = results.read_rows(tmp_path / "success.csv")
    raw_lines = (tmp_path / "success.csv").read_text().splitlines()
    assert len(rows) == len(raw_lines) - 1 == TINY.row_count  # no duplicates
    assert rows[: len(first)] == first
    assert summary.rows_skipped == len(first)
    assert summary.rows_written == TINY.row_count - len(first)
    done_before = {results.row_key(r) for r in first}
    for chunk in recomputed:
        for case in chunk.cases:
            for d in case.defects:
                assert runner._case_key(case, d) not in done_before

    again = runner.run_study(TINY, tmp_path, engine="numpy", workers=0, progress=False)
    assert (again.chunks, again.images, again.rows_written) == (0, 0, 0)
    assert len(results.read_rows(tmp_path / "success.csv")) == TINY.row_count


def test_pending_cases_keep_only_missing_defects() -> None:
    case = next(iter(TINY.cases()))
    done = {runner._case_key(case, "crater"), runner._case_key(case, "colour")}
    (todo,) = runner.pending_cases([case], done)
    assert todo.defects == ("crack",) and todo.images == 2


def test_chunks_respect_the_pixel_budget_and_cover_every_case() -> None:
    cases = list(Sweep(materials=("metal",), patterns=("linear-x",), rog_mm=(0.1,)).cases())
    chunks = runner.plan_chunks(cases, "numpy", "standard")
    planned = [c for ch in chunks for c in ch.cases]
    assert sorted(planned) == sorted(cases)
    for ch in chunks:
        assert len({(c.material, c.config, c.px_per_mm) for c in ch.cases}) == 1
        if len(ch.cases) > 1:
            pixels = sum(
                runner.plate.image_size(c.scene())[0]
                * runner.plate.image_size(c.scene())[1]
                * c.images
                for c in ch.cases
            )
            assert pixels <= runner.CHUNK_PIXELS


def test_refuses_to_mix_engines_in_one_table(tmp_path: Path) -> None:
    small = Sweep(
        materials=("metal",),
        patterns=("reference",),
        scales=(1.0,),
        view_deg=(0.0,),
        light_deg=(0.0,),
        defects=("colour",),
    )
    runner.run_study(small, tmp_path, engine="numpy", workers=0, progress=False)
    with pytest.raises(ValueError, match="another --out"):
        runner.run_study(
            small, tmp_path, engine="numpy", quality="draft", workers=0, progress=False
        )


@pytest.mark.slow
def test_tiny_sweep_end_to_end_on_dask_and_report(tmp_path: Path) -> None:
    out = tmp_path / "run"
    rc = main(
        [
            "study",
            "run",
            "--out",
            str(out),
            "--engine",
            "numpy",
            "--workers",
            "2",
            "--materials",
            "metal",
            "--patterns",
            "reference,interlaced-xy",
            "--rog-mm",
            "0.6",
            "--scales",
            "1,2",
            "--view-deg",
            "0:30:30",
            "--light-deg",
            "30",
            "--no-progress",
        ]
    )
    assert rc == 0
    rows = results.read_rows(out / "success.csv")
    assert len(rows) == TINY.row_count
    assert {r["defect"] for r in rows} == {"crater", "crack", "colour"}
    assert {r["engine"] for r in rows} == {"numpy"}
    for r in rows:
        assert 0.0 <= r["success_rate"] <= 1.0
        assert r["success_rate"] == pytest.approx(min(1.0, r["raw_ratio"]))
        assert r["expected_pixels"] > 0 and r["diff_pixels"] >= 0

    # The same rows as in-process, i.e. Dask changes where work runs, not what it computes.
    local = tmp_path / "local"
    runner.run_study(TINY, local, engine="numpy", workers=0, progress=False)
    by_key = {results.row_key(r): r for r in results.read_rows(local / "success.csv")}
    for r in rows:
        assert r["diff_pixels"] == by_key[results.row_key(r)]["diff_pixels"]

    assert main(["study", "report", str(out), "--to", str(tmp_path / "rep")]) == 0
    for name in (
        "success_vs_scale.png",
        "success_vs_view.png",
        "success_vs_light.png",
        "success_vs_rog.png",
        "summary.md",
        "aggregate.csv",
    ):
        assert (tmp_path / "rep" / name).stat().st_size > 0
    assert "| reference |" in (tmp_path / "rep" / "summary.md").read_text()
