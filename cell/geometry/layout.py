"""The cell layout: where the part sits, what the tool looks like, where its TCP is.

This is the ONE place these numbers live. The MuJoCo model (:mod:`sim.robot.model`), the viewpoint
formula (:mod:`cell.geometry.viewpoints`), the planner and the recipe engine all read them from a
:class:`CellLayout`. Pure data: no MuJoCo import, so planners can use it cheaply.

Frames (see docs/robot-twin.md):
- Base frame: the UR controller's base frame (z up; the table top is the plane z = 0).
- Part frame: origin at the centre of the part's inspected (top) face, z along its outward
  normal, x and y along the part's edges; it is the base frame turned by ``part_yaw_rad`` about z
  and moved to ``part_centre_base_m``.
- Tool frame (TCP): the camera's optical centre, z along the optical axis (out of the lens), x to
  the image's right, y down the image. It is the flange frame moved ``tcp_offset_m`` along the
  flange's z; no rotation, so the TCP offset is ``(0, 0, tcp_offset_m, 0, 0, 0)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cell.hal import Pose


@dataclass(frozen=True)
class CellLayout:
    """Geometry of the inspection cell around a UR5e. Lengths in metres, angles in radians."""

    # the part and its fixture
    part_centre_base_m: tuple[float, float, float] = (0.0, -0.45, 0.06)
    part_yaw_rad: float = 0.0
    part_size_m: tuple[float, float, float] = (0.12, 0.12, 0.01)  # x, y, thickness
    fixture_size_m: tuple[float, float] = (0.16, 0.16)  # x, y; height fills table to part
    # the table: top at z = 0 of the base frame, centred under the base
    table_half_size_m: tuple[float, float] = (0.9, 0.9)
    # the camera-and-projector tool on the flange: a box along the flange's z axis
    tool_size_m: tuple[float, float, float] = (
        0.10,
        0.07,
        0.15,
    )  # x, y, length along z (ends at the TCP)
    tool_mass_kg: float = 1.2
    tool_cog_m: tuple[float, float, float] = (0.0, 0.0, 0.07)
    tcp_offset_m: float = 0.15  # flange to the camera's optical centre, along flange z
    # the camera's working distance: optical centre to the part's centre
    standoff_m: float = 0.30
    # more boxes the tool carries (a light source's housing): (name, centre in the flange
    # frame [m], full size [m]); the collision model adds them to the tool (cell.lighting)
    tool_extras: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = ()

    @property
    def tcp_offset(self) -> Pose:
        """The TCP offset as the controller takes it (``setTcp``)."""
        return (0.0, 0.0, self.tcp_offset_m, 0.0, 0.0, 0.0)

    @property
    def part_top_z_m(self) -> float:
        return self.part_centre_base_m[2]


DEFAULT_LAYOUT = CellLayout()


HOME_Q: tuple[float, ...] = (-math.pi / 2, -1.9, -1.6, -1.2, math.pi / 2, 0.0)
"""The arm's home configuration [rad]: where it waits while the line exchanges the part and
where every cycle starts (the robot twin powers up here)."""
