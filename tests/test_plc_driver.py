"""drivers.plc_modbus.ModbusPlc against the in-process PLC twin on a free loopback port."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable

import pytest

from cell.clock import AcceleratedClock, ManualClock
from cell.hal import (
    DeviceDisconnected,
    DeviceProtocolError,
    DeviceTimeout,
    Plc,
    PlcInputs,
    PlcOutputs,
    PlcResult,
)
from drivers.plc_modbus import ModbusPlc
from sim.plc import Line, LineConfig, PlcTwin


def make_twin(port: int = 0, parts: int = 3) -> PlcTwin:
    line = Line(LineConfig(index_s=0.5, result_timeout_s=30.0))
    line.feed_generated(parts, recipe_id=7)
    return PlcTwin(line, port=port, clock=AcceleratedClock(10.0), scan_s=0.05)


@pytest.fixture
async def twin() -> AsyncIterator[PlcTwin]:
    async with make_twin() as t:
        yield t


async def wait_for(plc: ModbusPlc, cond: Callable[[PlcInputs], bool]) -> PlcInputs:
    for _ in range(500):
        inputs = await plc.read_inputs()
        if cond(inputs):
            return inputs
        await asyncio.sleep(0.01)
    raise AssertionError(f"condition not reached; last inputs {inputs}")


def test_satisfies_the_plc_protocol_and_does_no_io_when_built() -> None:
    plc = ModbusPlc("127.0.0.1", 1)  # nothing listens there; construction must not care
    assert isinstance(plc, Plc)
    assert not plc.connected


async def test_calls_before_connect_and_after_close_raise_disconnected(twin: PlcTwin) -> None:
    plc = ModbusPlc("127.0.0.1", twin.port)
    with pytest.raises(DeviceDisconnected):
        await plc.read_inputs()
    await plc.connect()
    assert plc.connected
    await plc.close()
    await plc.close()
    assert not plc.connected
    with pytest.raises(DeviceDisconnected):
        await plc.write_outputs(PlcOutputs())


async def test_reads_inputs_and_writes_outputs_per_the_map(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port) as plc:
        inputs = await wait_for(plc, lambda i: i.part_present)
        assert (inputs.recipe_id, inputs.part_serial) == (7, 1)
        assert inputs.door_closed and inputs.estop_ok
        outputs = PlcOutputs(
            cell_ready=True,
            alarm_active=True,
            heartbeat=True,
            packml_state=6,
            last_result=PlcResult.NOK,
            parts_inspected=70_000,  # needs both words
            ok_count=2**32 + 5,  # wraps like a PLC counter
            nok_count=3,
            last_cycle_ms=99_999,  # saturates
            alarm_code=12,
        )
        await plc.write_outputs(outputs)
        expected = PlcOutputs(
            cell_ready=True,
            alarm_active=True,
            heartbeat=True,
            packml_state=6,
            last_result=PlcResult.NOK,
            parts_inspected=70_000,
            ok_count=5,
            nok_count=3,
            last_cycle_ms=65535,
            alarm_code=12,
        )
        assert twin.line.cell == expected
        assert await plc.read_outputs() == expected


async def test_a_handshake_by_hand_puts_the_part_in_the_ok_bin(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port) as plc:
        await wait_for(plc, lambda i: i.part_present)
        await plc.write_outputs(PlcOutputs(cell_ready=True, packml_state=6))
        start = await wait_for(plc, lambda i: i.start_request)
        result = PlcOutputs(
            cycle_busy=True, result_ok=True, last_result=PlcResult.OK, parts_inspected=1
        )
        await plc.write_outputs(result)
        await plc.write_outputs(PlcOutputs(**{**result.__dict__, "result_valid": True}))
        await wait_for(plc, lambda i: i.result_ack)
        await plc.write_outputs(PlcOutputs(parts_inspected=1, last_result=PlcResult.OK))
        await wait_for(plc, lambda i: not i.result_ack and not i.start_request)
        done = await twin.finish(parts=1, timeout_s=10.0)
    record = done["parts"][0]
    assert record["serial"] == start.part_serial
    assert (record["result"], record["bin"]) == ("OK", "ok")


async def test_back_off_window_then_reconnect_on_the_same_port() -> None:
    clock = ManualClock()
    async with make_twin() as first:
        port = first.port
    plc = ModbusPlc("127.0.0.1", port, clock=clock, backoff_initial_s=0.2, backoff_max_s=0.5)
    with pytest.raises(DeviceDisconnected):
        await plc.connect()
    assert plc.next_attempt_in_s == pytest.approx(0.2)
    clock.advance(0.2)
    with pytest.raises(DeviceDisconnected):
        await plc.read_inputs()  # a real attempt, refused
    assert plc.next_attempt_in_s == pytest.approx(0.4)
    clock.advance(0.4)
    with pytest.raises(DeviceDisconnected):
        await plc.read_inputs()
    assert plc.next_attempt_in_s == pytest.approx(0.5)  # capped
    async with make_twin(port=port) as again:
        with pytest.raises(DeviceDisconnected, match="next reconnect attempt"):
            await plc.read_inputs()  # inside the window: no attempt although it is back
        assert again.clients == 0
        clock.advance(0.5)
        inputs = await plc.read_inputs()
        assert inputs.estop_ok and plc.connected
        await plc.close()


async def test_stop_answering_times_out_and_the_link_comes_back(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port, timeout_s=0.2, retries=0) as plc:
        await plc.read_inputs()
        twin.set_fault("stop_answering")
        with pytest.raises(DeviceTimeout):
            await plc.read_inputs()
        assert not plc.connected
        with pytest.raises(DeviceDisconnected):
            await plc.read_inputs()  # inside the back-off window
        twin.clear_faults()
        await asyncio.sleep(plc.next_attempt_in_s)
        assert (await plc.read_inputs()).estop_ok


async def test_slow_answers_inside_the_timeout_still_work(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port, timeout_s=2.0, retries=0) as plc:
        twin.set_fault("slow", delay_s=0.05)
        assert (await plc.read_inputs()).estop_ok
        await plc.write_outputs(PlcOutputs(cell_ready=True))
        assert twin.line.cell.cell_ready


async def test_a_modbus_exception_is_a_protocol_error_and_keeps_the_link(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port) as plc:
        twin.set_fault("busy")
        with pytest.raises(DeviceProtocolError, match="exception 6"):
            await plc.read_inputs()
        assert plc.connected
        twin.clear_faults()
        assert (await plc.read_inputs()).door_closed


async def test_the_link_dropping_mid_request_raises_at_once(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port, timeout_s=30.0, retries=0) as plc:
        await plc.read_inputs()
        twin.set_fault("slow", delay_s=20.0)
        seen = twin.requests
        pending = asyncio.create_task(plc.read_inputs())
        for _ in range(500):
            if twin.requests > seen:
                break
            await asyncio.sleep(0.01)
        twin.set_fault("drop_connections", once=True)
        with pytest.raises(DeviceDisconnected):
            await asyncio.wait_for(pending, 10.0)  # far below the 30 s request timeout


async def test_dropped_connections_disconnect_until_cleared(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port, backoff_initial_s=0.05) as plc:
        await plc.read_inputs()
        twin.set_fault("drop_connections")
        with pytest.raises(DeviceDisconnected):
            for _ in range(100):  # the drop lands at the next scan
                await plc.read_inputs()
                await asyncio.sleep(0.01)
        twin.clear_faults()
        for _ in range(200):
            try:
                await plc.read_inputs()
                break
            except DeviceDisconnected:
                await asyncio.sleep(0.02)
        assert plc.connected


async def test_estop_and_door_are_seen_through_the_driver(twin: PlcTwin) -> None:
    async with ModbusPlc("127.0.0.1", twin.port) as plc:
        twin.estop()
        assert not (await plc.read_inputs()).estop_ok
        twin.estop_release()
        twin.reset()
        inputs = await plc.read_inputs()
        assert inputs.estop_ok and inputs.reset_request
        twin.door_open()
        assert not (await plc.read_inputs()).door_closed
