"""A camera that gives a frame it gave before (the camera twin's ``stale`` fault) never has it
compared (found by the fault matrix, issue 19): the frame of another capture or part would be
judged in the place of the one asked for, and a defect the real frame shows would pass."""

from __future__ import annotations

import numpy as np
from test_recipe_engine import FakeRobot, FakeScreen, Log, golden_for, pose_for, recipe, texture

from cell.clock import ManualClock
from cell.cycle import PartInfo
from cell.hal import CameraSettings, Frame
from cell.recipe.engine import RecipeEngine
from cell.recipe.plan import compile_plan
from cell.status import Verdict


class StaleCamera:
    """Gives its first frame again on every later trigger (a stuck read-out buffer)."""

    name = "camera"

    def __init__(self, image: np.ndarray) -> None:
        self.settings = CameraSettings(1000.0)
        self.first = Frame(image, 0.0, self.settings, 1)

    async def configure(self, settings: CameraSettings) -> CameraSettings:
        self.settings = settings
        return settings

    async def capture(self, timeout_s: float = 5.0) -> Frame:
        return self.first


async def test_a_stale_frame_is_not_compared_and_the_part_is_never_ok(tmp_path) -> None:
    rec = recipe(tmp_path)
    base = texture()
    gold = golden_for(rec, base)
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    log = Log()
    # the clean first frame stands in for the second capture, where the defect would be
    engine = RecipeEngine(
        FakeRobot(log), FakeScreen(log), StaleCamera(base.astype(np.uint8)), ManualClock()
    )
    record = await engine.run(plan, gold, PartInfo(1, 1))
    assert record.outcome.verdict is Verdict.INCOMPLETE, record.outcome.reason
    assert "stale frame" in record.outcome.reason
    assert record.outcome.device_fault == "camera"  # the camera's fault: CAMERA_FAULT
    assert record.captures[0].result is not None  # the first frame was fresh and compared
    assert record.captures[1].frame is None and record.captures[1].result is None
    # and on the next part even the first capture is stale: nothing is compared
    again = await engine.run(plan, gold, PartInfo(2, 1))
    assert again.outcome.verdict is Verdict.INCOMPLETE
    assert all(c.result is None for c in again.captures)
