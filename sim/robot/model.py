"""The cell in MuJoCo: a UR5e built from the DH table, the camera tool, the table, fixture and part.

Each DH link is a body whose frame is DH frame i-1 turned by its joint; the next body sits at
``Tz(d) Tx(a) Rx(alpha)``, so MuJoCo's forward kinematics is the DH chain exactly (a test checks
it against :mod:`cell.geometry.kinematics`). Links are capsules placed like the real arm's housings
(the shoulder and elbow offsets along the joint axes that the DH table folds into ``d4``), enough
for kinematics and collision; masses are the public link masses so dynamics is there when a test
asks for it. The camera-and-projector tool is a box on the flange with a site ``tcp`` at the
camera's optical centre. The table top is z = 0: any link below it collides.

Everything about the cell comes from a :class:`~cell.geometry.layout.CellLayout`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cell.geometry.kinematics import ALPHA, JOINT_LIMITS_RAD, LINK_MASS_KG, A, D
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout

if TYPE_CHECKING:
    import mujoco

JOINT_NAMES = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)
LINK_NAMES = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")

# Capsules per link in that link's body frame (DH frame i-1 turned by joint i), metres:
# (from_xyz, to_xyz, radius). The UR5e's upper arm runs 0.138 m out along the shoulder-lift
# axis and the forearm comes back 0.131 m; the DH table nets these into d4 = 0.1333.
_CAPSULES: dict[str, tuple[tuple[tuple[float, ...], tuple[float, ...], float], ...]] = {
    "shoulder": (((0.0, 0.0, 0.07), (0.0, 0.0, 0.16), 0.06),),
    "upper_arm": (
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.18), 0.06),
        ((-0.06, 0.0, 0.138), (-0.37, 0.0, 0.138), 0.054),
        ((-0.425, 0.0, 0.03), (-0.425, 0.0, 0.16), 0.05),
    ),
    "forearm": (((-0.05, 0.0, 0.007), (-0.35, 0.0, 0.007), 0.04),),
    "wrist_1": (((0.0, 0.0, 0.06), (0.0, 0.0, 0.16), 0.038),),
    "wrist_2": (((0.0, 0.0, 0.0), (0.0, 0.0, 0.07), 0.038),),
    "wrist_3": (((0.0, 0.0, 0.0), (0.0, 0.0, 0.06), 0.038),),
}
BASE_RADIUS_M = 0.075
BASE_HEIGHT_M = 0.09

ROBOT_GROUP = 0
ENV_NAMES = ("table", "fixture", "part")


def _v(xs: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(x):.6g}" for x in xs)


def _quat_rx(alpha: float) -> str:
    return _v((np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0))


def mjcf(layout: CellLayout = DEFAULT_LAYOUT) -> str:
    """The MJCF text of the cell."""
    px, py, pz = layout.part_centre_base_m
    sx, sy, thick = layout.part_size_m
    fx, fy = layout.fixture_size_m
    fixture_h = max(pz - thick, 1e-3)
    tx, ty, tlen = layout.tool_size_m
    yaw = layout.part_yaw_rad
    quat_yaw = _v((np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
    lines = [
        '<mujoco model="ur5e_inspection_cell">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.002" gravity="0 0 -9.81"/>',
        "  <default>",
        '    <geom contype="1" conaffinity="1" margin="0" rgba="0.6 0.65 0.7 1"/>',
        '    <joint damping="1" armature="0.1"/>',
        "  </default>",
        "  <worldbody>",
        f'    <geom name="table" type="box" size="{_v(layout.table_half_size_m)} 0.02"'
        ' pos="0 0 -0.02" rgba="0.45 0.4 0.35 1"/>',
        f'    <body name="part_frame" pos="{_v((px, py, pz))}" quat="{quat_yaw}">',
        f'      <geom name="fixture" type="box" size="{_v((fx / 2, fy / 2, fixture_h / 2))}"'
        f' pos="0 0 {-thick - fixture_h / 2:.6g}" rgba="0.3 0.3 0.3 1"/>',
        f'      <geom name="part" type="box" size="{_v((sx / 2, sy / 2, thick / 2))}"'
        f' pos="0 0 {-thick / 2:.6g}" rgba="0.8 0.8 0.85 1"/>',
        '      <site name="part_centre" pos="0 0 0" size="0.005"/>',
        "    </body>",
        '    <body name="base">',
        f'      <geom name="base" type="cylinder" size="{BASE_RADIUS_M} {BASE_HEIGHT_M / 2}"'
        f' pos="0 0 {BASE_HEIGHT_M / 2}" mass="4.0"/>',
    ]
    indent = "      "
    for i, link in enumerate(LINK_NAMES):
        if i == 0:
            pos, quat = "0 0 0", "1 0 0 0"
        else:
            pos, quat = _v((A[i - 1], 0.0, D[i - 1])), _quat_rx(ALPHA[i - 1])
        lo, hi = JOINT_LIMITS_RAD[i]
        lines.append(f'{indent}<body name="{link}" pos="{pos}" quat="{quat}">')
        lines.append(
            f'{indent}  <joint name="{JOINT_NAMES[i]}" type="hinge" axis="0 0 1" range="{lo:.9g} {hi:.9g}"/>'
        )
        lines.append(
            f'{indent}  <inertial pos="0 0 0" mass="{LINK_MASS_KG[i]}" diaginertia="0.01 0.01 0.01"/>'
        )
        for k, (a, b, r) in enumerate(_CAPSULES[link]):
            lines.append(
                f'{indent}  <geom name="{link}_{k}" type="capsule" fromto="{_v(a)} {_v(b)}" size="{r}" mass="0"/>'
            )
        indent += "  "
    # flange: DH frame 6, in wrist_3's body frame
    lines += [
        f'{indent}<body name="flange" pos="{_v((A[5], 0.0, D[5]))}" quat="{_quat_rx(ALPHA[5])}">',
        f'{indent}  <inertial pos="{_v(layout.tool_cog_m)}" mass="{layout.tool_mass_kg}"'
        ' diaginertia="0.005 0.005 0.003"/>',
        f'{indent}  <geom name="tool" type="box" size="{_v((tx / 2, ty / 2, tlen / 2))}"'
        f' pos="0 0 {tlen / 2:.6g}" mass="0" rgba="0.15 0.15 0.2 1"/>',
        *(
            f'{indent}  <geom name="{name}" type="box" size="{_v(tuple(v / 2 for v in size))}"'
            f' pos="{_v(centre)}" mass="0" rgba="0.2 0.2 0.25 1"/>'
            for name, centre, size in layout.tool_extras
        ),
        f'{indent}  <site name="tcp" pos="0 0 {layout.tcp_offset_m:.6g}" size="0.005"/>',
        f"{indent}</body>",
    ]
    for _ in LINK_NAMES:
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    # the base is welded to the world, so MuJoCo's parent filter does not cover base-shoulder
    lines += [
        "    </body>",
        "  </worldbody>",
        '  <contact><exclude body1="base" body2="shoulder"/></contact>',
        "</mujoco>",
    ]
    return "\n".join(lines)


def load_model(layout: CellLayout = DEFAULT_LAYOUT) -> mujoco.MjModel:
    """Compile the cell (imports MuJoCo only here)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(mjcf(layout))
