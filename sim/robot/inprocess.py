"""``SimRobot``: the robot twin without a wire, implementing :class:`cell.hal.Robot` on MuJoCo.

Same model, planner and safety rules as the controller emulator (``cell twin robot``), so unit
tests and the contract test see the same behaviour: moves take their UR5e time on the injected
clock (instant with a :class:`~cell.clock.ManualClock`), a move that would collide or leave the
joint limits ends in a protective stop with the arm where it stopped, and the stop persists until
:meth:`SimRobot.unlock_protective_stop` (refused during ``unlock_delay_s``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from cell.hal import (
    DeviceBase,
    DeviceDisconnected,
    DeviceError,
    Joints,
    Pose,
    ProtectiveStop,
    RobotSafety,
)
from sim.robot.controller import HOME_Q, UNLOCK_TOO_EARLY
from sim.robot.motion import Motion, MotionError, Planner


def _vector(name: str, values: Sequence[float]) -> np.ndarray:
    v = [float(x) for x in values]
    if len(v) != 6 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be 6 finite numbers, got {values!r}")
    return np.array(v)


def _in_range(name: str, value: float, hi: float) -> float:
    if not (0 < value <= hi):
        raise ValueError(f"{name} must be in (0, {hi}], got {value}")
    return float(value)


class SimRobot(DeviceBase):
    def __init__(
        self,
        layout: CellLayout = DEFAULT_LAYOUT,
        *,
        clock: Clock | None = None,
        q_start: Sequence[float] = HOME_Q,
        unlock_delay_s: float = 5.0,
        name: str = "robot",
    ) -> None:
        self.layout = layout
        self.clock: Clock = clock or MonotonicClock()
        self.name = name
        self.unlock_delay_s = unlock_delay_s
        self.tcp_offset: tuple[float, ...] = layout.tcp_offset
        self._q = np.asarray(q_start, float).copy()
        self._planner: Planner | None = None
        self._pstop_reason: str | None = None
        self._pstop_at_s = 0.0
        self.last_motion: Motion | None = None
        self.motion_time_s = 0.0  # simulated seconds spent moving, all moves together

    async def connect(self) -> None:
        if self._planner is None:
            from sim.robot.collision import CollisionChecker

            self._planner = Planner(CollisionChecker(self.layout))

    async def close(self) -> None:
        self._planner = None

    def _require(self) -> Planner:
        if self._planner is None:
            raise DeviceDisconnected(self.name, "not connected (call connect() first)")
        return self._planner

    async def _run(self, motion: Motion, what: str) -> None:
        self.last_motion = motion
        duration = motion.duration_s
        await self.clock.sleep(duration)
        self.motion_time_s += duration
        self._q = motion.q_at(duration)
        if motion.stop_s is not None:
            self._pstop_reason = motion.stop_reason or "safety"
            self._pstop_at_s = self.clock.now_s()
            raise ProtectiveStop(
                self.name, f"{what} ended in a protective stop: {self._pstop_reason}"
            )
        self._q = motion.target_q.copy()

    def _refuse_if_stopped(self) -> None:
        if self._pstop_reason is not None:
            raise ProtectiveStop(self.name, "protective stop active; an operator must unlock it")

    async def move_joints(
        self, q_rad: Sequence[float], speed_rad_s: float = 1.05, accel_rad_s2: float = 1.4
    ) -> None:
        q = _vector("q_rad", q_rad)
        v = _in_range("speed_rad_s", speed_rad_s, 3.14)
        a = _in_range("accel_rad_s2", accel_rad_s2, 40.0)
        planner = self._require()
        self._refuse_if_stopped()
        await self._run(planner.movej(self._q, q, v, a), "moveJ")

    async def move_pose(self, pose: Pose, speed_m_s: float = 0.25, accel_m_s2: float = 1.2) -> None:
        p = _vector("pose", pose)
        v = _in_range("speed_m_s", speed_m_s, 3.0)
        a = _in_range("accel_m_s2", accel_m_s2, 150.0)
        planner = self._require()
        self._refuse_if_stopped()
        try:
            motion = planner.movel(self._q, p, v, a, self.tcp_offset)
        except MotionError as exc:
            raise DeviceError(self.name, f"moveL refused: {exc}") from exc
        await self._run(motion, "moveL")

    async def actual_joints(self) -> Joints:
        self._require()
        return tuple(float(v) for v in self._q)  # type: ignore[return-value]

    async def actual_pose(self) -> Pose:
        self._require()
        return kin.fk_pose(self._q, self.tcp_offset)

    async def stop(self) -> None:
        self._require()  # moves complete within their await: nothing is left moving

    async def safety(self) -> RobotSafety:
        self._require()
        stopped = self._pstop_reason is not None
        return RobotSafety(stopped, False, "PROTECTIVE_STOP" if stopped else "NORMAL")

    async def unlock_protective_stop(self) -> None:
        self._require()
        if self._pstop_reason is None:
            return
        if self.clock.now_s() - self._pstop_at_s < self.unlock_delay_s:
            raise DeviceError(self.name, f"unlock refused: {UNLOCK_TOO_EARLY}")
        self._pstop_reason = None
