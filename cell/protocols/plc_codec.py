"""Packing :class:`cell.hal.PlcInputs` / :class:`cell.hal.PlcOutputs` into the four Modbus blocks
of :mod:`cell.protocols.plc_map`, and back.

One codec for both ends of the wire: the Modbus driver (``drivers/plc_modbus.py``) and the PLC twin
(``sim/plc``) use these functions, so the two can never disagree on a bit. Nothing here does I/O
or knows pymodbus; every address comes from the map.
"""

from __future__ import annotations

from collections.abc import Sequence

from cell.hal import PlcInputs, PlcOutputs, PlcResult
from cell.protocols.plc_map import (
    COILS,
    DISCRETE_INPUTS,
    HOLDING_REGISTERS,
    INPUT_REGISTERS,
    Coil,
    DiscreteInput,
    HoldingRegister,
    InputRegister,
    clamp_u16,
    join_u32,
    split_u32,
)


def _check_len(what: str, values: Sequence[object], count: int) -> None:
    if len(values) < count:
        raise ValueError(f"{what}: expected {count} values, got {len(values)}")


def _check_bits(what: str, values: Sequence[object], count: int) -> None:
    _check_len(what, values, count)
    for i, v in enumerate(values[:count]):
        if v not in (0, 1):  # True, False, 0, 1
            raise ValueError(f"{what}: entry {i} holds {v!r}, not a bit")


def _check_words(what: str, values: Sequence[object], count: int) -> None:
    """A register block as the wire carries it: 16-bit unsigned words."""
    _check_len(what, values, count)
    for i, v in enumerate(values[:count]):
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFFFF:
            raise ValueError(f"{what}: register {i} holds {v!r}, not a 16-bit word")


def encode_inputs(inputs: PlcInputs) -> tuple[list[bool], list[int]]:
    """(discrete inputs, input registers) as the PLC serves them."""
    bits = [False] * DISCRETE_INPUTS.count
    bits[DiscreteInput.PART_PRESENT] = inputs.part_present
    bits[DiscreteInput.START_REQUEST] = inputs.start_request
    bits[DiscreteInput.DOOR_CLOSED] = inputs.door_closed
    bits[DiscreteInput.ESTOP_OK] = inputs.estop_ok
    bits[DiscreteInput.RESULT_ACK] = inputs.result_ack
    bits[DiscreteInput.RESET_REQUEST] = inputs.reset_request
    regs = [0] * INPUT_REGISTERS.count
    regs[InputRegister.RECIPE_ID] = clamp_u16(inputs.recipe_id)
    regs[InputRegister.PART_SERIAL_HI], regs[InputRegister.PART_SERIAL_LO] = split_u32(
        inputs.part_serial
    )
    regs[InputRegister.PLC_HEARTBEAT] = inputs.heartbeat & 0xFFFF
    return bits, regs


def decode_inputs(bits: Sequence[bool], registers: Sequence[int]) -> PlcInputs:
    """A :class:`PlcInputs` from the discrete-input and input-register blocks (extra entries,
    e.g. the padding of a bit read to a whole byte, are ignored). Raises ValueError naming the
    block and entry when a block is short or holds something no wire carries (a register
    outside 0..65535, a bit that is not 0 or 1)."""
    _check_bits("discrete inputs", bits, DISCRETE_INPUTS.count)
    _check_words("input registers", registers, INPUT_REGISTERS.count)
    return PlcInputs(
        part_present=bool(bits[DiscreteInput.PART_PRESENT]),
        start_request=bool(bits[DiscreteInput.START_REQUEST]),
        door_closed=bool(bits[DiscreteInput.DOOR_CLOSED]),
        estop_ok=bool(bits[DiscreteInput.ESTOP_OK]),
        result_ack=bool(bits[DiscreteInput.RESULT_ACK]),
        reset_request=bool(bits[DiscreteInput.RESET_REQUEST]),
        recipe_id=int(registers[InputRegister.RECIPE_ID]),
        part_serial=join_u32(
            registers[InputRegister.PART_SERIAL_HI], registers[InputRegister.PART_SERIAL_LO]
        ),
        heartbeat=int(registers[InputRegister.PLC_HEARTBEAT]),
    )


def encode_outputs(outputs: PlcOutputs) -> tuple[list[bool], list[int]]:
    """(coils, holding registers) as the cell writes them. Counters wrap as uint32 (high word
    first); the cycle time saturates at 65535 ms."""
    coils = [False] * COILS.count
    coils[Coil.CELL_READY] = outputs.cell_ready
    coils[Coil.CYCLE_BUSY] = outputs.cycle_busy
    coils[Coil.RESULT_OK] = outputs.result_ok
    coils[Coil.RESULT_NOK] = outputs.result_nok
    coils[Coil.RESULT_VALID] = outputs.result_valid
    coils[Coil.ALARM_ACTIVE] = outputs.alarm_active
    coils[Coil.CELL_HEARTBEAT] = outputs.heartbeat
    regs = [0] * HOLDING_REGISTERS.count
    regs[HoldingRegister.PACKML_STATE] = clamp_u16(outputs.packml_state)
    regs[HoldingRegister.LAST_RESULT] = int(outputs.last_result)
    regs[HoldingRegister.PARTS_INSPECTED_HI], regs[HoldingRegister.PARTS_INSPECTED_LO] = split_u32(
        outputs.parts_inspected
    )
    regs[HoldingRegister.OK_COUNT_HI], regs[HoldingRegister.OK_COUNT_LO] = split_u32(
        outputs.ok_count
    )
    regs[HoldingRegister.NOK_COUNT_HI], regs[HoldingRegister.NOK_COUNT_LO] = split_u32(
        outputs.nok_count
    )
    regs[HoldingRegister.LAST_CYCLE_MS] = clamp_u16(outputs.last_cycle_ms)
    regs[HoldingRegister.ALARM_CODE] = clamp_u16(outputs.alarm_code)
    return coils, regs


def decode_outputs(coils: Sequence[bool], registers: Sequence[int]) -> PlcOutputs:
    """A :class:`PlcOutputs` from the coil and holding-register blocks.

    Raises ValueError when the last-result register holds a code outside :class:`PlcResult`,
    and as :func:`decode_inputs` does for a short block or a value no wire carries.
    """
    _check_bits("coils", coils, COILS.count)
    _check_words("holding registers", registers, HOLDING_REGISTERS.count)
    code = int(registers[HoldingRegister.LAST_RESULT])
    if code not in PlcResult._value2member_map_:
        raise ValueError(f"last_result register holds {code}, not a PlcResult code")
    return PlcOutputs(
        cell_ready=bool(coils[Coil.CELL_READY]),
        cycle_busy=bool(coils[Coil.CYCLE_BUSY]),
        result_ok=bool(coils[Coil.RESULT_OK]),
        result_nok=bool(coils[Coil.RESULT_NOK]),
        result_valid=bool(coils[Coil.RESULT_VALID]),
        alarm_active=bool(coils[Coil.ALARM_ACTIVE]),
        heartbeat=bool(coils[Coil.CELL_HEARTBEAT]),
        packml_state=int(registers[HoldingRegister.PACKML_STATE]),
        last_result=PlcResult(code),
        parts_inspected=join_u32(
            registers[HoldingRegister.PARTS_INSPECTED_HI],
            registers[HoldingRegister.PARTS_INSPECTED_LO],
        ),
        ok_count=join_u32(
            registers[HoldingRegister.OK_COUNT_HI], registers[HoldingRegister.OK_COUNT_LO]
        ),
        nok_count=join_u32(
            registers[HoldingRegister.NOK_COUNT_HI], registers[HoldingRegister.NOK_COUNT_LO]
        ),
        last_cycle_ms=int(registers[HoldingRegister.LAST_CYCLE_MS]),
        alarm_code=int(registers[HoldingRegister.ALARM_CODE]),
    )


def valid_holding_value(address: int, value: int) -> bool:
    """Whether a PLC would take ``value`` into holding register ``address`` (16-bit range, and a
    known result code for LAST_RESULT). The twin answers ILLEGAL_VALUE otherwise."""
    if not 0 <= value <= 0xFFFF:
        return False
    if address == HoldingRegister.LAST_RESULT:
        return value in PlcResult._value2member_map_
    return True
