"""`cell plan --layout FILE` plans with that layout's light and working distance.

Regression: the physics rule was built from the cell config's light while the geometry came
from the layout's, so a screen layout chosen on a projector cell (the authoring page's layout
choice) was rated as a point source; and a layout's ``standoff_mm`` was ignored."""

from __future__ import annotations

import json
import os
from pathlib import Path

import trimesh

from cell.cli import main
from cell.recipe.schema import load_recipe

SCREEN = "recipes/layouts/tool-screen.yaml"


def _plan(tmp_path, capsys, layout: Path) -> tuple[dict, object]:
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    block = trimesh.creation.box(extents=(30.0, 30.0, 4.0))
    block.apply_translation((0, 0, 2.0))
    part = tmp_path / "block.stl"
    block.subdivide().export(part)
    out = tmp_path / f"{layout.stem}.yaml"
    args = ["plan", str(part), "--config", "cell/data/sim-cell.yaml", "--layout", str(layout)]
    args += ["--out", str(out), "--no-robot", "--step-deg", "40", "--time-limit-s", "10"]
    args += ["--no-verify"]
    assert main(args) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1]), load_recipe(out)


def test_a_screen_layout_on_a_projector_cell_is_planned_with_the_screen(tmp_path, capsys):
    summary, recipe = _plan(tmp_path, capsys, Path(SCREEN))
    assert "screen in reflection" in summary["study_map"]
    assert summary["exposure_sets"]  # each pose its own shifts and brackets
    assert all(c.standoff_mm == 300.0 for c in recipe.captures)


def test_a_layouts_working_distance_is_the_recipes(tmp_path, capsys):
    near = tmp_path / "near.yaml"
    near.write_text(
        Path(SCREEN).read_text().replace("name: tool-screen", "name: near\nstandoff_mm: 200")
    )
    summary, recipe = _plan(tmp_path, capsys, near)
    assert "screen in reflection" in summary["study_map"]
    assert all(c.standoff_mm == 200.0 for c in recipe.captures)
