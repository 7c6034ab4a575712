"""Fuzzing the PLC codec (cell.protocols.plc_codec over plc_map): what the cell and the PLC encode
decodes to the same values (wrapped and saturated as documented); arbitrary blocks decode to
values a wire can carry or are refused with a ValueError naming the block; a holding block the
twin would accept always decodes (the twin stores a write, then decodes it: a refusal after the
store would be a partial write)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cell.hal import PlcInputs, PlcOutputs, PlcResult
from cell.protocols.plc_codec import (
    decode_inputs,
    decode_outputs,
    encode_inputs,
    encode_outputs,
    valid_holding_value,
)
from cell.protocols.plc_map import COILS, DISCRETE_INPUTS, HOLDING_REGISTERS, INPUT_REGISTERS

ANY_INT = st.integers(-(2**40), 2**40) | st.sampled_from([0, 0xFFFF, 0x10000, 2**32 - 1, 2**32, -1])
WORD = st.integers(0, 0xFFFF)
NEAR_WORD = st.one_of(
    WORD, WORD, st.integers(-3, 0x10003), st.booleans(), st.sampled_from([1.0, 2.5, None, "1"])
)
BIT = st.booleans()
NEAR_BIT = st.one_of(BIT, BIT, st.sampled_from([0, 1, 2, -1, 0.5, None, "1"]))

INPUTS = st.builds(
    PlcInputs,
    BIT, BIT, BIT, BIT, BIT, BIT,
    recipe_id=ANY_INT, part_serial=ANY_INT, heartbeat=ANY_INT,
)  # fmt: skip
OUTPUTS = st.builds(
    PlcOutputs,
    BIT, BIT, BIT, BIT, BIT, BIT, BIT,
    packml_state=ANY_INT,
    last_result=st.sampled_from(PlcResult),
    parts_inspected=ANY_INT,
    ok_count=ANY_INT,
    nok_count=ANY_INT,
    last_cycle_ms=ANY_INT,
    alarm_code=ANY_INT,
)  # fmt: skip


def u16(v: int) -> int:
    return max(0, min(0xFFFF, v))


@given(INPUTS)
def test_inputs_round_trip_as_a_plc_holds_them(inputs: PlcInputs) -> None:
    bits, regs = encode_inputs(inputs)
    assert all(0 <= r <= 0xFFFF for r in regs) and all(isinstance(b, bool) for b in bits)
    back = decode_inputs(bits, regs)
    assert back.recipe_id == u16(inputs.recipe_id)
    assert back.part_serial == inputs.part_serial & 0xFFFFFFFF
    assert back.heartbeat == inputs.heartbeat & 0xFFFF
    assert (back.part_present, back.estop_ok, back.reset_request) == (
        inputs.part_present,
        inputs.estop_ok,
        inputs.reset_request,
    )


@given(OUTPUTS)
def test_outputs_round_trip_as_a_plc_holds_them(outputs: PlcOutputs) -> None:
    coils, regs = encode_outputs(outputs)
    assert all(0 <= r <= 0xFFFF for r in regs)
    assert all(valid_holding_value(i, r) for i, r in enumerate(regs))
    back = decode_outputs(coils, regs)
    assert back.last_result is outputs.last_result
    assert back.packml_state == u16(outputs.packml_state)
    assert back.parts_inspected == outputs.parts_inspected & 0xFFFFFFFF
    assert back.last_cycle_ms == u16(outputs.last_cycle_ms)
    assert encode_outputs(back) == (coils, regs)


def blocks(entry: st.SearchStrategy[object], count: int) -> st.SearchStrategy[list[object]]:
    return st.lists(entry, min_size=max(0, count - 2), max_size=count + 9)


@given(blocks(NEAR_BIT, DISCRETE_INPUTS.count), blocks(NEAR_WORD, INPUT_REGISTERS.count))
def test_any_input_blocks_decode_to_wire_values_or_name_the_block(
    bits: list[object], regs: list[object]
) -> None:
    try:
        got = decode_inputs(bits, regs)  # type: ignore[arg-type]
    except ValueError as err:
        assert str(err).startswith(("discrete inputs: ", "input registers: ")), err
    else:
        assert 0 <= got.recipe_id <= 0xFFFF and 0 <= got.heartbeat <= 0xFFFF
        assert 0 <= got.part_serial <= 0xFFFFFFFF
        assert encode_inputs(got) == (
            [bool(b) for b in bits[: DISCRETE_INPUTS.count]],
            list(regs[: INPUT_REGISTERS.count]),
        )


@given(blocks(NEAR_BIT, COILS.count), blocks(NEAR_WORD, HOLDING_REGISTERS.count))
def test_any_output_blocks_decode_to_wire_values_or_name_the_block(
    coils: list[object], regs: list[object]
) -> None:
    try:
        got = decode_outputs(coils, regs)  # type: ignore[arg-type]
    except ValueError as err:
        assert str(err).startswith(("coils: ", "holding registers: ", "last_result")), err
    else:
        assert encode_outputs(got)[1] == list(regs[: HOLDING_REGISTERS.count])


@given(st.lists(WORD, min_size=HOLDING_REGISTERS.count, max_size=HOLDING_REGISTERS.count))
def test_a_holding_block_the_twin_accepts_always_decodes(regs: list[int]) -> None:
    accepted = all(valid_holding_value(i, v) for i, v in enumerate(regs))
    try:
        decode_outputs([False] * COILS.count, regs)
    except ValueError:
        assert not accepted, regs
    else:
        assert accepted, regs


# ------------------------------------------------------------- what the fuzzing found (plain)


@pytest.mark.parametrize(
    ("regs", "what"),
    [
        ([70_000, 0, 0, 0], "input registers: register 0 holds 70000"),  # was recipe id 70000
        ([1, -1, 0, 0], "input registers: register 1 holds -1"),
        ([1, 0, 0, 2.5], "input registers: register 3 holds 2.5"),  # was heartbeat 2
        ([1, 0, 0, None], "input registers: register 3 holds None"),  # was int()'s TypeError
    ],
)
def test_found_registers_no_wire_carries_are_refused(regs: list[object], what: str) -> None:
    with pytest.raises(ValueError, match=what):
        decode_inputs([False] * DISCRETE_INPUTS.count, regs)  # type: ignore[arg-type]


def test_found_bits_no_wire_carries_are_refused() -> None:
    with pytest.raises(ValueError, match="coils: entry 2 holds 2"):
        decode_outputs([0, 1, 2, 0, 0, 0, 0], [0] * HOLDING_REGISTERS.count)
