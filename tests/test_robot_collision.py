"""Collision of the arm and tool with itself and with the table, fixture and part."""

from __future__ import annotations

import numpy as np
import pytest

from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT, HOME_Q
from cell.geometry.viewpoints import capture_pose
from sim.robot.collision import CollisionChecker


@pytest.fixture(scope="module")
def checker() -> CollisionChecker:
    return CollisionChecker()


def test_working_poses_are_free(checker: CollisionChecker) -> None:
    for q in (HOME_Q, (0, -1.57, 1.57, -1.57, -1.57, 0), (0, -np.pi / 2, 0, -np.pi / 2, 0, 0)):
        assert checker.contacts(q) == ()


def test_links_below_the_table_collide(checker: CollisionChecker) -> None:
    contacts = checker.contacts((0, 0.5, 0, 0, 0, 0))  # upper arm tilted down through the table
    assert any("table" in (c.geom1, c.geom2) for c in contacts)


def test_folded_arm_collides_with_itself(checker: CollisionChecker) -> None:
    contacts = checker.contacts((0, -1.57, 3.0, 0, 0, 0))
    names = {n for c in contacts for n in (c.geom1, c.geom2)}
    assert contacts and "table" not in names


def test_camera_into_the_part_collides(checker: CollisionChecker) -> None:
    pose = list(capture_pose(0, 0))
    pose[2] = DEFAULT_LAYOUT.part_top_z_m - 0.005  # the camera's front 5 mm into the part
    q = kin.ik_nearest(pose, HOME_Q, DEFAULT_LAYOUT.tcp_offset)
    assert q is not None
    assert any("part" in (c.geom1, c.geom2) for c in checker.contacts(q))


def test_path_check_finds_the_first_contact(checker: CollisionChecker) -> None:
    free = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
    path = np.array([free, (0.0, -1.57, 3.0, 0.0, 0.0, 0.0)])
    hit = checker.first_collision(path)
    assert hit is not None
    s, _contact = hit
    assert 0.0 < s < 1.0
    assert checker.contacts(path[0] + (path[1] - path[0]) * s)
    assert not checker.contacts(path[0] + (path[1] - path[0]) * (s - 0.01))
    assert checker.first_collision(np.array([HOME_Q, free])) is None
