"""The Modbus register map: the contract with the line PLC, and its one source of truth.

Addresses are zero-based, unit id 1. docs/plc-register-map.md is the human-readable copy; a test
checks that the two agree. 32-bit values are two registers, high word first.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

UNIT_ID = 1


class DiscreteInput(IntEnum):
    """PLC to cell, single bits."""

    PART_PRESENT = 0
    START_REQUEST = 1
    DOOR_CLOSED = 2
    ESTOP_OK = 3  # 1 = safe
    RESULT_ACK = 4
    RESET_REQUEST = 5


class InputRegister(IntEnum):
    """PLC to cell, 16-bit words."""

    RECIPE_ID = 0
    PART_SERIAL_HI = 1
    PART_SERIAL_LO = 2
    PLC_HEARTBEAT = 3  # increments at least once a second


class Coil(IntEnum):
    """Cell to PLC, single bits."""

    CELL_READY = 0
    CYCLE_BUSY = 1
    RESULT_OK = 2
    RESULT_NOK = 3
    RESULT_VALID = 4
    ALARM_ACTIVE = 5
    CELL_HEARTBEAT = 6


class HoldingRegister(IntEnum):
    """Cell to PLC, 16-bit words."""

    PACKML_STATE = 0
    LAST_RESULT = 1  # 0 none, 1 OK, 2 NOK, 3 incomplete
    PARTS_INSPECTED_HI = 2
    PARTS_INSPECTED_LO = 3
    OK_COUNT_HI = 4
    OK_COUNT_LO = 5
    NOK_COUNT_HI = 6
    NOK_COUNT_LO = 7
    LAST_CYCLE_MS = 8
    ALARM_CODE = 9


@dataclass(frozen=True)
class Block:
    """A contiguous block of one table: where it starts and how many entries it has."""

    start: int
    count: int


DISCRETE_INPUTS = Block(0, len(DiscreteInput))
INPUT_REGISTERS = Block(0, len(InputRegister))
COILS = Block(0, len(Coil))
HOLDING_REGISTERS = Block(0, len(HoldingRegister))


def split_u32(value: int) -> tuple[int, int]:
    """A uint32 as (high word, low word). Values outside 0..2**32-1 wrap, as on a PLC counter."""
    value &= 0xFFFFFFFF
    return (value >> 16) & 0xFFFF, value & 0xFFFF


def join_u32(high: int, low: int) -> int:
    return ((high & 0xFFFF) << 16) | (low & 0xFFFF)


def clamp_u16(value: int) -> int:
    """Saturate to a 16-bit register (a cycle time over 65.535 s reads as 65535 ms)."""
    return max(0, min(0xFFFF, int(value)))
