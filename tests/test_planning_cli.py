"""`cell plan` end to end on a small part with a fixture study CSV (made-up rates, tests only)."""

from __future__ import annotations

import json
import os

import pytest
import trimesh
from planning_fixtures import write_fixture_csv

from cell.cli import main
from cell.recipe.schema import load_recipe


@pytest.fixture(scope="module")
def small_part(tmp_path_factory):
    """A 40 mm square block with a pyramid on top: flat, tilted and vertical faces."""
    d = tmp_path_factory.mktemp("part")
    block = trimesh.creation.box(extents=(40.0, 40.0, 4.0))
    block.apply_translation((0, 0, 2.0))
    roof = trimesh.Trimesh(
        [[-20, -20, 4], [20, -20, 4], [20, 20, 4], [-20, 20, 4], [0, 0, 14]],
        [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]],
    )
    mesh = trimesh.util.concatenate([block, roof]).subdivide().subdivide()
    path = d / "block.stl"
    mesh.export(path)
    return path


def _plan(capsys, part, csv, out, *extra):
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    args = ["plan", str(part), "--out", str(out), "--step-deg", "20"]
    if csv is not None:  # the study's map; without one, the physics rule (the default)
        args += ["--study", str(csv), "--admissibility", "study"]
    args += ["--time-limit-s", "20", "--no-robot", *extra]
    assert main(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    return json.loads(lines[-1])


def test_plan_end_to_end_and_deterministic(tmp_path, capsys, small_part):
    csv = write_fixture_csv(tmp_path / "success.csv")
    out = tmp_path / "recipes" / "block.yaml"
    res = _plan(capsys, small_part, csv, out)
    for key in ("captures", "coverage_pct", "optimum_captures", "greedy_captures", "seconds"):
        assert key in res
    assert res["optimum_proven"]
    assert res["optimum_captures"] <= res["captures"] <= res["optimum_captures"] + 1
    assert res["captures"] <= res["greedy_captures"]
    assert res["coverage_pct"] >= min(99.9, res["reachable_pct"]) - 1e-6
    # the face-id renders confirm what the planner claims
    assert res["render_confirmed_pct"] > 99.0
    recipe = load_recipe(out)
    assert len(recipe.captures) == res["captures"]
    assert recipe.pattern.kind == "interlaced-xy" and recipe.pattern.rog_mm == 0.1
    assert all(c.roi is not None and c.roi.fits(2448, 2048) for c in recipe.captures)
    for suffix in (".plan.md", ".plan.csv", ".plan.png", ".plan.map.png"):
        assert (out.parent / f"block{suffix}").stat().st_size > 0
    table = (out.parent / "block.plan.csv").read_text().splitlines()
    assert len(table) == res["captures"] + 1
    assert "accumulated_pct" in table[0]
    first = out.read_text()
    again = _plan(capsys, small_part, csv, out, "--no-verify")
    assert out.read_text() == first
    assert again["captures"] == res["captures"]
    # re-planning keeps what the recipe's author set that planning does not decide
    out.write_text(first.replace("exposure_us: 10000", "exposure_us: 5000"))
    _plan(capsys, small_part, csv, out, "--no-verify")
    assert load_recipe(out).camera.exposure_us == 5000
    # --phases 2: every pose taken twice, the second with the pattern shifted half a region
    phased = _plan(capsys, small_part, csv, out, "--no-verify", "--phases", "2")
    assert res["poses"] == res["captures"]
    assert (phased["poses"], phased["captures"]) == (res["poses"], 2 * res["poses"])
    two = load_recipe(out)
    assert len(two.captures) == 2 * res["captures"]
    assert [c.pattern_shift for c in two.captures[:2]] == [(0.0, 0.0), (0.5, 0.5)]
    assert two.captures[0].yaw_deg == two.captures[1].yaw_deg
    assert two.extra["plan"]["phases"] == 2


def test_plan_reference_needs_more_captures_and_errors_are_clear(tmp_path, capsys, small_part):
    csv = write_fixture_csv(tmp_path / "success.csv")
    ixy = _plan(capsys, small_part, csv, tmp_path / "a.yaml", "--no-verify")
    ref = _plan(
        capsys, small_part, csv, tmp_path / "b.yaml", "--pattern", "reference", "--no-verify"
    )
    assert ref["captures"] >= ixy["captures"]  # the fixture's reference window is narrower
    assert (
        main(
            [
                "plan",
                str(small_part),
                "--study",
                str(tmp_path / "none.csv"),
                "--out",
                "x.yaml",
                "--admissibility",
                "study",
            ]
        )
        == 2
    )
    assert main(["plan", str(small_part), "--study", str(csv), "--out", str(tmp_path / "c.yaml"),
                 "--material", "dielectric", "--admissibility", "study"]) == 2  # fmt: skip
    assert "no rows" in capsys.readouterr().err


def test_the_physics_rule_plans_without_a_study_and_the_recipe_names_its_faces(
    tmp_path, capsys, small_part
):
    out = tmp_path / "recipes" / "block.yaml"
    reports = tmp_path / "reports"  # the claimed faces live with the reports, named from the recipe
    res = _plan(
        capsys, small_part, None, out, "--no-verify", "--exposure-us", "20000",
        "--report-dir", str(reports),
    )  # fmt: skip
    assert res["admissibility"] == "physics" and res["poses"] >= 1
    recipe = load_recipe(out)
    plan = recipe.extra["plan"]
    assert plan["admissibility"] == "physics" and plan["detect_dn"] == 6
    assert recipe.camera.exposure_us == 20000
    from cell.planning.coverage import covered_faces

    assert plan["faces"] == "../reports/block.plan.faces.json"
    faces = json.loads((out.parent / plan["faces"]).read_text())["faces"]
    assert covered_faces(recipe).tolist() == faces
    assert res["covered_mm2"] > 0
    # re-planning keeps the recipe's exposure, so the physics plans at the one it runs with
    out.write_text(out.read_text().replace("exposure_us: 20000", "exposure_us: 30000", 1))
    _plan(capsys, small_part, None, out, "--no-verify", "--report-dir", str(reports))
    again = load_recipe(out)
    assert again.camera.exposure_us == 30000
    assert again.extra["plan"]["physics"]["exposure_us"] == 30000


def test_the_papers_rule_ignores_the_lighting_angle(tmp_path, capsys, small_part):
    """The fixture's rate is 0.95 at view <= 40 and light <= 60 deg (7 of its 10 lighting
    angles), else 0.3: averaged over the lighting angles 0.755 wherever the view is <= 40."""
    csv = write_fixture_csv(tmp_path / "success.csv")
    out = tmp_path / "paper.yaml"
    args = ["--no-verify", "--admissibility", "paper"]
    assert main(["plan", str(small_part), "--study", str(csv), "--out", str(out), "--no-robot",
                 "--step-deg", "20", *args, "--threshold", "0.8"]) == 1  # fmt: skip
    res = _plan(capsys, small_part, None, out, "--study", str(csv), *args, "--threshold", "0.75")
    assert res["admissibility"] == "paper" and res["coverage_pct"] > 50
    assert load_recipe(out).extra["plan"]["admissibility"] == "paper"
