"""An ABORTED cell's refusals say why it aborted (H1: the recipe-authoring browser test found the
cell ABORTED after a teach and a confirm, and its 409 said only "the cell is ABORTED"): the
page's activation names the cell's active alarms in its message and its body, the teach on the
running cell does too, and a teach whose cell aborts while it runs ends at once with the alarm
(it waited out its part's deadline of minutes before)."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any, cast

import pytest
from fakes import FakePlc, scans
from test_authoring_live_teach import Says, wait_for
from test_recipe_authoring_api import client, demo_recipe, rig  # noqa: F401 (the fixture)

from cell.clock import MonotonicClock
from cell.compose.live_teach import LiveTeach, LiveTeachError, SwitchInspector, _Controller
from cell.config import CellSettings
from cell.controller import CellController
from cell.packml import Command, State
from cell.status import CellStatus


async def abort_by_estop(ctl: CellController) -> None:
    plc = cast(FakePlc, ctl._plc)
    plc.set(estop_ok=False)
    await scans(ctl, 3)
    assert ctl.packml.state is State.ABORTED


async def test_the_activation_of_an_aborted_cell_names_its_alarm(rig):  # noqa: F811
    hmi, ctl = rig
    await abort_by_estop(ctl)
    async with client(hmi, "erik") as c:
        await c.post("/api/authoring/recipes/emblem/save", {"recipe": demo_recipe(hmi)})
        status, body = await c.post("/api/authoring/recipes/emblem/v/1/activate", {})
    assert status == 409
    assert body["error"].startswith("the cell is ABORTED (ESTOP: emergency stop): activate")
    assert body["alarms"] == ["ESTOP: emergency stop"]


async def test_a_live_teach_on_an_aborted_cell_is_refused_naming_its_alarm(tmp_path):
    ctl = CellController(FakePlc(), Says("own"), CellStatus(), MonotonicClock(), CellSettings())
    await abort_by_estop(ctl)
    cell = cast(Any, SimpleNamespace(controller=ctl))
    teach = LiveTeach(cell, SwitchInspector(Says("own")))
    with pytest.raises(LiveTeachError, match=r"the cell is ABORTED \(ESTOP: emergency stop\)"):
        await teach(tmp_path / "unread.yaml", 2, lambda k, n: None)


async def test_a_teach_whose_running_cell_aborts_ends_at_once_with_the_alarm():
    plc = FakePlc()
    switch = SwitchInspector(Says("own"))
    ctl = CellController(
        plc, switch, CellStatus(), MonotonicClock(), CellSettings(scan_period_s=0.01)
    )
    runner = asyncio.create_task(ctl.run())
    try:
        facade = _Controller(ctl, switch)
        teach_run = asyncio.create_task(facade.run())
        facade.request(Command.RESET, "cell teach")
        await wait_for(lambda: ctl.packml.state is State.EXECUTE)
        plc.set(estop_ok=False)
        with pytest.raises(LiveTeachError, match=r"aborted during the teach \(ESTOP: emergency"):
            await asyncio.wait_for(teach_run, 5)
        assert ctl.packml.state is State.ABORTED and not runner.done()
    finally:
        ctl.shutdown()
        await runner
