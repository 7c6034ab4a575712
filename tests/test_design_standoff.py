"""A layout may state the head's working distance (``standoff_mm``): a screen's angular size
seen from the part, and so the normals one pose lights in reflection, grows as the head comes
closer, so the distance is a design variable beside the screen's size."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import trimesh

from cell.cli import main
from cell.planning import design

SCREEN = "recipes/layouts/tool-screen.yaml"


def _layout(tmp_path, standoff):
    text = (
        Path(SCREEN)
        .read_text()
        .replace("name: tool-screen", f"name: near\nstandoff_mm: {standoff}")
    )
    path = tmp_path / f"near-{standoff}.yaml"
    path.write_text(text)
    return path


def test_a_layout_states_its_working_distance(tmp_path):
    assert design.load_layout(SCREEN).standoff_mm is None  # the cell layout's
    assert design.load_layout(_layout(tmp_path, 200)).standoff_mm == 200.0
    for bad in ("-5", "0", "true", "'far'", "5000", ".nan"):
        with pytest.raises(design.LayoutError, match="standoff_mm"):
            design.load_layout(_layout(tmp_path, bad))


def test_design_plans_a_layout_at_its_working_distance(tmp_path, capsys):
    block = trimesh.creation.box(extents=(30.0, 30.0, 4.0))
    block.apply_translation((0, 0, 2.0))
    part = tmp_path / "block.stl"
    block.subdivide().export(part)
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    args = ["design", str(part), "--layouts", SCREEN, str(_layout(tmp_path, 200))]
    args += ["--out", str(tmp_path / "d"), "--no-robot", "--step-deg", "40"]
    args += ["--time-limit-s", "10", "--no-progress"]
    assert main(args) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["layouts"]
    by = {r["layout"]: r for r in rows}
    assert by["tool-screen"]["standoff_mm"] == 300.0
    assert by["near"]["standoff_mm"] == 200.0
