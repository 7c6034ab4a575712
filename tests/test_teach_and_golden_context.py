"""Teach cycles keep every capture and never pass a part; golden data names what it was taught
for (recipe file, camera) and a cell with another camera refuses it as stale."""

from __future__ import annotations

import numpy as np
import pytest
from test_recipe_engine import FakeCamera, FakeRobot, FakeScreen, Log, pose_for, recipe, texture

from cell.clock import ManualClock
from cell.cycle import PartInfo
from cell.recipe import golden as golden_mod
from cell.recipe.engine import RecipeEngine
from cell.recipe.plan import Limits, compile_plan, dry_run
from cell.recipe.teach import TAUGHT, TeachInspector
from cell.status import Verdict

CAMERA = {"kind": "sim", "engine": "gl", "quality": "draft", "renderer": "abc123"}


def teacher(tmp_path, fail_at=None, parts_images=None):
    rec = recipe(tmp_path, captures=2)
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    images = parts_images or [texture(s).astype(np.uint8) for s in range(8)]
    log = Log()
    engine = RecipeEngine(
        FakeRobot(log), FakeScreen(log), FakeCamera(log, images, fail_at), ManualClock()
    )
    return rec, TeachInspector(engine, plan)


async def test_a_taught_part_is_kept_and_never_ok(tmp_path):
    rec, t = teacher(tmp_path)
    for serial in (1, 2, 3):
        outcome = await t.inspect(PartInfo(serial, rec.id))
        assert outcome.verdict is Verdict.INCOMPLETE and outcome.reason == TAUGHT
    assert t.taught == [1, 2, 3]
    assert [len(imgs) for imgs in t.images] == [3, 3]
    gold = await t.golden(tmp_path / "g", golden_mod.teach_context(rec, CAMERA))
    assert gold.manifest["context"]["camera.renderer"] == "abc123"
    assert gold.manifest["context"]["recipe_hash"] == golden_mod.recipe_hash(rec)
    again = golden_mod.load(rec, tmp_path / "g")
    assert (
        again is not None and again.problems_for(rec, golden_mod.teach_context(rec, CAMERA)) == []
    )


async def test_a_lost_capture_teaches_nothing_and_says_why(tmp_path):
    rec, t = teacher(tmp_path, fail_at=1)
    outcome = await t.inspect(PartInfo(5, rec.id))
    assert outcome.verdict is Verdict.INCOMPLETE
    assert "capture 1 failed" in outcome.reason and t.failures == [outcome.reason]
    assert t.taught == [] and [len(i) for i in t.images] == [0, 0]
    with pytest.raises(ValueError, match="at least 2"):
        await t.golden(tmp_path / "g")


async def test_a_part_of_another_recipe_is_refused(tmp_path):
    rec, t = teacher(tmp_path)
    outcome = await t.inspect(PartInfo(5, rec.id + 1))
    assert outcome.verdict is Verdict.INCOMPLETE and t.taught == []


async def test_golden_data_of_another_camera_or_recipe_file_is_stale(tmp_path):
    rec, t = teacher(tmp_path)
    for serial in (1, 2):
        await t.inspect(PartInfo(serial, rec.id))
    gold = await t.golden(tmp_path / "g", golden_mod.teach_context(rec, CAMERA))
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    ok = golden_mod.teach_context(rec, CAMERA)
    assert dry_run(plan, Limits(2048, 2048), None, gold, None, ok) == []
    other = golden_mod.teach_context(rec, {**CAMERA, "renderer": "def456"})
    problems = dry_run(plan, Limits(2048, 2048), None, gold, None, other)
    assert len(problems) == 1
    assert "stale" in problems[0] and "camera.renderer" in problems[0]
    assert "cell teach" in problems[0]
    assert rec.source is not None
    rec.source.write_text(rec.source.read_text() + "\n# edited\n")
    edited = golden_mod.teach_context(rec, CAMERA)
    assert "recipe_hash" in dry_run(plan, Limits(2048, 2048), None, gold, None, edited)[0]


def test_no_golden_data_names_the_folder_and_the_teach_command(tmp_path):
    rec = recipe(tmp_path)
    plan = compile_plan(rec, pose_for, 40)
    where = golden_mod.directory_in(tmp_path / "data", rec)
    assert where == tmp_path / "data" / "golden" / f"{rec.name}-v{rec.version}"
    (problem,) = dry_run(plan, Limits(2048, 2048), None, None, None, None, where)
    assert str(where) in problem and f"cell teach --recipe {rec.name}" in problem
