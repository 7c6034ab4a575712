"""One cycle model (issue 16, H2): the planner's time of a pose's exposures
(cell.planning.exposures.ExposureSet.cycle_s) is what `cell recipe check` counts for the same
captures (cell.recipe.check): each capture's settle, exposure and read-out, and a pattern
switch only where no move hides it. Before, the planner counted 83 ms an exposure (switch and
read-out, no settle) and the check 50 ms (the settle, no read-out or switch)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from cell.planning.exposures import READOUT_S, SETTLE_S, ExposureSet
from cell.recipe.check import _cycle_s
from cell.recipe.plan import compile_plan
from cell.recipe.schema import load_recipe

ROOT = Path(__file__).resolve().parents[1]


def _recipe(tmp_path: Path, poses: list[tuple[tuple[float, float], ExposureSet]]) -> Path:
    lines = ["captures:"]
    for (yaw, pitch), option in poses:
        for e in option.items():
            sx, sy = e["pattern_shift"]  # type: ignore[misc]
            lines.append(
                f"  - {{yaw_deg: {yaw}, pitch_deg: {pitch}, standoff_mm: 300, "
                f"exposure_us: {e['exposure_us']}, pattern_shift: {{x: {sx}, y: {sy}}}}}"
            )
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    text = text.replace(
        "captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}\n", "\n".join(lines) + "\n"
    )
    p = tmp_path / "r.yaml"
    p.write_text(text)
    return p


def test_the_recipe_check_counts_a_poses_exposures_as_the_planner_does(tmp_path):
    both = ExposureSet(((0.0, 0.0), (0.5, 0.5)), (1.0, 8.0), 2000.0)
    one = ExposureSet(((0.5, 0.5),), (8.0,), 2000.0)
    shifts = ExposureSet(((0.0, 0.0), (0.5, 0.5)), (1.0,), 2000.0)
    sets = [both, one, shifts]
    rec = load_recipe(_recipe(tmp_path, list(zip([(0, 0), (10, 0), (20, 0)], sets, strict=True))))

    def pose_for(yaw, pitch, standoff):
        return (0.0, 0.0, standoff / 1000, 0.0, pitch / 100, yaw / 100)

    def joints_for(poses):
        return [tuple(p) for p in poses]

    home = ((0.0,) * 6, (0.0,) * 6)
    plan = compile_plan(rec, pose_for, 40, joints_for, home)
    no_motion = SimpleNamespace(move_time_s=lambda a, b, v, acc: 0.0)
    assert _cycle_s(plan, no_motion, home[1]) == pytest.approx(sum(e.cycle_s for e in sets))
    # one exposure at a pose of its own: its time, settle and read-out, no switch
    single = ExposureSet(((0.0, 0.0),), (1.0,), 2000.0)
    assert single.cycle_s == pytest.approx(0.002 + SETTLE_S + READOUT_S)
