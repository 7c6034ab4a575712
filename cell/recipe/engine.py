"""The recipe engine: executes a compiled plan over the device protocols, one flat loop.

Steps that can overlap do: a Move, a ShowPattern and a Configure are started together and
awaited only at the next Settle, so the pattern is uploaded while the robot moves (a move
through via points awaits each leg before the next); each Compare
runs in a worker thread (OpenCV releases the GIL) while the robot goes to the next capture. A
cycle therefore costs about motion plus settling plus exposures, and the last compare.

Verdict rule (docs/decisions/0002-verdict-safety.md): OK only when every capture was taken,
registered and found clean. A defect seen anywhere makes it NOK. Otherwise any failed, timed-out,
unalignable or interrupted step makes it INCOMPLETE.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field, replace
from typing import Any, assert_never

import numpy as np

from cell.clock import Clock
from cell.cycle import Defect, Outcome, PartInfo
from cell.hal import (
    Camera,
    DeviceDisconnected,
    DeviceError,
    DeviceTimeout,
    Frame,
    PatternScreen,
    Pose,
    ProtectiveStop,
    Robot,
)
from cell.recipe.frame_blame import screen_problem
from cell.recipe.golden import GoldenSet, compare_settings_of
from cell.recipe.plan import (
    Capture,
    Compare,
    Configure,
    Move,
    Plan,
    Report,
    Settle,
    ShowPattern,
)
from cell.status import Verdict
from cell.vision import frame_check
from cell.vision.compare import CompareResult, CompareSettings, compare, overlay

log = logging.getLogger(__name__)

Locate = Callable[[int, Pose, tuple[float, float]], tuple[float, float, float] | None]
"""(capture index, actual TCP pose, blob centroid px) -> point on the part [mm], or None."""


@dataclass
class CaptureRecord:
    index: int
    frame: Frame | None = None
    tcp_pose: Pose | None = None
    result: CompareResult | None = None
    error: str | None = None
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class CycleRecord:
    """Everything one part's cycle produced, for the results store and the report."""

    part: PartInfo
    plan: Plan
    captures: list[CaptureRecord]
    defects: list[Defect]  # every blob; a repeat names the defect it repeats (merged_into)
    outcome: Outcome
    timings: dict[str, float]


class RecipeEngine:
    """Runs plans on the cell's devices. ``on_cycle`` receives every finished CycleRecord."""

    def __init__(
        self,
        robot: Robot,
        screen: PatternScreen,
        camera: Camera,
        clock: Clock,
        locate: Locate | None = None,
        on_cycle: Callable[[CycleRecord], Awaitable[None] | None] | None = None,
    ) -> None:
        self.robot = robot
        self.screen = screen
        self.camera = camera
        self.clock = clock
        self.locate = locate
        self.on_cycle = on_cycle
        self._shown: tuple[Any, float] | None = None
        # (sequence, exposure start) of the last frame the camera gave: a frame that is not
        # newer than it is one the camera gave before (a stale frame, issue 19's fault matrix)
        self._last_frame: tuple[int, float] | None = None
        self.last_pattern_s: float | None = None
        self._golden_stats: dict[tuple[str, int], frame_check.FrameStats] = {}

    async def run(self, plan: Plan, golden: GoldenSet | None, part: PartInfo) -> CycleRecord:
        t0 = time.perf_counter()
        recipe = plan.recipe
        records = [CaptureRecord(i) for i in range(len(recipe.captures))]
        pending: list[asyncio.Task[Any]] = []
        compares: dict[int, asyncio.Task[CompareResult]] = {}
        timings = {
            "motion_s": 0.0,
            "screen_s": 0.0,  # waiting for a pattern switch that no move hid (same pose)
            "settle_s": 0.0,
            "exposure_s": 0.0,
            "compare_wait_s": 0.0,
        }
        moving = False
        failures: list[str] = []
        failed: DeviceError | None = None  # the device error that ended the cycle
        stale = False  # the camera gave a frame it gave before (a camera fault, not the part's)
        blank: str | None = None  # ... or one it did not see the lit part in: whose fault
        settings = compare_settings_of(recipe)
        try:
            for step in plan.steps:
                if isinstance(step, Move):
                    if moving:  # after a via point: the robot runs one motion at a time
                        tm = time.perf_counter()
                        await self._await_all(pending)
                        pending = []
                        timings["motion_s"] += time.perf_counter() - tm
                    move = (
                        self.robot.move_joints(step.joints, step.speed_rad_s, step.accel_rad_s2)
                        if step.joints is not None
                        else self.robot.move_pose(step.pose)
                    )
                    pending.append(asyncio.create_task(move))
                    moving = True
                elif isinstance(step, ShowPattern):
                    if self._shown != (step.spec, step.brightness_pct):
                        pending.append(asyncio.create_task(self._show(step)))
                elif isinstance(step, Configure):
                    pending.append(asyncio.create_task(self.camera.configure(step.settings)))
                elif isinstance(step, Settle):
                    tm = time.perf_counter()
                    await self._await_all(pending)
                    pending = []
                    timings["motion_s" if moving else "screen_s"] += time.perf_counter() - tm
                    moving = False
                    await self.clock.sleep(step.seconds)
                    timings["settle_s"] += step.seconds
                elif isinstance(step, Capture):
                    rec = records[step.capture]
                    tc = time.perf_counter()
                    frame, pose = await asyncio.gather(
                        self.camera.capture(), self.robot.actual_pose()
                    )
                    rec.frame, rec.tcp_pose = frame, pose
                    key = (frame.sequence, frame.exposure_start_s)
                    last, self._last_frame = self._last_frame, key
                    if last is not None and key[0] <= last[0] and key[1] <= last[1]:
                        # the contract says a frame is exposed after its trigger; one the camera
                        # gave before (another pose, pattern or part) is never compared
                        rec.frame, stale = None, True
                        rec.error = f"stale frame (sequence {key[0]} again): not compared"
                    rec.timings["capture_s"] = time.perf_counter() - tc
                    if self.last_pattern_s is not None:  # uploaded for this capture
                        rec.timings["pattern_s"], self.last_pattern_s = self.last_pattern_s, None
                    timings["exposure_s"] += frame.settings.exposure_us * 1e-6
                elif isinstance(step, Compare):
                    rec = records[step.capture]
                    if golden is None or rec.frame is None:
                        rec.error = rec.error or (
                            "no golden data" if golden is None else "no frame"
                        )
                        continue
                    model = golden.models[step.capture]
                    why = self._frame_problem(golden, step.capture, rec.frame.image, recipe)
                    if why is not None:  # a device's fault, not the part's: never compared
                        dark = await screen_problem(self.screen, self._shown)
                        if dark is not None:  # the part was not lit: show the pattern again
                            why, self._shown = f"{why}; {dark}", None
                        rec.error, blank = why, blank or ("camera" if dark is None else "screen")
                        continue
                    compares[step.capture] = asyncio.create_task(
                        asyncio.to_thread(_timed_compare, rec, model, rec.frame.image, settings)
                    )
                elif isinstance(step, Report):
                    tw = time.perf_counter()
                    for i, task in compares.items():
                        try:
                            records[i].result = await task
                        except ValueError as exc:  # shape/dtype mismatch with the golden data
                            records[i].error = f"compare failed: {exc}"
                    timings["compare_wait_s"] = time.perf_counter() - tw
                    # The retract (if any) ran beside the compares; what is left of it is motion.
                    tm = time.perf_counter()
                    await self._await_all(pending)
                    pending = []
                    timings["motion_s"] += time.perf_counter() - tm
                else:
                    assert_never(step)
        except DeviceError as exc:
            failures.append(str(exc))
            failed = exc
        except asyncio.CancelledError:
            for t in [*pending, *compares.values()]:
                t.cancel()
            raise
        finally:
            for t in pending:
                t.cancel()
        for t in compares.values():
            if not t.done():
                t.cancel()
        # Placing blobs on the part casts a ray each: off the event loop, which must keep scanning.
        defects = await asyncio.to_thread(self._defects, plan, records)
        outcome = self._decide(records, defects, failures)
        outcome = replace(
            outcome,
            links=self._links_after(failed),
            protective_stop=isinstance(failed, ProtectiveStop),
            device_fault=self._faulted(failed, "camera" if stale else blank),
        )
        timings["cycle_s"] = time.perf_counter() - t0
        timings["overhead_s"] = max(
            0.0,
            timings["cycle_s"]
            - timings["motion_s"]
            - timings["screen_s"]
            - timings["settle_s"]
            - timings["exposure_s"],
        )
        record = CycleRecord(part, plan, records, defects, outcome, timings)
        if self.on_cycle is not None:
            res = self.on_cycle(record)
            if asyncio.iscoroutine(res):
                await res
        return record

    def _links_after(self, failed: DeviceError | None) -> dict[str, bool]:
        """Each device's link as this cycle saw it: up, except the device whose lost link or
        missed deadline ended the cycle (a refusal or a protective stop is not a lost link)."""
        links = {"robot": True, "screen": True, "camera": True}
        if isinstance(failed, DeviceDisconnected | DeviceTimeout):
            for role, device in (
                ("robot", self.robot),
                ("screen", self.screen),
                ("camera", self.camera),
            ):
                if failed.device == getattr(device, "name", role):
                    links[role] = False
        return links

    def _faulted(self, failed: DeviceError | None, frame: str | None) -> str | None:
        """The role of the device whose error ended the cycle (any but a protective stop, which
        has its own path), else ``frame``: the device a bad frame is put on (the camera, for a
        stale frame or one it did not see the lit part in, cell.vision.frame_check; the screen
        where it was not showing the pattern, cell.recipe.frame_blame). An error naming
        no device of the cell's is put on none (the part is INCOMPLETE all the same)."""
        if failed is not None and not isinstance(failed, ProtectiveStop):
            for role, device in (
                ("robot", self.robot),
                ("screen", self.screen),
                ("camera", self.camera),
            ):
                if failed.device == getattr(device, "name", role):
                    return role
        return frame

    def _frame_problem(
        self, golden: GoldenSet, index: int, image: np.ndarray, recipe: Any
    ) -> str | None:
        """Why the frame is not one of the lit part (:mod:`cell.vision.frame_check`), judged
        against its capture's golden mean (whose statistics are kept per golden version)."""
        key = (golden.version, index)
        if key not in self._golden_stats:
            model = golden.models[index]
            self._golden_stats[key] = frame_check.golden_stats(model.mean, model.upper.dtype)
        try:
            limits = frame_check.limits_of(recipe.detection)
            return frame_check.problem(image, self._golden_stats[key], limits)
        except ValueError as exc:  # a dtype the cell does not know: not a frame to judge
            return f"frame check failed: {exc}"

    async def _show(self, step: ShowPattern) -> None:
        t = time.perf_counter()
        await self.screen.set_brightness(step.brightness_pct)
        await self.screen.show_pattern(step.spec)
        self._shown = (step.spec, step.brightness_pct)
        # Runs while the robot moves; recorded so the report can show what the upload costs.
        self.last_pattern_s = time.perf_counter() - t

    @staticmethod
    async def _await_all(tasks: list[asyncio.Task[Any]]) -> None:
        """Wait for every task; the first device error is raised after all have ended."""
        results = await asyncio.gather(*tasks, return_exceptions=True)
        for r in results:
            if isinstance(r, BaseException):
                raise r

    def _defects(self, plan: Plan, records: list[CaptureRecord]) -> list[Defect]:
        """Blobs of every capture, placed on the part where possible. Blobs closer than
        merge_distance_mm on the part, directly or through a chain of such blobs (within one
        capture or across captures), are one defect, reported once at its first blob; the others
        name it in ``merged_into``."""
        blobs: list[Defect] = []
        for rec in records:
            if rec.result is None or rec.result.unalignable:
                continue
            for blob in rec.result.blobs:
                point: tuple[float, float, float] | None = None
                if self.locate is not None and rec.tcp_pose is not None:
                    point = self.locate(rec.index, rec.tcp_pose, blob.centroid_px)
                blobs.append(
                    Defect(
                        capture=rec.index,
                        polarity=blob.polarity,
                        area_px=int(blob.area_px),
                        contrast_dn=float(blob.contrast_dn),
                        centroid_px=(float(blob.centroid_px[0]), float(blob.centroid_px[1])),
                        point_mm=point,
                    )
                )
        roots = one_place(blobs, plan.recipe.detection.merge_distance_mm)
        return [
            d if roots[i] == i else replace(d, merged_into=roots[i]) for i, d in enumerate(blobs)
        ]

    @staticmethod
    def _decide(
        records: list[CaptureRecord], defects: list[Defect], failures: list[str]
    ) -> Outcome:
        problems = list(failures)
        for rec in records:
            if rec.error:
                problems.append(f"capture {rec.index}: {rec.error}")
            elif rec.frame is None:
                problems.append(f"capture {rec.index}: not taken")
            elif rec.result is None:
                problems.append(f"capture {rec.index}: not compared")
            elif rec.result.unalignable:
                problems.append(f"capture {rec.index}: unalignable ({rec.result.reason})")
        distinct = tuple(d for d in defects if d.distinct)
        details = {"defects": len(distinct), "problems": problems}
        if distinct:
            where = sorted({d.capture for d in distinct})
            reason = f"{len(distinct)} defect(s) in capture(s) {where}"
            if problems:
                reason += f"; also incomplete: {'; '.join(problems)}"
            return Outcome(Verdict.NOK, reason, details, distinct)
        if problems:
            return Outcome(Verdict.INCOMPLETE, "; ".join(problems), details, distinct)
        return Outcome(Verdict.OK, f"{len(records)} capture(s) clean", details)


def one_place(defects: list[Defect], distance_mm: float) -> list[int]:
    """For each defect, the index of the first defect of its place on the part: placed defects
    within ``distance_mm`` of each other are joined, transitively (single linkage); a defect the
    locator could not place is a place of its own."""
    parent = list(range(len(defects)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    placed = [i for i, d in enumerate(defects) if d.point_mm is not None]
    if len(placed) > 1:
        pts = np.asarray([defects[i].point_mm for i in placed], dtype=float)
        for a, i in enumerate(placed[:-1]):
            near = np.flatnonzero(np.linalg.norm(pts[a + 1 :] - pts[a], axis=1) <= distance_mm)
            for b in near:
                ri, rj = find(i), find(placed[a + 1 + int(b)])
                if ri != rj:
                    parent[max(ri, rj)] = min(ri, rj)  # the first defect names the place
    return [find(i) for i in range(len(defects))]


def overlays(record: CycleRecord) -> dict[int, Any]:
    """Overlay pictures per capture (defects outlined), for the store and the report."""
    out = {}
    for rec in record.captures:
        if rec.frame is not None and rec.result is not None:
            out[rec.index] = overlay(rec.frame.image, rec.result)
    return out


def _timed_compare(
    rec: CaptureRecord, model: Any, image: Any, settings: CompareSettings
) -> CompareResult:
    """The compare step, in its worker thread, with its own time on the capture's record."""
    t = time.perf_counter()
    try:
        return compare(model, image, settings)
    finally:
        rec.timings["compare_s"] = time.perf_counter() - t
