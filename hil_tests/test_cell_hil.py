"""The whole controller against the PLC and screen twins as separate processes, through the real
pymodbus and pyserial drivers (the backbone-cell config: the same wiring as ``cell demo``)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from cell import compose, config
from cell.compose import Cell, TwinProcess
from cell.packml import Command, State
from cell.protocols.jsonlines import request
from cell.status import AlarmCode, Verdict

ROOT = Path(__file__).resolve().parents[1]


def slow_recipes(tmp_path: Path, settle_s: float) -> Path:
    """A copy of the plate recipe whose capture settles long enough to act mid-cycle."""
    d = tmp_path / "recipes"
    d.mkdir()
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    text = text.replace("standoff_mm: 300}", f"standoff_mm: 300, settle_s: {settle_s}}}")
    (d / "plate.yaml").write_text(text)
    return d


def sim_config(recipes: Path) -> config.CellConfig:
    cfg = config.load("backbone-cell")
    return config.CellConfig(cfg.source, cfg.cell, cfg.devices, recipes)


@contextlib.asynccontextmanager
async def running_cell(
    cfg: config.CellConfig, parts: int
) -> AsyncIterator[tuple[Cell, asyncio.Task[None]]]:
    cell = await compose.build_cell(
        cfg, twin_args={"plc": ("--parts", str(parts), "--index-s", "0.5")}, auto_start=True
    )
    task = asyncio.create_task(cell.controller.run(), name="controller")
    cell.controller.request(Command.RESET, "test")
    try:
        yield cell, task
    finally:
        cell.controller.shutdown()
        await asyncio.gather(task, return_exceptions=True)
        await cell.close()


async def wait_for(predicate: Callable[[], object], timeout_s: float, what: str) -> None:
    async def poll() -> None:
        while not predicate():  # noqa: ASYNC110 - polling another process's effect
            await asyncio.sleep(0.05)

    try:
        await asyncio.wait_for(poll(), timeout_s)
    except TimeoutError:
        pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


async def plc_parts(cell: Cell) -> list[dict]:
    answer = await request(str(cell.twins["plc"].info["control"]), "log")
    return [p for p in answer["parts"] if p.get("bin")]


async def test_full_handshake_over_modbus_and_serial(tmp_path):
    async with running_cell(sim_config(ROOT / "recipes"), parts=2) as (cell, _):
        done: list[dict] = []

        async def two_through() -> bool:
            nonlocal done
            done = await plc_parts(cell)
            return len(done) >= 2

        for _ in range(400):
            if await two_through():
                break
            await asyncio.sleep(0.05)
        assert len(done) == 2, done
        assert [p["bin"] for p in done] == ["reject", "reject"]
        history = cell.status.history
        assert [r.verdict for r in history] == [Verdict.INCOMPLETE, Verdict.INCOMPLETE]
        assert all("no camera and robot" in r.reason for r in history)
        display = await request(str(cell.twins["screen"].info["control"]), "display")
        assert display["ok"]


async def test_modbus_server_killed_mid_cycle(tmp_path):
    cfg = sim_config(slow_recipes(tmp_path, settle_s=3.0))
    async with running_cell(cfg, parts=3) as (cell, _):
        await wait_for(lambda: cell.status.snapshot().cycle_phase == "inspecting", 30, "a cycle")
        old = cell.twins["plc"]
        port = str(old.info["address"]).rsplit(":", 1)[1]
        old.process.kill()
        await old.process.wait()
        await wait_for(lambda: cell.status.has_alarm(AlarmCode.PLC_LINK_LOST), 10, "the alarm")
        await wait_for(lambda: cell.controller.packml.state is State.ABORTED, 10, "abort")
        assert all(r.verdict is not Verdict.OK for r in cell.status.history)
        assert not cell.controller.outputs().result_ok

        # The server comes back on the same port: the driver reconnects by itself, but the
        # cell stays aborted with its alarm until an operator clears it.
        new = await TwinProcess.start("plc", ("--port", port, "--parts", "1", "--index-s", "0.5"))
        cell.twins["plc"] = new
        await wait_for(lambda: cell.status.snapshot().links.get("plc") is True, 20, "reconnect")
        assert cell.controller.packml.state is State.ABORTED
        assert cell.status.has_alarm(AlarmCode.PLC_LINK_LOST)
        control = str(new.info["control"])
        await request(control, "reset")  # Clear
        await wait_for(lambda: cell.controller.packml.state is State.STOPPED, 10, "cleared")
        await asyncio.sleep(1.0)  # the twin's reset pulse lasts 0.5 s: let it fall first
        await request(control, "reset")  # Reset; auto start follows
        await wait_for(
            lambda: cell.controller.packml.state is State.EXECUTE,
            10,
            f"running (status {cell.status.snapshot().to_dict()})",
        )
        assert not cell.status.has_alarm(AlarmCode.PLC_LINK_LOST)


async def test_estop_and_door_interlocks(tmp_path):
    cfg = sim_config(slow_recipes(tmp_path, settle_s=2.0))
    async with running_cell(cfg, parts=3) as (cell, _):
        control = str(cell.twins["plc"].info["control"])
        await wait_for(lambda: cell.status.snapshot().cycle_phase == "inspecting", 30, "a cycle")
        await request(control, "door_open")
        await wait_for(lambda: cell.controller.packml.state is State.HELD, 10, "held")
        assert cell.status.has_alarm(AlarmCode.DOOR_OPEN)
        assert cell.status.history[-1].verdict is Verdict.INCOMPLETE
        await request(control, "door_close")
        await request(control, "reset")  # Unhold
        await wait_for(lambda: cell.controller.packml.state is State.EXECUTE, 10, "unheld")

        await request(control, "estop")
        await wait_for(lambda: cell.controller.packml.state is State.ABORTED, 10, "aborted")
        assert cell.status.has_alarm(AlarmCode.ESTOP)
        await request(control, "reset")  # Clear while the e-stop is still pressed
        await asyncio.sleep(0.5)
        assert cell.status.has_alarm(AlarmCode.ESTOP)  # nothing resets a stop by itself
        assert all(r.verdict is not Verdict.OK for r in cell.status.history)
        parts = (await request(control, "log"))["parts"]
        assert all(p.get("bin") != "ok" for p in parts)


async def test_a_frozen_plc_heartbeat_aborts_until_an_operator_clears_it(tmp_path):
    """The PLC twin's heartbeat stops counting (fault freeze_heartbeat) while everything else
    answers: the cell raises PLC_HEARTBEAT_LOST and aborts; nothing clears it by itself; once
    it counts again an operator's Clear and Reset bring the cell back (issue 19)."""
    cfg = sim_config(slow_recipes(tmp_path, settle_s=0.5))
    async with running_cell(cfg, parts=50) as (cell, _):
        control = str(cell.twins["plc"].info["control"])
        await wait_for(lambda: cell.controller.packml.state is State.EXECUTE, 20, "running")
        await asyncio.sleep(1.0)
        assert not cell.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
        answer = await request(control, "fault", name="freeze_heartbeat")
        assert answer["faults"]["freeze_heartbeat"] is True
        await wait_for(lambda: cell.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST), 15, "the alarm")
        await wait_for(lambda: cell.controller.packml.state is State.ABORTED, 10, "abort")
        await asyncio.sleep(0.5)
        assert cell.controller.packml.state is State.ABORTED
        assert all(r.verdict is not Verdict.OK for r in cell.status.history)
        await request(control, "clear_faults")
        await request(control, "reset")  # Clear
        await wait_for(lambda: cell.controller.packml.state is State.STOPPED, 10, "cleared")
        await asyncio.sleep(1.0)  # the twin's reset pulse lasts 0.5 s: let it fall first
        await request(control, "reset")  # Reset; auto start follows
        await wait_for(lambda: cell.controller.packml.state is State.EXECUTE, 10, "running")
        assert not cell.status.has_alarm(AlarmCode.PLC_HEARTBEAT_LOST)
