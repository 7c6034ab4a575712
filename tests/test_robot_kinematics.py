"""UR5e kinematics: analytic FK/IK against each other and against MuJoCo's model of the cell."""

from __future__ import annotations

import numpy as np
import pytest

from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT
from sim.robot.collision import CollisionChecker

TCP = DEFAULT_LAYOUT.tcp_offset


@pytest.fixture(scope="module")
def checker() -> CollisionChecker:
    return CollisionChecker()


def test_forward_kinematics_matches_mujoco(checker: CollisionChecker) -> None:
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, (200, 6)):
        analytic = kin.fk_flange(q) @ kin.pose_to_matrix(TCP)
        assert np.allclose(checker.tcp_pose_matrix(q), analytic, atol=1e-9)


def test_known_pose_zero_joints() -> None:
    # all joints at zero: the arm lies along -x, flange offsets d4 and d6 along -y and z
    x, y, z = kin.fk_pose(np.zeros(6))[:3]
    assert x == pytest.approx(-0.8172)
    assert y == pytest.approx(-0.1333 - 0.0996)
    assert z == pytest.approx(0.1625 - 0.0997)


def test_inverse_kinematics_finds_every_solution_within_limits() -> None:
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, (25, 6)):
        q[2] = np.clip(q[2], -3.0, 3.0)
        pose = kin.fk_pose(q, TCP)
        sols = kin.ik(pose, TCP)
        assert len(sols) > 0
        for s in sols:
            assert kin.within_limits(s)
            assert np.allclose(kin.fk_pose(s, TCP)[:3], pose[:3], atol=1e-9)
            t, r = kin.pose_distance(kin.fk_pose(s, TCP), pose)
            assert t < 1e-9 and r < 1e-7
        # the original configuration is among them, as is each 2-pi twin that fits the range
        assert np.min(np.max(np.abs(sols - q), axis=1)) < 1e-7
        twin = q.copy()
        twin[0] += -2 * np.pi if q[0] > 0 else 2 * np.pi
        assert np.min(np.max(np.abs(sols - twin), axis=1)) < 1e-7


def test_eight_distinct_branches_in_a_general_pose() -> None:
    q = np.array([0.3, -1.2, 1.0, -0.7, 0.9, 0.4])
    assert len(kin.ik_flange(kin.fk_flange(q))) == 8


def test_unreachable_pose_has_no_solution() -> None:
    assert len(kin.ik((2.0, 0.0, 0.5, 0.0, np.pi, 0.0), TCP)) == 0
    assert kin.ik_nearest((2.0, 0.0, 0.5, 0.0, np.pi, 0.0), np.zeros(6), TCP) is None


def test_nearest_solution_and_wrist_singularity() -> None:
    q = np.array([0.2, -1.4, 1.3, -1.5, 1e-9, 0.7])  # wrist 2 at zero: joints 4 and 6 align
    best = kin.ik_nearest(kin.fk_pose(q, TCP), q, TCP)
    assert best is not None
    assert np.allclose(kin.fk_pose(best, TCP), kin.fk_pose(q, TCP), atol=1e-6)


def test_rotation_vector_round_trip_near_pi() -> None:
    for r in ([0.0, np.pi, 0.0], [np.pi - 1e-8, 0.0, 0.0], [0.1, -0.2, 0.3], [0.0, 0.0, 0.0]):
        m = kin.rotvec_to_matrix(r)
        assert np.allclose(kin.rotvec_to_matrix(kin.matrix_to_rotvec(m)), m, atol=1e-7)
