"""A recipe compiled to a plan: a flat tuple of small frozen steps from a closed set.

Steps: :class:`Move` (robot to a capture pose, or with ``capture == RETRACT`` after the last
capture to where the part is exchanged and the next cycle starts), :class:`ShowPattern`, :class:`Configure`
(camera settings), :class:`Settle`, :class:`Capture`, :class:`Compare`, :class:`Report` (the
verdict handed to the controller, which signals the PLC in its handshake). A plan can be
checked with no device (:func:`dry_run`): reachability of every pose, sensor region inside the
sensor, exposures in range, golden data for every capture.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cell.hal import CameraSettings, Joints, PatternSpec, Pose, Roi
from cell.recipe.golden import GoldenSet
from cell.recipe.schema import Recipe
from cell.recipe.screen_pattern import screen_pattern

RETRACT = -1  # Move.capture of the move after the last capture


@dataclass(frozen=True)
class Move:
    """To a capture pose: by joints (moveJ) where the plan knows the arm configuration, else
    linearly to the TCP pose (moveL)."""

    capture: int
    pose: Pose  # TCP in the robot base frame
    joints: Joints | None = None
    speed_rad_s: float = 1.05  # moveJ's leading joint (the recipe's motion:)
    accel_rad_s2: float = 1.4
    # a via point on the way to ``capture`` (its 1-based place among them): the robot stops
    # there and goes on; no exposure is taken
    via: int = 0

    @property
    def label(self) -> str:
        where = "retract" if self.capture == RETRACT else f"capture {self.capture}"
        return f"{where}'s via point {self.via}" if self.via else where


@dataclass(frozen=True)
class ShowPattern:
    spec: PatternSpec
    brightness_pct: float


@dataclass(frozen=True)
class Configure:
    settings: CameraSettings


@dataclass(frozen=True)
class Settle:
    seconds: float


@dataclass(frozen=True)
class Capture:
    capture: int


@dataclass(frozen=True)
class Compare:
    capture: int


@dataclass(frozen=True)
class Report:
    pass


Step = Move | ShowPattern | Configure | Settle | Capture | Compare | Report


@dataclass(frozen=True)
class Plan:
    recipe: Recipe
    steps: tuple[Step, ...]
    poses: tuple[Pose, ...]

    def summary(self) -> str:
        counts: dict[str, int] = {}
        for s in self.steps:
            counts[type(s).__name__] = counts.get(type(s).__name__, 0) + 1
        parts = ", ".join(f"{n} {k}" for k, n in counts.items())
        return (
            f"recipe {self.recipe.name} v{self.recipe.version}: {len(self.steps)} steps ({parts})"
        )


@dataclass(frozen=True)
class Limits:
    """What the cell's devices accept, for the dry run."""

    sensor_width_px: int
    sensor_height_px: int
    exposure_min_us: float = 10.0
    exposure_max_us: float = 1_000_000.0


PoseFor = Callable[[float, float, float], Pose]
"""(yaw_deg, pitch_deg, standoff_mm) -> TCP pose in the base frame."""

Reach = Callable[[Pose], str | None]
"""None when the robot reaches the pose without collision, else why not."""

JointsFor = Callable[[list[Pose]], list[Joints | None]]
"""The arm configuration for each capture pose in order (None where none is known)."""

Retract = tuple[Pose, Joints]
"""Where the arm goes after the last capture: the pose (and configuration) the part exchange
needs clear and the next cycle starts from. The planner's tour (home, captures, home) assumes
it; without it the next cycle's first move starts at the last capture, a move nobody checked."""


def shifted(spec: PatternSpec, shift_regions: tuple[float, float]) -> PatternSpec:
    """``spec`` at the phase a capture asks for: (x, y) in regions to screen pixels."""
    sx, sy = (round(f * spec.cell_px) % spec.cell_px for f in shift_regions)
    return replace(spec, shift_px=(sx, sy))


def compile_plan(
    recipe: Recipe,
    pose_for: PoseFor,
    projector_px_per_mm: float,
    joints_for: JointsFor | None = None,
    retract: Retract | None = None,
) -> Plan:
    base = screen_pattern(recipe, projector_px_per_mm)
    steps: list[Step] = []
    poses = [pose_for(c.yaw_deg, c.pitch_deg, c.standoff_mm) for c in recipe.captures]
    vias = [[pose_for(y, p, c.standoff_mm) for y, p in c.via] for c in recipe.captures]
    last_standoff = recipe.captures[-1].standoff_mm
    retract_vias = [pose_for(y, p, last_standoff) for y, p in recipe.motion.retract_via]
    # one configuration sequence, via points in their places, so each is chosen from the one
    # before it as the robot will move
    sequence = [q for i in range(len(poses)) for q in (*vias[i], poses[i])] + retract_vias
    known = joints_for(sequence) if joints_for is not None else [None] * len(sequence)
    at = 0
    joints, via_joints = [], []
    for i in range(len(poses)):
        via_joints.append(known[at : at + len(vias[i])])
        joints.append(known[at + len(vias[i])])
        at += len(vias[i]) + 1
    retract_joints = known[at:]
    shown: PatternSpec | None = None
    speeds = (recipe.motion.joint_speed_rad_s, recipe.motion.joint_accel_rad_s2)
    for i, cap in enumerate(recipe.captures):
        pose = poses[i]
        spec = shifted(base, cap.pattern_shift)
        if spec != shown:  # sent with the move where there is one; awaited at the Settle
            steps.append(ShowPattern(spec, recipe.pattern.brightness_pct))
            shown = spec
        settings = CameraSettings(
            exposure_us=cap.exposure_us or recipe.camera.exposure_us,
            gain_db=recipe.camera.gain_db,
            roi=cap.roi,
            pixel_format=recipe.camera.pixel_format,
        )
        for k, (vp, vq) in enumerate(zip(vias[i], via_joints[i], strict=True)):
            steps.append(Move(i, vp, vq, *speeds, via=k + 1))
        # A second exposure at the same pose (another pattern phase) needs no move.
        if i == 0 or vias[i] or poses[i] != poses[i - 1] or joints[i] != joints[i - 1]:
            steps.append(Move(i, pose, joints[i], *speeds))
        steps += [Configure(settings), Settle(cap.settle_s), Capture(i), Compare(i)]
    if retract is not None:  # overlaps the last compares; the Report waits for both
        for k, (vp, vq) in enumerate(zip(retract_vias, retract_joints, strict=True)):
            steps.append(Move(RETRACT, vp, vq, *speeds, via=k + 1))
        steps.append(Move(RETRACT, retract[0], retract[1], *speeds))
    steps.append(Report())
    return Plan(recipe, tuple(steps), tuple(poses))


PathCheck = Callable[[Joints, Joints], str | None]
"""None when moveJ's straight joint path from the first configuration to the second is free,
else why not (e.g. the robot twin's collision model)."""


def dry_run(
    plan: Plan,
    limits: Limits,
    reach: Reach | None,
    golden: GoldenSet | None,
    path: PathCheck | None = None,
    golden_context: dict[str, Any] | None = None,
    golden_dir: Path | None = None,
) -> list[str]:
    """Every problem that would stop this plan, checked with no device; empty when it can run.
    With ``path``, every move between known configurations too, including the retract back to
    the first capture's start (the cycle repeats)."""
    problems: list[str] = []
    if path is not None:
        problems += path_problems(plan, path)
    for step in plan.steps:
        if isinstance(step, Move) and reach is not None:
            why = reach(step.pose)
            if why:
                problems.append(f"{step.label}: pose not reachable: {why}")
        elif isinstance(step, Configure):
            s = step.settings
            if not (limits.exposure_min_us <= s.exposure_us <= limits.exposure_max_us):
                problems.append(
                    f"exposure {s.exposure_us} us outside {limits.exposure_min_us}.."
                    f"{limits.exposure_max_us} us"
                )
            roi = s.roi or Roi(0, 0, limits.sensor_width_px, limits.sensor_height_px)
            if not roi.fits(limits.sensor_width_px, limits.sensor_height_px):
                problems.append(
                    f"sensor region {roi} outside the {limits.sensor_width_px} x "
                    f"{limits.sensor_height_px} sensor"
                )
    if golden is None:
        at: Path = golden_dir or plan.recipe.golden_dir()
        problems.append(
            f"no golden data at {at}: run `cell teach --recipe {plan.recipe.name}` first"
        )
    else:
        problems += golden.problems_for(plan.recipe, golden_context)
    return problems


def path_problems(plan: Plan, path: PathCheck) -> list[str]:
    """The moves of one cycle (retract -> captures -> retract) whose path ``path`` refuses, each
    leg through a via point on its own."""
    moves = [s for s in plan.steps if isinstance(s, Move) and s.joints is not None]
    home = [m for m in moves if m.capture == RETRACT and not m.via]
    seq = home[-1:] + [m for m in moves if m.capture != RETRACT or m.via] + home[-1:]
    out = []
    for a, b in itertools.pairwise(seq):
        assert a.joints is not None and b.joints is not None
        why = path(a.joints, b.joints)
        if why:
            out.append(f"move {a.label} -> {b.label}: {why}")
    return out
