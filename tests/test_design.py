"""`cell design` on a small part: every layout planned alike, the unmodellable refused with
the reason, the table and pictures written."""

from __future__ import annotations

import json
import os

import pytest
import trimesh

from cell.cli import main
from cell.planning import design

TOOL = "recipes/layouts/tool-projector.yaml"
SCREEN = "recipes/layouts/tool-screen.yaml"


@pytest.fixture(scope="module")
def small_part(tmp_path_factory):
    d = tmp_path_factory.mktemp("part")
    block = trimesh.creation.box(extents=(30.0, 30.0, 4.0))
    block.apply_translation((0, 0, 2.0))
    path = d / "block.stl"
    block.subdivide().export(path)
    return path


def test_design_plans_each_layout_and_says_why_one_cannot_be(tmp_path, capsys, small_part):
    two = tmp_path / "two.yaml"
    two.write_text(
        "name: two-fixed\nlights:\n"
        "  - {name: a, kind: projector, resolution_px: [1920, 1080], "
        "mount: {at: cell, pose_base: [0.15, -0.45, 0.4, 3.1416, 0, 0]}}\n"
        "  - {name: b, kind: projector, resolution_px: [1920, 1080], "
        "mount: {at: cell, pose_base: [-0.15, -0.45, 0.4, 3.1416, 0, 0]}}\n"
    )
    mixed = tmp_path / "mixed.yaml"
    mixed.write_text(
        "name: mixed\nlights:\n"
        "  - {name: a, kind: projector, resolution_px: [1920, 1080]}\n"
        "  - {name: s, kind: screen, resolution_px: [1920, 1080], pixel_pitch_mm: 0.15, "
        "mount: {at: cell, pose_base: [0, -0.45, 0.5, 3.1416, 0, 0]}}\n"
    )
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    out = tmp_path / "design"
    args = ["design", str(small_part), "--layouts", TOOL, SCREEN, str(two), str(mixed)]
    args += ["--out", str(out)]
    args += ["--no-robot", "--step-deg", "40", "--time-limit-s", "10", "--no-progress"]
    assert main(args) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["layouts"]
    by = {r["layout"]: r for r in rows}
    assert set(by) == {"tool-projector", "tool-screen", "two-fixed", "mixed"}
    assert by["mixed"]["poses"] is None and "not modelled" in by["mixed"]["limits"]
    scr = by["tool-screen"]
    assert scr["poses"] is not None  # planned: each pose its own exposures, 1 to the full set
    assert scr["poses"] <= scr["exposures"] <= scr["poses"] * design_full_set()
    assert sum(p["exposures"] for p in scr["per_pose"]) == scr["exposures"]
    assert scr["cycle_s"] == pytest.approx(
        scr["tour_s"] + sum(p["cycle_s"] for p in scr["per_pose"]), abs=0.11
    )
    for name in ("tool-projector", "two-fixed"):
        r = by[name]
        assert r["poses"] >= 1 and r["exposures"] >= r["poses"]
        assert 0 < r["claimed_pct"] <= r["reachable_pct"] + 1e-9
        assert r["cycle_s"] > 0
        assert (out / f"{name}.plan.png").stat().st_size > 0
    assert by["two-fixed"]["exposures"] <= 2 * by["two-fixed"]["poses"]
    assert (out / "coverage.png").stat().st_size > 0
    assert "| tool-screen |" in (out / "design.md").read_text()


def design_full_set() -> int:
    import numpy as np

    from sim import admissibility_screen

    return int(admissibility_screen.Screen(np.eye(4), (294.0, 165.0)).exposures)


def test_design_runs_its_plans_and_renders_as_dask_tasks(tmp_path, capsys, small_part):
    """--scheduler ADDRESS: the same table from tasks on a Dask cluster (in-process workers)."""
    from distributed import LocalCluster

    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    common = [small_part.as_posix(), "--layouts", TOOL, "--no-robot", "--step-deg", "40"]
    common += ["--time-limit-s", "10", "--no-progress", "--confirm", "1"]
    assert main(["design", *common, "--out", str(tmp_path / "here")]) == 0
    here = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["layouts"]
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0"
    ) as cluster:  # in-process workers: an inproc:// address, nothing on the network
        out = tmp_path / "dask"
        args = ["design", *common, "--out", str(out), "--scheduler", cluster.scheduler_address]
        assert main(args) == 0
    there = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["layouts"]
    keys = ("poses", "exposures", "claimed_pct", "cycle_s", "rendered_pct", "rendered_se_pct")
    assert [{k: r[k] for k in keys} for r in there] == [{k: r[k] for k in keys} for r in here]
    assert there[0]["rendered_pct"] is not None
    assert (out / "tool-projector.confirm.json").is_file()


def test_joint_speeds_beyond_the_ur5e_are_refused(tmp_path, capsys, small_part):
    args = ["design", str(small_part), "--layouts", TOOL, "--out", str(tmp_path / "o")]
    assert main([*args, "--joint-speed", "4"]) == 2
    assert "joint-speed" in capsys.readouterr().err


def test_a_bad_layout_is_refused_naming_the_field(tmp_path, capsys, small_part):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nexposure_us: -3\nlights: []\n")
    with pytest.raises(design.LayoutError, match="exposure_us"):
        design.load_layout(bad)
    args = ["design", str(small_part), "--layouts", str(bad), "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert "exposure_us" in capsys.readouterr().err


def test_cycle_time_counts_moves_and_exposures():
    # each exposure: its time, 50 ms settle, 50 ms read-out, 33 ms pattern switch
    # (cell.planning.exposures, the model `cell recipe check` counts too)
    assert design.cycle_s(10.0, 4, 41700) == pytest.approx(10.0 + 4 * (0.0417 + 0.133))
    one = design.ExposureSet(((0.0, 0.0),), (1.0,), 41700)
    both = design.ExposureSet(((0.0, 0.0), (0.5, 0.5)), (1.0, 8.0), 41700)
    # each pose's own exposures: the x8 bracket integrates 8 times as long; the first pattern
    # at a pose is shown during the move, a bracket shares its shift's pattern
    assert design.cycle_s(10.0, 0, 41700, [one, both]) == pytest.approx(
        10.0 + (0.0417 + 0.1) + 2 * (0.0417 + 0.1) + 2 * (8 * 0.0417 + 0.1) + 0.033
    )


def test_the_rendered_estimate_weighs_each_stratum_by_its_area_and_never_claims_certainty():
    import numpy as np

    from cell.compose.design import summarise

    rows = [{"claimed": True, "rendered": True}] * 6 + [{"claimed": False, "rendered": False}] * 6
    s = summarise(rows, np.array([30.0, 70.0]), np.array([0]), np.array([1]), 100.0)
    assert s["rendered_pct"] == 30.0 and s["claimed_minus_rendered_pct"] == 0.0
    assert s["rendered_se_pct"] > 5.0  # 6 draws of all or none do not pin a share down
    half = [{"claimed": False, "rendered": k % 2 == 0} for k in range(10)]
    s = summarise(half, np.array([30.0, 70.0]), np.array([0]), np.array([1]), 100.0)
    assert s["rendered_pct"] == 35.0  # nothing claimed sampled: that stratum counts 0
