"""The PLC twin as its own process (`cell twin plc`) and the real drivers over real TCP."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymodbus.client import AsyncModbusTcpClient
from twins import (
    TwinProcess,
    start_twin,
    twin_factory_fixture,  # noqa: F401  (provides the twin_factory fixture)
)

from cell.hal import (
    DeviceDisconnected,
    DeviceError,
    DeviceTimeout,
    PlcInputs,
    PlcOutputs,
    PlcResult,
)
from cell.protocols.plc_map import (
    COILS,
    DISCRETE_INPUTS,
    HOLDING_REGISTERS,
    INPUT_REGISTERS,
    UNIT_ID,
    Coil,
    DiscreteInput,
    HoldingRegister,
    InputRegister,
)
from drivers.plc_modbus import ModbusPlc
from sim.control import request

FAST = ("--index-s", "0.3", "--scan-s", "0.02")
READY = PlcOutputs(cell_ready=True, packml_state=6)


async def control(twin: TwinProcess, cmd: str, timeout_s: float = 5.0, **args: Any) -> Any:
    answer = await request(twin.control, cmd, timeout_s=timeout_s, **args)
    assert answer["ok"], answer
    return answer


async def wait_inputs(plc: ModbusPlc, cond: Callable[[PlcInputs], bool]) -> PlcInputs:
    inputs = None
    for _ in range(400):
        try:
            inputs = await plc.read_inputs()
        except DeviceError:
            inputs = None
        if inputs is not None and cond(inputs):
            return inputs
        await asyncio.sleep(0.025)
    raise AssertionError(f"condition not reached; last inputs {inputs}")


async def cycle(plc: ModbusPlc, result: PlcOutputs) -> int:
    """One handshake by hand; returns the serial inspected."""
    await plc.write_outputs(READY)
    start = await wait_inputs(plc, lambda i: i.part_present and i.start_request)
    await plc.write_outputs(result)
    await plc.write_outputs(replace(result, result_valid=True))
    await wait_inputs(plc, lambda i: i.result_ack)
    await plc.write_outputs(PlcOutputs(last_result=result.last_result))
    await wait_inputs(plc, lambda i: not i.result_ack and not i.start_request)
    return start.part_serial


async def test_cell_twin_plc_answers_a_third_party_modbus_client(twin_factory) -> None:
    twin = twin_factory("plc", "--port", "0", "--parts", "1", "--recipe-id", "9", *FAST)
    assert twin.info["twin"] == "plc"
    host, port = twin.host_port()
    assert host == "127.0.0.1" and port > 0
    client = AsyncModbusTcpClient(host, port=port, reconnect_delay=0, timeout=2, retries=0)
    try:
        assert await client.connect()
        for _ in range(200):
            di = await client.read_discrete_inputs(
                DISCRETE_INPUTS.start, count=DISCRETE_INPUTS.count, device_id=UNIT_ID
            )
            if di.bits[DiscreteInput.PART_PRESENT]:
                break
            await asyncio.sleep(0.02)
        assert di.bits[DiscreteInput.DOOR_CLOSED] and di.bits[DiscreteInput.ESTOP_OK]
        ir = await client.read_input_registers(
            INPUT_REGISTERS.start, count=INPUT_REGISTERS.count, device_id=UNIT_ID
        )
        assert ir.registers[InputRegister.RECIPE_ID] == 9
        assert ir.registers[InputRegister.PART_SERIAL_LO] == 1
        wrote = await client.write_coil(Coil.CELL_READY, True, device_id=UNIT_ID)
        assert not wrote.isError()
        wrote = await client.write_registers(HoldingRegister.OK_COUNT_HI, [1, 2], device_id=UNIT_ID)
        assert not wrote.isError()
        co = await client.read_coils(COILS.start, count=COILS.count, device_id=UNIT_ID)
        assert co.bits[Coil.CELL_READY] and not co.bits[Coil.RESULT_VALID]
        hr = await client.read_holding_registers(
            HOLDING_REGISTERS.start, count=HOLDING_REGISTERS.count, device_id=UNIT_ID
        )
        assert hr.registers[HoldingRegister.OK_COUNT_HI : HoldingRegister.OK_COUNT_LO + 1] == [1, 2]
        bad = await client.write_register(HoldingRegister.LAST_RESULT, 9, device_id=UNIT_ID)
        assert bad.isError() and bad.exception_code == 3  # illegal data value
        beyond = await client.read_input_registers(0, count=10, device_id=UNIT_ID)
        assert beyond.isError() and beyond.exception_code == 2  # illegal data address
        status = (await control(twin, "status"))["status"]
        assert status["cell"]["cell_ready"] and status["cell"]["ok_count"] == 65538
        for _ in range(200):  # the line answers cell_ready with start_request at a later scan
            di = await client.read_discrete_inputs(
                DISCRETE_INPUTS.start, count=DISCRETE_INPUTS.count, device_id=UNIT_ID
            )
            if di.bits[DiscreteInput.START_REQUEST]:
                break
            await asyncio.sleep(0.02)
        assert di.bits[DiscreteInput.START_REQUEST]
    finally:
        client.close()
    assert twin.stop() == 0


async def test_handshakes_by_hand_follow_the_ground_truth(twin_factory, tmp_path: Path) -> None:
    manifest = tmp_path / "parts.json"
    manifest.write_text(
        json.dumps(
            [
                {"serial": 101, "recipe_id": 2, "truth": {"defect": None}},
                {"serial": 102, "recipe_id": 2, "truth": {"defect": "crater"}},
            ]
        )
    )
    twin = twin_factory("plc", "--port", "0", "--manifest", str(manifest), *FAST)
    host, port = twin.host_port()
    async with ModbusPlc(host, port) as plc:
        ok = PlcOutputs(result_ok=True, last_result=PlcResult.OK, parts_inspected=1)
        nok = PlcOutputs(result_nok=True, last_result=PlcResult.NOK, parts_inspected=2)
        assert await cycle(plc, ok) == 101
        assert await cycle(plc, nok) == 102
    done = await control(twin, "finish", timeout_s=30.0, within_s=20.0)
    parts = {p["serial"]: p for p in done["parts"]}
    assert (parts[101]["result"], parts[101]["bin"]) == ("OK", "ok")
    assert (parts[102]["result"], parts[102]["bin"]) == ("NOK", "reject")
    assert parts[102]["truth"] == {"defect": "crater"}
    assert done["counters"]["through"] == 2


async def test_server_killed_mid_cycle_then_back_on_the_same_port(tmp_path: Path) -> None:
    twin = start_twin("plc", "--port", "0", *FAST, log_dir=tmp_path)
    host, port = twin.host_port()
    again: TwinProcess | None = None
    plc = ModbusPlc(host, port, timeout_s=1.0, backoff_initial_s=0.1, backoff_max_s=0.5)
    try:
        await plc.connect()
        await plc.write_outputs(READY)
        await wait_inputs(plc, lambda i: i.start_request)  # mid-cycle: the part is requested
        twin.kill()
        with pytest.raises(DeviceDisconnected):
            for _ in range(50):
                await plc.read_inputs()
                await asyncio.sleep(0.02)
        assert not plc.connected
        again = start_twin("plc", "--port", str(port), *FAST, log_dir=tmp_path)
        assert again.host_port() == (host, port)
        back = await wait_inputs(plc, lambda i: i.part_present)
        assert plc.connected and back.estop_ok
        await plc.write_outputs(READY)  # the new PLC takes writes on the new link
        await wait_inputs(plc, lambda i: i.start_request)
    finally:
        await plc.close()
        twin.stop()
        if again is not None:
            assert again.stop() == 0


async def test_wire_faults_through_the_driver(twin_factory) -> None:
    twin = twin_factory("plc", "--port", "0", *FAST)
    host, port = twin.host_port()
    async with ModbusPlc(host, port, timeout_s=0.5, retries=0, backoff_initial_s=0.05) as plc:
        await plc.read_inputs()
        await control(twin, "fault", name="stop_answering")
        with pytest.raises(DeviceTimeout):
            await plc.read_inputs()
        await control(twin, "clear_faults")
        assert (await wait_inputs(plc, lambda i: i.estop_ok)).door_closed

        await control(twin, "fault", name="slow", delay_s=0.1)
        assert (await plc.read_inputs()).estop_ok  # slow but inside the timeout
        await control(twin, "fault", name="slow", delay_s=1.5)
        with pytest.raises(DeviceTimeout):
            await plc.read_inputs()
        await control(twin, "clear_faults")
        await wait_inputs(plc, lambda i: i.estop_ok)

        await control(twin, "fault", name="drop_connections")
        with pytest.raises(DeviceDisconnected):
            for _ in range(100):
                await plc.read_inputs()
                await asyncio.sleep(0.02)
        await control(twin, "clear_faults")
        await wait_inputs(plc, lambda i: i.estop_ok)
        assert plc.connected
        bad = await request(twin.control, "fault", name="melt")
        assert not bad["ok"] and "unknown fault" in bad["error"]


async def test_estop_and_door_interlocks_through_the_driver(twin_factory) -> None:
    twin = twin_factory("plc", "--port", "0", *FAST)
    host, port = twin.host_port()
    async with ModbusPlc(host, port) as plc:
        await plc.write_outputs(READY)
        await wait_inputs(plc, lambda i: i.start_request)
        await control(twin, "estop")
        stopped = await plc.read_inputs()
        assert not stopped.estop_ok and not stopped.start_request
        await control(twin, "estop_release")
        released = await plc.read_inputs()
        assert released.estop_ok and not released.start_request  # halted until the reset
        assert (await control(twin, "status"))["status"]["halted"]
        await control(twin, "reset")
        await wait_inputs(plc, lambda i: i.reset_request)
        await wait_inputs(plc, lambda i: not i.reset_request)  # a pulse
        # The aborted part leaves for reject; the next one is requested again.
        await wait_inputs(plc, lambda i: i.start_request and i.part_serial == 2)

        await control(twin, "door_open")
        opened = await plc.read_inputs()
        assert not opened.door_closed
        log = await control(twin, "log")
        assert log["parts"][0]["reason"] == "estop" and log["parts"][0]["bin"] == "reject"
        await control(twin, "door_close")
        assert (await plc.read_inputs()).door_closed


async def test_never_ack_leaves_the_result_unacknowledged_and_rejects(twin_factory) -> None:
    twin = twin_factory("plc", "--port", "0", "--parts", "1", "--result-timeout-s", "1.0", *FAST)
    host, port = twin.host_port()
    async with ModbusPlc(host, port) as plc:
        await control(twin, "fault", name="never_ack")
        await plc.write_outputs(READY)
        await wait_inputs(plc, lambda i: i.start_request)
        ok = PlcOutputs(result_ok=True, result_valid=True, last_result=PlcResult.OK)
        await plc.write_outputs(ok)
        dropped = await wait_inputs(plc, lambda i: not i.start_request)
        assert not dropped.result_ack
    done = await control(twin, "finish", timeout_s=30.0, within_s=20.0)
    (part,) = done["parts"]
    assert part["result"] == "OK" and part["bin"] == "reject"
    assert part["reason"] == "timeout (never acknowledged)"
