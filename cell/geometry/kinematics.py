"""UR5e kinematics from the public DH table: forward, and analytic inverse with every solution.

Pure numpy. Joint angles follow the real controller (the same as MuJoCo Menagerie's UR5e), and
poses are in the controller's base frame as ``(x, y, z, rx, ry, rz)`` with a rotation vector.
The inverse is the closed form for UR arms (three parallel middle axes): up to 8 solutions in
(-pi, pi], each then repeated at +-2 pi where the joint range allows.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from cell.hal import Joints, Pose

Vec = Sequence[float] | np.ndarray
"""Anything holding floats by index: a tuple, a list or a numpy vector."""

D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
LINK_MASS_KG = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)

# Joint ranges of the UR5e: +-360 deg, the elbow +-180 deg (it cannot pass through itself).
JOINT_LIMITS_RAD: tuple[tuple[float, float], ...] = (
    (-2 * np.pi, 2 * np.pi),
    (-2 * np.pi, 2 * np.pi),
    (-np.pi, np.pi),
    (-2 * np.pi, 2 * np.pi),
    (-2 * np.pi, 2 * np.pi),
    (-2 * np.pi, 2 * np.pi),
)
MAX_JOINT_SPEED_RAD_S = np.pi  # 180 deg/s on every UR5e joint
MAX_JOINT_ACCEL_RAD_S2 = 40.0  # what ur-rtde accepts
MAX_TOOL_SPEED_M_S = 3.0
MAX_TOOL_ACCEL_M_S2 = 150.0


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def fk_frames(q: Vec) -> list[np.ndarray]:
    """Frames 0 (base) to 6 (flange) as 4x4 matrices in the base frame."""
    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ dh(q[i], D[i], A[i], ALPHA[i]))
    return frames


def fk_flange(q: Vec) -> np.ndarray:
    t = np.eye(4)
    for i in range(6):
        t = t @ dh(q[i], D[i], A[i], ALPHA[i])
    return t


def rotvec_to_matrix(r: Vec) -> np.ndarray:
    v = np.asarray(r, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * (kx @ kx)


def matrix_to_rotvec(m: np.ndarray) -> np.ndarray:
    r = np.asarray(m, dtype=float)[:3, :3]
    cos = float(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))
    angle = float(np.arccos(cos))
    if angle < 1e-9:
        return np.zeros(3)
    if np.pi - angle < 1e-6:
        # near 180 deg the antisymmetric part vanishes: take the axis from r + I
        b = (r + np.eye(3)) / 2
        axis = np.sqrt(np.clip(np.diag(b), 0.0, None))
        i = int(np.argmax(axis))
        axis = b[:, i] / np.sqrt(b[i, i])
        return axis * angle
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return w / (2 * np.sin(angle)) * angle


def pose_to_matrix(pose: Vec) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotvec_to_matrix(pose[3:6])
    t[:3, 3] = pose[:3]
    return t


def matrix_to_pose(t: np.ndarray) -> Pose:
    r = matrix_to_rotvec(t)
    p = t[:3, 3]
    return (float(p[0]), float(p[1]), float(p[2]), float(r[0]), float(r[1]), float(r[2]))


def fk_pose(q: Vec, tcp: Vec = (0, 0, 0, 0, 0, 0)) -> Pose:
    """TCP pose in the base frame for joint angles ``q`` and TCP offset ``tcp`` (flange frame)."""
    return matrix_to_pose(fk_flange(q) @ pose_to_matrix(tcp))


def within_limits(q: Vec, tol: float = 1e-9) -> bool:
    return all(lo - tol <= v <= hi + tol for v, (lo, hi) in zip(q, JOINT_LIMITS_RAD, strict=True))


def _wrap(x: float) -> float:
    return float((x + np.pi) % (2 * np.pi) - np.pi)


def ik_flange(t: np.ndarray, q6_singular: float = 0.0) -> np.ndarray:
    """The up to 8 analytic solutions (wrapped to [-pi, pi)) placing the flange at ``t``.

    At the wrist singularity (joint 5 near 0) joints 4 and 6 turn about one axis; joint 6 is then
    set to ``q6_singular`` and joint 4 takes the rest.
    """
    d4, d6 = D[3], D[5]
    a2, a3 = A[1], A[2]
    r = t[:3, :3]
    p = t[:3, 3]
    p05 = p - d6 * r[:, 2]
    rxy = float(np.hypot(p05[0], p05[1]))
    if rxy < abs(d4) - 1e-9:
        return np.zeros((0, 6))
    psi = float(np.arctan2(p05[1], p05[0]))
    phi = float(np.arccos(np.clip(d4 / max(rxy, 1e-12), -1.0, 1.0)))
    sols: list[list[float]] = []
    for q1 in (psi + phi + np.pi / 2, psi - phi + np.pi / 2):
        s1, c1 = np.sin(q1), np.cos(q1)
        c5 = (p[0] * s1 - p[1] * c1 - d4) / d6
        if abs(c5) > 1 + 1e-9:
            continue
        a5 = float(np.arccos(np.clip(c5, -1.0, 1.0)))
        for q5 in (a5, -a5):
            s5 = np.sin(q5)
            if abs(s5) < 1e-6:
                q6 = q6_singular
            else:
                # the z row of R01^T R06 = Rz(q234) Ry(-q5) Rz(q6) is (s5 c6, -s5 s6, c5)
                x, y = r[:, 0], r[:, 1]
                q6 = float(np.arctan2(-(s1 * y[0] - c1 * y[1]) / s5, (s1 * x[0] - c1 * x[1]) / s5))
            t01 = dh(q1, D[0], A[0], ALPHA[0])
            t45 = dh(q5, D[4], A[4], ALPHA[4])
            t56 = dh(q6, D[5], A[5], ALPHA[5])
            t14 = np.linalg.inv(t01) @ t @ np.linalg.inv(t45 @ t56)
            # joints 2-4 turn about parallel axes: the arm lies in frame 1's x-y plane, and
            # t14's origin is frame 3's origin moved d4 along that plane's normal (dropped)
            px, py = t14[0, 3], t14[1, 3]
            c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1 + 1e-9:
                continue
            a3_ = float(np.arccos(np.clip(c3, -1.0, 1.0)))
            for q3 in (a3_, -a3_):
                q2 = float(np.arctan2(py, px) - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3)))
                t12 = dh(q2, D[1], A[1], ALPHA[1])
                t23 = dh(q3, D[2], A[2], ALPHA[2])
                t34 = np.linalg.inv(t12 @ t23) @ t14
                q4 = float(np.arctan2(t34[1, 0], t34[0, 0]))
                sols.append([_wrap(v) for v in (q1, q2, q3, q4, q5, q6)])
    return np.array(sols) if sols else np.zeros((0, 6))


def ik(
    pose: Vec,
    tcp: Vec = (0, 0, 0, 0, 0, 0),
    limits: Sequence[tuple[float, float]] = JOINT_LIMITS_RAD,
    q6_singular: float = 0.0,
) -> np.ndarray:
    """Every joint solution within ``limits`` reaching the TCP ``pose``: an (N, 6) array.

    Each analytic solution is repeated with every joint shifted by a multiple of 2 pi that stays
    in its range, since a UR joint reaches the same angle twice over +-360 deg.
    """
    t = pose_to_matrix(pose) @ np.linalg.inv(pose_to_matrix(tcp))
    base = ik_flange(t, q6_singular)
    out: list[tuple[float, ...]] = []
    for sol in base:
        options = []
        for v, (lo, hi) in zip(sol, limits, strict=True):
            opts = [
                v + k * 2 * np.pi for k in (-1, 0, 1) if lo - 1e-9 <= v + k * 2 * np.pi <= hi + 1e-9
            ]
            options.append(opts)
        out.extend(itertools.product(*options))
    if not out:
        return np.zeros((0, 6))
    return np.unique(np.round(np.array(out), 12), axis=0)


def ik_nearest(
    pose: Vec,
    q_near: Vec,
    tcp: Vec = (0, 0, 0, 0, 0, 0),
    limits: Sequence[tuple[float, float]] = JOINT_LIMITS_RAD,
) -> Joints | None:
    """The solution closest to ``q_near`` (largest joint move smallest), or None."""
    sols = ik(pose, tcp, limits, q6_singular=float(q_near[5]))
    if len(sols) == 0:
        return None
    cost = np.max(np.abs(sols - np.asarray(q_near)), axis=1) + 1e-3 * np.sum(
        np.abs(sols - np.asarray(q_near)), axis=1
    )
    best = sols[int(np.argmin(cost))]
    return tuple(float(v) for v in best)  # type: ignore[return-value]


def pose_distance(a: Vec, b: Vec) -> tuple[float, float]:
    """(translation m, rotation rad) between two poses."""
    ta, tb = pose_to_matrix(a), pose_to_matrix(b)
    dr = ta[:3, :3].T @ tb[:3, :3]
    return float(np.linalg.norm(ta[:3, 3] - tb[:3, 3])), float(np.linalg.norm(matrix_to_rotvec(dr)))
