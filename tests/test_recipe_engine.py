"""The recipe engine over scripted Fake devices: step order, overlap, verdicts, failures."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from cell.clock import ManualClock
from cell.cycle import PartInfo
from cell.hal import CameraSettings, DeviceTimeout, DisplayState, Frame, RobotSafety
from cell.recipe import golden as golden_mod
from cell.recipe.engine import RecipeEngine
from cell.recipe.plan import RETRACT, Limits, Move, ShowPattern, compile_plan, dry_run
from cell.recipe.plan import Capture as CaptureStep
from cell.recipe.schema import load_recipe
from cell.status import Verdict

ROOT = Path(__file__).resolve().parents[1]


def texture(seed=0, shape=(240, 256)):
    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 255, (shape[0] // 8, shape[1] // 8, 3)).astype(np.float32)
    return np.clip(cv2.resize(small, shape[::-1], interpolation=cv2.INTER_CUBIC), 0, 255)


class Log(list):
    def add(self, what):
        self.append(what)


class FakeRobot:
    name = "robot"

    def __init__(self, log):
        self.log, self.pose = log, (0.0,) * 6

    async def move_pose(self, pose, speed_m_s=0.25, accel_m_s2=1.2):
        self.log.add("move start")
        await asyncio.sleep(0.01)
        self.pose = tuple(pose)
        self.log.add("move end")

    async def actual_pose(self):
        return self.pose

    async def safety(self):
        return RobotSafety(False, False)


class FakeScreen:
    name = "screen"

    def __init__(self, log):
        self.log = log

    async def set_brightness(self, pct):
        self.log.add("brightness")

    async def show_pattern(self, spec):
        self.log.add("pattern")
        await asyncio.sleep(0.001)  # a switch takes the screen some time
        self.spec = spec
        return DisplayState("pattern", 80.0, 0.0, 1920, 1080, spec)


class FakeCamera:
    name = "camera"

    def __init__(self, log, images, fail_at=None):
        self.log, self.images, self.fail_at, self.n = log, images, fail_at, 0
        self.settings = CameraSettings(1000.0)

    async def configure(self, settings):
        self.settings = settings
        return settings

    async def capture(self, timeout_s=5.0):
        self.log.add("capture")
        if self.fail_at == self.n:
            raise DeviceTimeout("camera", "no frame")
        img = self.images[self.n % len(self.images)]
        self.n += 1
        return Frame(img, 0.0, self.settings, self.n)


def recipe(tmp_path, captures=2):
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    text = text.replace(
        "captures:\n  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}",
        "captures:\n"
        + "".join(
            f"  - {{yaw_deg: {10 * i}, pitch_deg: 0, standoff_mm: 300}}\n" for i in range(captures)
        ),
    )
    p = tmp_path / "r.yaml"
    p.write_text(text.replace("path: golden/plate-12mm", f"path: {tmp_path / 'golden'}"))
    return load_recipe(p)


def golden_for(rec, base):
    goods = [
        [
            np.clip(base + np.random.default_rng(s).normal(0, 1, base.shape), 0, 255).astype(
                np.uint8
            )
            for s in range(4)
        ]
        for _ in rec.captures
    ]
    models = [golden_mod.teach_capture(g, golden_mod.thresholds_of(rec)) for g in goods]
    return golden_mod.save(rec, models)


def pose_for(yaw, pitch, standoff):
    return (0.0, 0.0, standoff / 1000, 0.0, pitch / 100, yaw / 100)


@pytest.fixture
def setup(tmp_path):
    rec = recipe(tmp_path)
    base = texture()
    gold = golden_for(rec, base)
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    return rec, base, gold, plan


async def run(plan, gold, images, fail_at=None):
    log = Log()
    engine = RecipeEngine(
        FakeRobot(log), FakeScreen(log), FakeCamera(log, images, fail_at), ManualClock()
    )
    record = await engine.run(plan, gold, PartInfo(1, 1))
    return record, log


async def test_good_part_is_ok_and_pattern_overlaps_the_move(setup):
    _, base, gold, plan = setup
    record, log = await run(plan, gold, [base.astype(np.uint8)])
    assert record.outcome.verdict is Verdict.OK, record.outcome.reason
    # pattern and brightness were sent between the first move's start and end
    assert log.index("pattern") < log.index("move end")
    assert log.count("pattern") == 1 and log.count("capture") == 2
    assert record.timings["overhead_s"] >= 0
    # each compare records its own time; the pattern upload lands on the capture it served
    assert all(c.timings["compare_s"] >= 0 for c in record.captures)
    assert record.captures[0].timings["pattern_s"] >= 0
    assert "pattern_s" not in record.captures[1].timings  # no second upload


async def test_defect_makes_nok(setup):
    _, base, gold, plan = setup
    bad = base.astype(np.uint8).copy()
    bad[100:110, 120:130] = 255
    record, _ = await run(plan, gold, [base.astype(np.uint8), bad])
    assert record.outcome.verdict is Verdict.NOK
    assert record.defects and record.defects[0].capture == 1
    assert record.outcome.defects == tuple(d for d in record.defects if d.distinct)


async def test_camera_timeout_makes_incomplete_never_ok(setup):
    _, base, gold, plan = setup
    record, _ = await run(plan, gold, [base.astype(np.uint8)], fail_at=1)
    assert record.outcome.verdict is Verdict.INCOMPLETE
    assert "no frame" in record.outcome.reason
    # the cycle reports the camera's link as down (the HMI shows it), the others as up
    assert record.outcome.links == {"robot": True, "screen": True, "camera": False}
    assert record.outcome.device_fault == "camera"  # the controller raises CAMERA_FAULT


async def test_a_clean_cycle_reports_every_device_link_up(setup):
    _, base, gold, plan = setup
    record, _ = await run(plan, gold, [base.astype(np.uint8)])
    assert record.outcome.links == {"robot": True, "screen": True, "camera": True}
    assert record.outcome.device_fault is None


async def test_unalignable_is_incomplete_not_nok(setup):
    _, base, gold, plan = setup
    noise = np.random.default_rng(3).integers(0, 255, base.shape, dtype=np.uint8)
    record, _ = await run(plan, gold, [base.astype(np.uint8), noise])
    assert record.outcome.verdict is Verdict.INCOMPLETE
    assert "unalignable" in record.outcome.reason
    assert record.outcome.device_fault is None  # no device said it failed


async def test_no_golden_data_is_incomplete(setup):
    _, base, _, plan = setup
    record, _ = await run(plan, None, [base.astype(np.uint8)])
    assert record.outcome.verdict is Verdict.INCOMPLETE


def test_dry_run_reports_every_problem(tmp_path):
    rec = recipe(tmp_path)
    plan = compile_plan(rec, pose_for, 40)
    problems = dry_run(
        plan,
        Limits(100, 100, exposure_max_us=1000),
        reach=lambda pose: "collides with the table",
        golden=None,
    )
    text = "\n".join(problems)
    assert "pose not reachable: collides" in text
    assert "exposure 2000.0 us outside" in text
    assert "no golden data" in text
    gold = golden_for(rec, texture())
    assert dry_run(plan, Limits(2048, 2048), reach=lambda p: None, golden=gold) == []
    again = golden_mod.load(rec)
    assert again is not None and again.version == gold.version


async def test_retract_follows_the_last_capture_and_the_report_waits_for_it(setup):
    """With a retract the cycle ends where the next one starts (the planner's tour: home,
    captures, home); the move overlaps the compares and the verdict waits for it."""
    rec, base, gold, _ = setup
    home = (0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    plan = compile_plan(rec, pose_for, 40, retract=(home, None))  # type: ignore[arg-type]
    kinds = [type(s).__name__ for s in plan.steps]
    assert kinds[-2:] == ["Move", "Report"] and plan.steps[-2].capture == RETRACT
    assert kinds.count("Move") == len(rec.captures) + 1
    record, log = await run(plan, gold, [base.astype(np.uint8)])
    assert record.outcome.verdict is Verdict.OK, record.outcome.reason
    assert log[-1] == "move end" and log.count("move start") == len(rec.captures) + 1
    problems = dry_run(plan, Limits(2048, 2048), reach=lambda p: "x" if p == home else None,
                       golden=gold)  # fmt: skip
    assert problems == ["retract: pose not reachable: x"]


def test_dry_run_refuses_a_colliding_move_of_the_cycle(tmp_path):
    rec = recipe(tmp_path)
    q = [(0.0,) * 6, (0.1,) * 6, (0.2,) * 6]  # home, capture 0, capture 1
    plan = compile_plan(
        rec, pose_for, 40, joints_for=lambda poses: q[1 : 1 + len(poses)], retract=((0,) * 6, q[0])
    )
    gold = golden_for(rec, texture())

    def path(a, b):
        return "forearm touches tool" if {a, b} == {q[2], q[0]} else None

    problems = dry_run(plan, Limits(2048, 2048), None, gold, path)
    assert problems == ["move capture 1 -> retract: forearm touches tool"]
    assert dry_run(plan, Limits(2048, 2048), None, gold, lambda a, b: None) == []


def test_compare_settings_come_from_the_recipes_detection_block():
    rec = load_recipe(ROOT / "recipes" / "emblem-interlaced-xy.yaml")
    s = golden_mod.compare_settings_of(rec)
    d = rec.detection
    assert (s.min_quality, s.max_shift_px, s.min_area_px, s.strong_dn, s.local_shift_px) == (
        d.min_quality,
        d.max_shift_px,
        d.min_area_px,
        d.strong_dn,
        d.local_shift_px,
    )


def test_a_second_phase_at_the_same_pose_shows_the_shifted_pattern_and_does_not_move(tmp_path):
    rec = recipe(tmp_path, captures=2)
    caps = rec.captures
    twin = [caps[0], replace(caps[0], pattern_shift=(0.5, 0.5)), caps[1]]
    rec = replace(rec, captures=tuple(twin))
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    kinds = [type(s).__name__ for s in plan.steps]
    assert kinds.count("Move") == 2 and kinds.count("Capture") == 3
    shows = [s for s in plan.steps if isinstance(s, ShowPattern)]
    base = shows[0].spec
    assert [s.spec.shift_px for s in shows] == [(0, 0), (base.cell_px // 2,) * 2, (0, 0)]
    # each capture's pattern comes before it, with no move in between for the second phase
    i1, i2 = [j for j, s in enumerate(plan.steps) if isinstance(s, ShowPattern)][1:]
    cap1 = next(
        j for j, s in enumerate(plan.steps) if isinstance(s, CaptureStep) and s.capture == 1
    )
    assert i1 < cap1 < i2
    assert not any(isinstance(s, Move) for s in plan.steps[i1:cap1])


async def test_each_phase_is_on_screen_when_its_capture_is_taken(tmp_path):
    rec = recipe(tmp_path, captures=1)
    rec = replace(rec, captures=(rec.captures[0], replace(rec.captures[0], pattern_shift=(0.5, 0))))
    base = texture()
    gold = golden_for(rec, base)
    plan = compile_plan(rec, pose_for, projector_px_per_mm=40)
    log = Log()
    screen = FakeScreen(log)
    seen = []
    camera = FakeCamera(log, [base.astype(np.uint8)])
    capture = camera.capture

    async def capture_with_screen(timeout_s=5.0):
        seen.append(screen.spec.shift_px)
        return await capture(timeout_s)

    camera.capture = capture_with_screen  # type: ignore[method-assign]
    engine = RecipeEngine(FakeRobot(log), screen, camera, ManualClock())
    record = await engine.run(plan, gold, PartInfo(1, 1))
    assert record.outcome.verdict is Verdict.OK, record.outcome.reason
    cell = plan.steps[0].spec.cell_px  # type: ignore[union-attr]
    assert seen == [(0, 0), (round(cell / 2) % cell, 0)]
    assert log.count("move end") == 1
    # the second phase's switch had no move to hide behind: it is the screen's time, not motion
    assert record.timings["screen_s"] > 0


async def test_a_protective_stop_mid_move_is_incomplete_and_says_so(setup):
    from cell.hal import ProtectiveStop

    _, base, gold, plan = setup
    log = Log()
    robot = FakeRobot(log)

    async def stopped(pose, speed_m_s=0.25, accel_m_s2=1.2):
        raise ProtectiveStop("robot", "moveL ended in a protective stop")

    robot.move_pose = stopped
    engine = RecipeEngine(robot, FakeScreen(log), FakeCamera(log, [base]), ManualClock())
    record = await engine.run(plan, gold, PartInfo(1, 1))
    assert record.outcome.verdict is Verdict.INCOMPLETE
    assert record.outcome.protective_stop and "protective stop" in record.outcome.reason
    assert record.outcome.links["robot"] is True  # a stop is not a lost link
    assert record.outcome.device_fault is None  # the stop has its own alarm and path


async def test_a_refused_pattern_is_the_screens_fault(setup):
    """A device error that is not a lost link (the screen refused or misreported the pattern)
    still names its device: the controller raises that device's alarm (issue 19)."""
    from cell.hal import DeviceProtocolError

    _, base, gold, plan = setup
    log = Log()
    screen = FakeScreen(log)

    async def garbled(spec):
        raise DeviceProtocolError("screen", "answer 'xq!' is not a reply")

    screen.show_pattern = garbled
    engine = RecipeEngine(FakeRobot(log), screen, FakeCamera(log, [base]), ManualClock())
    record = await engine.run(plan, gold, PartInfo(1, 1))
    assert record.outcome.verdict is Verdict.INCOMPLETE
    assert record.outcome.device_fault == "screen"
    assert record.outcome.links["screen"] is True  # a bad answer is not a lost link
