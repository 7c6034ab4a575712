"""cell.protocols.plc_codec: the one packing of PlcInputs/PlcOutputs shared by driver and twin."""

from __future__ import annotations

import pytest

from cell.hal import PlcInputs, PlcOutputs, PlcResult
from cell.protocols.plc_codec import (
    decode_inputs,
    decode_outputs,
    encode_inputs,
    encode_outputs,
    valid_holding_value,
)
from cell.protocols.plc_map import Coil, DiscreteInput, HoldingRegister, InputRegister


def test_inputs_round_trip_with_the_serial_high_word_first() -> None:
    inputs = PlcInputs(True, False, True, True, False, True, 12, 0x0001_0002, 65535)
    bits, regs = encode_inputs(inputs)
    assert bits[DiscreteInput.RESET_REQUEST] and not bits[DiscreteInput.START_REQUEST]
    assert regs[InputRegister.PART_SERIAL_HI] == 1 and regs[InputRegister.PART_SERIAL_LO] == 2
    assert decode_inputs([*bits, False, False], regs) == inputs  # byte padding is ignored


def test_outputs_round_trip_wrap_and_saturate() -> None:
    out = PlcOutputs(
        result_nok=True,
        result_valid=True,
        packml_state=9,
        last_result=PlcResult.INCOMPLETE,
        parts_inspected=2**32 + 1,
        last_cycle_ms=70_000,
    )
    coils, regs = encode_outputs(out)
    assert coils[Coil.RESULT_NOK] and coils[Coil.RESULT_VALID] and not coils[Coil.RESULT_OK]
    assert regs[HoldingRegister.PARTS_INSPECTED_LO] == 1
    assert regs[HoldingRegister.LAST_CYCLE_MS] == 65535
    back = decode_outputs(coils, regs)
    assert back.parts_inspected == 1 and back.last_cycle_ms == 65535
    assert back.last_result is PlcResult.INCOMPLETE


def test_unknown_result_code_and_short_blocks_are_refused() -> None:
    coils, regs = encode_outputs(PlcOutputs())
    regs[HoldingRegister.LAST_RESULT] = 9
    with pytest.raises(ValueError, match="last_result"):
        decode_outputs(coils, regs)
    with pytest.raises(ValueError, match="expected"):
        decode_inputs([False] * 3, [0] * 4)
    assert not valid_holding_value(HoldingRegister.LAST_RESULT, 4)
    assert valid_holding_value(HoldingRegister.ALARM_CODE, 4)
    assert not valid_holding_value(HoldingRegister.ALARM_CODE, 70000)
