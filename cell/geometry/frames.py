"""Frames of the cell in millimetres: the camera's pose in the part frame from the robot's TCP
pose, and the projector's mount on the tool. Plain numpy; the controller, the planner and the
camera twin read them from here (the twin never defines its own)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def projector_offset(baseline_mm: float = 60.0, standoff_mm: float = 300.0) -> np.ndarray:
    """Camera-to-projector pose: ``baseline_mm`` along the camera's +x, turned about the
    camera's y so its axis meets the optical axis at ``standoff_mm``."""
    a = math.atan2(baseline_mm, standoff_mm)
    c, s = math.cos(a), math.sin(a)
    off = np.eye(4)
    off[:3, :3] = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    off[0, 3] = baseline_mm
    return off


DEFAULT_PROJECTOR_OFFSET = projector_offset()


def tcp_in_part_mm(
    tcp_pose_base: Sequence[float],
    part_centre_base_m: Sequence[float],
    part_yaw_rad: float = 0.0,
) -> np.ndarray:
    """The camera pose for a pose source: the robot's TCP pose (UR form: metres and a rotation
    vector, base frame; the TCP is the camera's optical centre with OpenCV axes) as a 4x4 in
    the part frame in millimetres. The part frame is the base frame turned by ``part_yaw_rad``
    about z and moved to ``part_centre_base_m`` (cell/geometry/layout.py)."""
    from scipy.spatial.transform import Rotation

    tcp = np.eye(4)
    tcp[:3, :3] = Rotation.from_rotvec(np.asarray(tcp_pose_base[3:6], dtype=float)).as_matrix()
    tcp[:3, 3] = np.asarray(tcp_pose_base[:3], dtype=float) * 1000.0
    part = np.eye(4)
    c, s = math.cos(part_yaw_rad), math.sin(part_yaw_rad)
    part[:2, :2] = np.array([[c, -s], [s, c]])
    part[:3, 3] = np.asarray(part_centre_base_m, dtype=float) * 1000.0
    return np.linalg.inv(part) @ tcp
