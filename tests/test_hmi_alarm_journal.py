"""The persistent alarm journal behind the status store (ISA-18.2 states, who acknowledged, the
history across restarts), the controller's one acknowledge path, and the interlock inputs and
recipe the status store now carries, as the HMI's API shows them."""

from __future__ import annotations

import aiohttp
import pytest
from fakes import FakePlc, ScriptedInspector, scans
from test_hmi_api import client, rig  # noqa: F401  (the HMI rig on the Fake PLC)

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hmi import DeviceInfo, HmiServer, Role, UserStore
from cell.hmi.sessions import CSRF_HEADER
from cell.results.alarm_journal import AlarmJournal
from cell.status import AlarmCode, CellStatus, Verdict

PASSWORD = "correct horse"
DEVICES = [DeviceInfo("plc", "modbus", True)]


def test_an_occurrence_goes_through_the_isa_states_and_outlives_its_store(tmp_path):
    status = CellStatus(journal=AlarmJournal.in_data_dir(tmp_path))
    status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened while running")
    status.raise_alarm(AlarmCode.ESTOP, "emergency stop")
    status.raise_alarm(AlarmCode.PART_LEFT, "part 3 left the cell")
    assert [a.state for a in status.snapshot().alarms] == ["active_unack"] * 3
    (door,) = status.acknowledge([AlarmCode.DOOR_OPEN], by="olga")
    assert (door.state, door.acknowledged_by) == ("active_ack", "olga")
    assert status.reset_alarms({AlarmCode.PART_LEFT}) == [AlarmCode.PART_LEFT]
    snap = status.snapshot()
    # the door closed acknowledged; the e-stop cleared before anyone saw it: still open
    assert [(a.code, a.state) for a in snap.cleared_unacked] == [(AlarmCode.ESTOP, "cleared_unack")]
    assert [a.code for a in snap.open_alarms] == [AlarmCode.ESTOP, AlarmCode.PART_LEFT]
    status.journal.close()

    # A new controller on the same data folder: the history is all there; the alarm the last
    # one held active ended with it (cleared by restart), the unacknowledged ones stay open.
    again = CellStatus(journal=AlarmJournal.in_data_dir(tmp_path))
    assert again.snapshot().alarms == ()
    opened = {a.code: (a.state, a.cleared_by) for a in again.open_alarms()}
    assert opened == {
        AlarmCode.ESTOP: ("cleared_unack", "reset"),
        AlarmCode.PART_LEFT: ("cleared_unack", "restart"),
    }
    history = again.alarm_history()
    assert [a.code for a in history] == [AlarmCode.PART_LEFT, AlarmCode.ESTOP, AlarmCode.DOOR_OPEN]
    assert [a.acknowledged_by for a in again.alarm_history("olga")] == ["olga"]
    assert [a.code for a in again.alarm_history(state="cleared_ack")] == [AlarmCode.DOOR_OPEN]
    with pytest.raises(ValueError, match="state must be one of"):
        again.alarm_history(state="gone")
    (estop, part) = sorted(again.acknowledge(None, by="erik"), key=lambda a: a.code)
    assert estop.state == part.state == "cleared_ack" and again.open_alarms() == ()


def test_a_store_without_a_journal_file_keeps_the_old_api(tmp_path):
    status = CellStatus()  # in memory, as tests and benchmarks build it
    status.raise_alarm(AlarmCode.DOOR_OPEN, "door")
    status.acknowledge([AlarmCode.DOOR_OPEN])  # the call the OPC UA face makes today
    (door,) = status.snapshot().alarms
    assert door.acknowledged and door.acknowledged_by == "(not named)" and door.id is not None
    d = status.snapshot().to_dict()["alarms"][0]
    assert {"code", "name", "text", "raised_at", "acknowledged"} <= set(d)  # the old keys


async def test_interlocks_come_from_the_plc_inputs_and_are_unknown_without_a_reading():
    plc = FakePlc()
    ctl = CellController(
        plc,
        ScriptedInspector(Verdict.OK),
        CellStatus(),
        ManualClock(),
        CellSettings(scan_period_s=0.01),
        recipe_info=lambda rid: ("emblem", 6) if rid == 1 else None,
    )
    await scans(ctl)
    snap = ctl.status.snapshot()
    assert (snap.interlocks.estop_ok, snap.interlocks.door_closed) == (True, True)
    assert (snap.recipe.id, snap.recipe.name, snap.recipe.version) == (1, "emblem", 6)
    plc.set(door_closed=False, recipe_id=9)
    await scans(ctl)
    snap = ctl.status.snapshot()
    assert snap.interlocks.door_closed is False
    assert (snap.recipe.id, snap.recipe.name, snap.recipe.version) == (9, None, None)
    plc.set(recipe_id=0)  # no part at the station: the last part's recipe stays shown
    await scans(ctl)
    assert ctl.status.snapshot().recipe.id == 9
    plc.down = True
    await scans(ctl)
    snap = ctl.status.snapshot()
    assert (snap.interlocks.estop_ok, snap.interlocks.door_closed) == (None, None)


async def _login(base: str, http: aiohttp.ClientSession, user: str) -> str:
    r = await http.post(base + "/api/login", json={"username": user, "password": PASSWORD})
    assert r.status == 200, await r.text()
    return (await r.json())["csrf"]


async def test_history_and_acknowledgements_survive_a_restart_of_controller_and_hmi(tmp_path):
    """Raise, acknowledge from the HMI, restart the controller and the HMI: the history is still
    there, with who acknowledged; an alarm acknowledged elsewhere (the operator port, OPC UA)
    shows on the HMI the same."""
    users = UserStore.in_data_dir(tmp_path)
    users.add("olga", Role.OPERATOR, PASSWORD)

    async def cell() -> tuple[FakePlc, CellController, HmiServer]:
        plc = FakePlc()
        status = CellStatus(journal=AlarmJournal.in_data_dir(tmp_path))
        ctl = CellController(
            plc, ScriptedInspector(Verdict.OK), status, ManualClock(), CellSettings()
        )
        hmi = HmiServer(ctl, tmp_path, DEVICES, cell_name="t")
        await hmi.start()
        return plc, ctl, hmi

    _, ctl, hmi = await cell()
    ctl.status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened while running")
    ctl.status.raise_alarm(AlarmCode.ESTOP, "emergency stop")
    async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as http:
        csrf = await _login(hmi.url, http, "olga")
        r = await http.post(
            hmi.url + "/api/alarms/ack", json={"code": 4}, headers={CSRF_HEADER: csrf}
        )
        assert r.status == 200 and (await r.json())["alarm"]["acknowledged_by"] == "olga"
        ctl.acknowledge([AlarmCode.ESTOP], by="opcua:erik")  # another face, the same path
        view = await (await http.get(hmi.url + "/api/view")).json()
        assert {a["name"]: a["acknowledged_by"] for a in view["alarms"]} == {
            "ESTOP": "opcua:erik",
            "DOOR_OPEN": "olga",
        }
        r = await http.post(
            hmi.url + "/api/alarms/ack", json={"codes": [4, 99]}, headers={CSRF_HEADER: csrf}
        )
        assert r.status == 404  # the whole list refused
    await hmi.close()
    ctl.status.journal.close()

    _, ctl, hmi = await cell()
    try:
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as http:
            await _login(hmi.url, http, "olga")
            hist = await (await http.get(hmi.url + "/api/alarms/history")).json()
            got = [(a["name"], a["state"], a["acknowledged_by"]) for a in hist["alarms"]]
            assert got == [
                ("ESTOP", "cleared_ack", "opcua:erik"),
                ("DOOR_OPEN", "cleared_ack", "olga"),
            ]
            assert all(a["cleared_by"] == "restart" for a in hist["alarms"])
            q = await http.get(hmi.url + "/api/alarms/history?search=OLGA&state=cleared_ack")
            assert [a["name"] for a in (await q.json())["alarms"]] == ["DOOR_OPEN"]
            assert (await http.get(hmi.url + "/api/alarms/history?state=x")).status == 400
            await scans(ctl)
            view = await (await http.get(hmi.url + "/api/view")).json()
            assert view["interlocks"]["estop"] == {
                "ok": True,
                "available": True,
                "latched": False,
                "tripped": False,
                "source": "PLC discrete input 3 estop_ok",
            }
    finally:
        await hmi.close()


async def test_a_row_acknowledges_its_own_occurrence_only(rig):  # noqa: F811
    """The same alarm twice: an earlier occurrence cleared before anyone saw it and a new active
    one. The page's Ack on one row acknowledges that occurrence, not the other."""
    status = rig.ctl.status
    status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened while running")
    status.reset_alarms()
    status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened again")
    (old,) = status.snapshot().cleared_unacked
    (new,) = status.snapshot().alarms
    async with client(rig, "olga") as c:
        r = await c.post("/api/alarms/ack", {"id": new.id})
        assert r.status == 200 and [a["id"] for a in (await r.json())["alarms"]] == [new.id]
        assert [a.id for a in status.snapshot().cleared_unacked] == [old.id]  # still open
        again = await c.post("/api/alarms/ack", {"id": new.id})  # active, acknowledged already
        assert again.status == 200 and (await again.json())["alarms"] == []
        assert (await c.post("/api/alarms/ack", {"id": 9999})).status == 404
        assert (await c.post("/api/alarms/ack", {"id": "x"})).status == 400
        r = await c.post("/api/alarms/ack", {"id": old.id})
        assert r.status == 200 and status.snapshot().cleared_unacked == ()
