"""Capture poses about the part's centre, as in the paper's Figure 16b. Pure geometry (numpy).

Convention (docs/robot-twin.md has the figure and the signs):
- At yaw = pitch = 0 the camera is on the part's normal, ``standoff_m`` above the centre of its
  inspected face, looking straight down (tool z = -part z), with the image's x along the part's
  +x and the image's y along the part's -y.
- ``yaw_deg`` turns the camera about the part's X axis through the centre, ``pitch_deg`` about its
  Y axis, both right-handed: R = Rx(yaw) @ Ry(pitch) (pitch first, then yaw about the fixed X).
  Positive yaw moves the camera towards the part's -y, positive pitch towards its +x.
- The camera keeps looking at the centre (both position and optical axis turn with R); the TCP
  is the camera's optical centre, so the returned pose is the robot's TCP target.
"""

from __future__ import annotations

import numpy as np

from cell.geometry.kinematics import matrix_to_pose
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from cell.hal import Pose


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# the camera frame at yaw = pitch = 0, in the part frame: looking down, image x along part x
NOMINAL_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def part_frame(layout: CellLayout = DEFAULT_LAYOUT) -> np.ndarray:
    """The part frame in the robot base frame (4x4)."""
    t = np.eye(4)
    t[:3, :3] = _rz(layout.part_yaw_rad)
    t[:3, 3] = layout.part_centre_base_m
    return t


def camera_in_part(yaw_deg: float, pitch_deg: float, standoff_m: float) -> np.ndarray:
    """The camera frame (4x4) in the part frame for a viewpoint."""
    r = _rx(np.radians(yaw_deg)) @ _ry(np.radians(pitch_deg))
    t = np.eye(4)
    t[:3, :3] = r @ NOMINAL_CAMERA
    t[:3, 3] = r @ np.array([0.0, 0.0, standoff_m])
    return t


def capture_pose(
    yaw_deg: float,
    pitch_deg: float,
    standoff_mm: float | None = None,
    layout: CellLayout = DEFAULT_LAYOUT,
) -> Pose:
    """The TCP pose in the base frame that views the part's centre from (yaw, pitch, standoff).
    ``standoff_mm`` defaults to the layout's working distance."""
    standoff_m = layout.standoff_m if standoff_mm is None else standoff_mm / 1000.0
    return matrix_to_pose(part_frame(layout) @ camera_in_part(yaw_deg, pitch_deg, standoff_m))


def viewing_angle_deg(yaw_deg: float, pitch_deg: float) -> float:
    """Angle between the optical axis and the part's normal."""
    z = (_rx(np.radians(yaw_deg)) @ _ry(np.radians(pitch_deg)))[:, 2]
    return float(np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0))))
