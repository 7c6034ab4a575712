"""The RTDE field table: every variable name a client may ask for and its exact wire type.

ur-rtde decodes output packages with its own table, so the type names here must match Universal
Robots' RTDE guide exactly (``runtime_state`` is UINT32, ``robot_mode`` INT32, ...). A name that is
not here is answered ``NOT_FOUND`` (outputs) or ``NOT_FOUND`` (inputs), as a controller does.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

# type name -> struct format (big-endian network order is applied by the packer)
FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

_V6D = [
    "target_q",
    "target_qd",
    "target_qdd",
    "target_current",
    "target_moment",
    "actual_q",
    "actual_qd",
    "actual_current",
    "joint_control_output",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "target_TCP_pose",
    "target_TCP_speed",
    "joint_temperatures",
    "actual_joint_voltage",
    "payload_inertia",
    "ft_raw_wrench",
    "actual_current_window",
    "actual_current_as_torque",
]
_DOUBLE = [
    "timestamp",
    "actual_execution_time",
    "speed_scaling",
    "target_speed_fraction",
    "actual_momentum",
    "actual_main_voltage",
    "actual_robot_voltage",
    "actual_robot_current",
    "standard_analog_input0",
    "standard_analog_input1",
    "standard_analog_output0",
    "standard_analog_output1",
    "io_current",
    "euromap67_24V_voltage",
    "euromap67_24V_current",
    "tool_analog_input0",
    "tool_analog_input1",
    "tool_output_current",
    "tool_temperature",
    "tcp_force_scalar",
    "payload",
    "joint_position_deviation_ratio",
    "collision_detection_ratio",
]

OUTPUT_TYPES: dict[str, str] = {
    **dict.fromkeys(_V6D, "VECTOR6D"),
    **dict.fromkeys(_DOUBLE, "DOUBLE"),
    "actual_digital_input_bits": "UINT64",
    "actual_digital_output_bits": "UINT64",
    "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32",
    "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D",
    "elbow_position": "VECTOR3D",
    "elbow_velocity": "VECTOR3D",
    "payload_cog": "VECTOR3D",
    "runtime_state": "UINT32",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32",
    "euromap67_input_bits": "UINT32",
    "euromap67_output_bits": "UINT32",
    "tool_mode": "UINT32",
    "tool_analog_input_types": "UINT32",
    "tool_output_voltage": "INT32",
    "tool_output_mode": "UINT8",
    "tool_digital_output0_mode": "UINT8",
    "tool_digital_output1_mode": "UINT8",
    "script_control_line": "UINT32",
    "time_scale_source": "INT32",
    "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
}
INPUT_TYPES: dict[str, str] = {
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": "VECTOR6D",
}
for _i in range(48):
    OUTPUT_TYPES[f"output_int_register_{_i}"] = "INT32"
    OUTPUT_TYPES[f"output_double_register_{_i}"] = "DOUBLE"
    OUTPUT_TYPES[f"input_int_register_{_i}"] = "INT32"
    OUTPUT_TYPES[f"input_double_register_{_i}"] = "DOUBLE"
    INPUT_TYPES[f"input_int_register_{_i}"] = "INT32"
    INPUT_TYPES[f"input_double_register_{_i}"] = "DOUBLE"
for _i in range(64, 128):
    OUTPUT_TYPES[f"output_bit_register_{_i}"] = "BOOL"
    OUTPUT_TYPES[f"input_bit_register_{_i}"] = "BOOL"
    INPUT_TYPES[f"input_bit_register_{_i}"] = "BOOL"


def recipe_format(types: Sequence[str]) -> struct.Struct:
    """The struct that packs one data package's values (after the recipe id byte)."""
    return struct.Struct(">" + "".join(FORMATS[t] for t in types))


def flatten(values: Sequence[Any], types: Sequence[str]) -> list[Any]:
    """Spread vector values into the flat list a :class:`struct.Struct` packs."""
    flat: list[Any] = []
    for v, t in zip(values, types, strict=True):
        if t.startswith("VECTOR"):
            flat.extend(v)
        else:
            flat.append(v)
    return flat


def unpack_lenient(data: bytes, names: Sequence[str], types: Sequence[str]) -> dict[str, Any]:
    """Decode an input package field by field, keeping the fields that are complete.

    ur-rtde sometimes sends fewer values than its recipe names (for example a command with no
    arguments on a recipe with doubles), so a short package is accepted, not refused.
    """
    out: dict[str, Any] = {}
    offset = 0
    for name, t in zip(names, types, strict=True):
        fmt = struct.Struct(">" + FORMATS[t])
        if offset + fmt.size > len(data):
            break
        vals = fmt.unpack_from(data, offset)
        offset += fmt.size
        out[name] = tuple(vals) if t.startswith("VECTOR") else vals[0]
    return out
