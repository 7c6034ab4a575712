"""Motion timing and planning at the UR5e's limits: moveJ, moveL and stops, with safety scans.

moveJ is a straight line in joint space whose leading joint (the one with the largest move)
follows a trapezoid at the asked speed and acceleration, as on a UR controller; the other joints
are scaled to arrive together. moveL is a straight TCP line with the orientation slerped, timed
by a trapezoid on the TCP distance (or on the rotation angle when that takes longer), then
stretched where a joint would pass 180 deg/s (near singularities). Times are simulated seconds.

A plan is scanned before it runs: the first sample that leaves the joint limits, collides, or
cannot be reached (moveL) becomes the plan's ``stop_s``; executing it ends there in a protective
stop, with the arm where it stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cell.geometry import kinematics as kin
from cell.geometry.kinematics import Vec
from sim.robot.collision import DEFAULT_MAX_STEP_RAD, CollisionChecker


class MotionError(Exception):
    """A motion that cannot be planned at all (a controller raises a runtime error)."""


@dataclass(frozen=True)
class Trapezoid:
    """Distance ``distance`` covered from rest to rest at speed ``v`` and acceleration ``a``;
    with ``v0 > 0`` it is a pure deceleration from ``v0`` (a stop)."""

    distance: float
    v: float
    a: float
    v0: float = 0.0

    @property
    def t_acc(self) -> float:
        if self.v0 > 0:
            return 0.0
        return min(self.v / self.a, math.sqrt(max(self.distance, 0.0) / self.a))

    @property
    def v_peak(self) -> float:
        return self.v0 if self.v0 > 0 else self.a * self.t_acc

    @property
    def t_flat(self) -> float:
        if self.v0 > 0 or self.distance <= 0:
            return 0.0
        return max(0.0, (self.distance - self.v_peak * self.t_acc) / self.v_peak)

    @property
    def duration_s(self) -> float:
        if self.distance <= 0:
            return 0.0
        if self.v0 > 0:
            return self.v0 / self.a
        return 2 * self.t_acc + self.t_flat

    def dist_at(self, t: float) -> float:
        d, a = self.distance, self.a
        if d <= 0:
            return 0.0
        tt = min(max(t, 0.0), self.duration_s)
        if self.v0 > 0:
            return min(d, self.v0 * tt - 0.5 * a * tt * tt)
        ta, tf, vp = self.t_acc, self.t_flat, self.v_peak
        if tt < ta:
            return 0.5 * a * tt * tt
        if tt < ta + tf:
            return 0.5 * a * ta * ta + vp * (tt - ta)
        rest = self.duration_s - tt
        return d - 0.5 * a * rest * rest

    def speed_at(self, t: float) -> float:
        if self.distance <= 0 or (t <= 0 and self.v0 <= 0) or t >= self.duration_s:
            return 0.0
        if self.v0 > 0:
            return max(0.0, self.v0 - self.a * t)
        ta, tf = self.t_acc, self.t_flat
        if t < ta:
            return self.a * t
        if t < ta + tf:
            return self.v_peak
        return self.a * (self.duration_s - t)

    def time_at(self, dist: float) -> float:
        """Inverse of :meth:`dist_at` (bisection: monotonic and cheap enough)."""
        lo, hi = 0.0, self.duration_s
        for _ in range(60):
            mid = (lo + hi) / 2
            if self.dist_at(mid) < dist:
                lo = mid
            else:
                hi = mid
        return hi


@dataclass(frozen=True)
class Motion:
    """A planned motion: a joint path (N, 6) at even steps of s in [0, 1], timed by a profile.

    ``stop_s``/``stop_reason`` say where a safety check ends it (None: it completes).
    """

    kind: str
    path_q: np.ndarray
    profile: Trapezoid
    time_scale: float = 1.0
    stop_s: float | None = None
    stop_reason: str | None = None

    @property
    def full_duration_s(self) -> float:
        return self.profile.duration_s * self.time_scale

    @property
    def duration_s(self) -> float:
        """Until it completes, or until it ends at ``stop_s``."""
        return self.full_duration_s if self.stop_s is None else self.time_at_s(self.stop_s)

    @property
    def target_q(self) -> np.ndarray:
        return self.path_q[-1]

    def s_at(self, t: float) -> float:
        d = self.profile.distance
        s = self.profile.dist_at(t / self.time_scale) / d if d > 0 else 1.0
        return s if self.stop_s is None else min(s, self.stop_s)

    def time_at_s(self, s: float) -> float:
        return self.profile.time_at(s * self.profile.distance) * self.time_scale

    def q_at_s(self, s: float) -> np.ndarray:
        n = len(self.path_q)
        if n == 1:
            return self.path_q[0].copy()
        x = min(max(s, 0.0), 1.0) * (n - 1)
        i = min(int(x), n - 2)
        f = x - i
        return self.path_q[i] + (self.path_q[i + 1] - self.path_q[i]) * f

    def q_at(self, t: float) -> np.ndarray:
        return self.q_at_s(self.s_at(t))

    def qd_at(self, t: float, dt: float = 1e-3) -> np.ndarray:
        if t >= self.duration_s or t < 0:
            return np.zeros(6)
        return (self.q_at(t + dt) - self.q_at(max(0.0, t - dt))) / (dt + min(t, dt))


def _first_limit_violation(path_q: np.ndarray) -> float | None:
    lo = np.array([lim[0] for lim in kin.JOINT_LIMITS_RAD])
    hi = np.array([lim[1] for lim in kin.JOINT_LIMITS_RAD])
    n = len(path_q)
    for i in range(n):
        if np.any(path_q[i] < lo - 1e-9) or np.any(path_q[i] > hi + 1e-9):
            if i == 0:
                return 0.0
            a, b = path_q[i - 1], path_q[i]
            # where the segment crosses the first limit
            fracs = [1.0]
            for j in range(6):
                for lim in (lo[j], hi[j]):
                    if (a[j] - lim) * (b[j] - lim) < 0:
                        fracs.append((lim - a[j]) / (b[j] - a[j]))
            return (i - 1 + max(0.0, min(fracs) - 1e-6)) / (n - 1)
    return None


class Planner:
    """Plans moves for one cell: timing from the profiles, safety from a collision checker."""

    def __init__(
        self, checker: CollisionChecker, max_step_rad: float = DEFAULT_MAX_STEP_RAD
    ) -> None:
        self.checker = checker
        self.max_step_rad = max_step_rad

    def _scan(self, kind: str, path: np.ndarray, prof: Trapezoid, scale: float = 1.0) -> Motion:
        stop_s: float | None = None
        reason: str | None = None
        lim = _first_limit_violation(path)
        if lim is not None:
            stop_s, reason = lim, "joint limit"
        hit = self.checker.first_collision(path, self.max_step_rad)
        if hit is not None and (stop_s is None or hit[0] < stop_s):
            n_steps = max(1.0, float(np.max(np.abs(path[-1] - path[0]))) / self.max_step_rad)
            stop_s, reason = max(0.0, hit[0] - 1.0 / n_steps), f"collision: {hit[1]}"
        return Motion(kind, path, prof, scale, stop_s, reason)

    def movej(self, q0: Vec, q1: Vec, v: float, a: float) -> Motion:
        a0, b0 = np.asarray(q0, float), np.asarray(q1, float)
        v = min(max(v, 1e-6), kin.MAX_JOINT_SPEED_RAD_S)
        a = min(max(a, 1e-6), kin.MAX_JOINT_ACCEL_RAD_S2)
        lead = float(np.max(np.abs(b0 - a0)))
        return self._scan("movej", np.stack([a0, b0]), Trapezoid(lead, v, a))

    def movel(
        self,
        q0: Vec,
        pose1: Vec,
        v: float,
        a: float,
        tcp: Vec,
    ) -> Motion:
        """A straight TCP line from ``fk(q0)`` to ``pose1``. Raises :class:`MotionError` when the
        target has no inverse kinematics solution at all."""
        q_start = np.asarray(q0, float)
        if len(kin.ik(pose1, tcp)) == 0:
            raise MotionError("movel: inverse kinematics failed (target out of reach)")
        t0 = kin.pose_to_matrix(kin.fk_pose(q_start, tcp))
        t1 = kin.pose_to_matrix(pose1)
        length = float(np.linalg.norm(t1[:3, 3] - t0[:3, 3]))
        rot = kin.matrix_to_rotvec(t0[:3, :3].T @ t1[:3, :3])
        angle = float(np.linalg.norm(rot))
        n = max(2, math.ceil(max(length / 0.002, angle / 0.005)) + 1)
        path = [q_start]
        stop_s: float | None = None
        reason = None
        for i in range(1, n):
            s = i / (n - 1)
            t = np.eye(4)
            t[:3, 3] = t0[:3, 3] + (t1[:3, 3] - t0[:3, 3]) * s
            t[:3, :3] = t0[:3, :3] @ kin.rotvec_to_matrix(rot * s)
            q = kin.ik_nearest(kin.matrix_to_pose(t), path[-1], tcp)
            if q is None or np.max(np.abs(np.asarray(q) - path[-1])) > 0.25:
                stop_s = (i - 1) / (n - 1)
                reason = "movel: path leaves the workspace" if q is None else "movel: singularity"
                break
            path.append(np.asarray(q))
        if stop_s is not None:
            # keep the path's even spacing: pad with the last reachable point
            path += [path[-1]] * (n - len(path))
        arr = np.stack(path)
        v = min(max(v, 1e-6), kin.MAX_TOOL_SPEED_M_S)
        a = min(max(a, 1e-6), kin.MAX_TOOL_ACCEL_M_S2)
        prof_t, prof_r = Trapezoid(length, v, a), Trapezoid(angle, v, a)
        prof = prof_t if prof_t.duration_s >= prof_r.duration_s else prof_r
        # stretch time where a joint would pass its speed limit (peak path speed, conservative)
        scale = 1.0
        if prof.duration_s > 0 and len(arr) > 1:
            ds = 1.0 / (len(arr) - 1)
            sdot = prof.v_peak / prof.distance
            qdot = float(np.max(np.abs(np.diff(arr, axis=0)))) / ds * sdot
            scale = max(1.0, qdot / kin.MAX_JOINT_SPEED_RAD_S)
        motion = self._scan("movel", arr, prof, scale)
        if stop_s is not None and (motion.stop_s is None or stop_s < motion.stop_s):
            motion = Motion("movel", arr, prof, scale, stop_s, reason)
        return motion

    def stop(self, q: Vec, qd: Vec, decel_rad_s2: float) -> Motion:
        """Decelerate from joint velocity ``qd`` along its direction (stopj)."""
        qv = np.asarray(qd, float)
        v0 = float(np.max(np.abs(qv)))
        q_arr = np.asarray(q, float)
        if v0 < 1e-9:
            return Motion("stop", np.stack([q_arr, q_arr]), Trapezoid(0.0, 1.0, 1.0))
        a = max(decel_rad_s2, 1e-3)
        dist = v0 * v0 / (2 * a)
        end = q_arr + qv / v0 * dist
        return self._scan("stop", np.stack([q_arr, end]), Trapezoid(dist, v0, a, v0=v0))

    def stop_linear(self, q: Vec, qd: Vec, decel_m_s2: float, tcp: Vec) -> Motion:
        """stopl: the TCP decelerates at ``decel_m_s2``; joints follow proportionally."""
        dt = 1e-3
        qv = np.asarray(qd, float)
        p0 = np.array(kin.fk_pose(q, tcp)[:3])
        p1 = np.array(kin.fk_pose(np.asarray(q) + qv * dt, tcp)[:3])
        v_tcp = float(np.linalg.norm(p1 - p0)) / dt
        v0 = float(np.max(np.abs(qv)))
        if v_tcp < 1e-9 or v0 < 1e-9:
            return self.stop(q, qd, 10.0)
        t_stop = v_tcp / max(decel_m_s2, 1e-3)
        return self.stop(q, qd, v0 / t_stop)


def movej_time_s(q0: Vec, q1: Vec, v: float = 1.05, a: float = 1.4) -> float:
    """How long a moveJ takes, without planning or safety (for planners and cycle estimates)."""
    lead = float(np.max(np.abs(np.asarray(q1, float) - np.asarray(q0, float))))
    return Trapezoid(
        lead, min(v, kin.MAX_JOINT_SPEED_RAD_S), min(a, kin.MAX_JOINT_ACCEL_RAD_S2)
    ).duration_s
