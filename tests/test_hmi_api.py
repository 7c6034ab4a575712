"""The HMI's JSON API on a real server (127.0.0.1, a free port) over a controller on the Fake
PLC: sessions, roles, CSRF, bad input, and that commands and acknowledgements reach the cell."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass

import aiohttp
import numpy as np
import pytest
import pytest_asyncio
from fakes import make, scans

from cell.cycle import CaptureOutcome
from cell.hmi import DeviceInfo, HmiServer, Role, UserStore
from cell.hmi.sessions import CSRF_HEADER, Sessions
from cell.packml import Command, State
from cell.results.store import ResultStore
from cell.status import AlarmCode, Verdict

PASSWORD = "correct horse"
DEVICES = [
    DeviceInfo("plc", "modbus", True),
    DeviceInfo("screen", "serial", False),
    DeviceInfo("robot", "none", False),
    DeviceInfo("camera", "none", False),
]


class FakeTime:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@dataclass
class Rig:
    hmi: HmiServer
    plc: object
    ctl: object
    time: FakeTime

    async def client(self, user: str | None = None) -> Client:
        c = Client(self.hmi.url, aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)))
        if user is not None:
            r = await c.post("/api/login", {"username": user, "password": PASSWORD}, csrf=False)
            assert r.status == 200, await r.text()
            c.csrf = (await r.json())["csrf"]
        return c


@dataclass
class Client:
    base: str
    http: aiohttp.ClientSession
    csrf: str = ""

    async def get(self, path: str) -> aiohttp.ClientResponse:
        r = await self.http.get(self.base + path, allow_redirects=False)
        await r.read()
        return r

    async def post(
        self, path: str, body: object, csrf: bool = True, headers: dict | None = None
    ) -> aiohttp.ClientResponse:
        h = {CSRF_HEADER: self.csrf} if csrf else {}
        r = await self.http.post(self.base + path, json=body, headers={**h, **(headers or {})})
        await r.read()
        return r

    async def close(self) -> None:
        await self.http.close()


@pytest_asyncio.fixture
async def rig(tmp_path) -> AsyncIterator[Rig]:
    users = UserStore.in_data_dir(tmp_path)
    for name, role in (("olga", Role.OPERATOR), ("erik", Role.ENGINEER), ("ada", Role.ADMIN)):
        users.add(name, role, PASSWORD)
    plc, ctl = make(Verdict.OK)
    time = FakeTime()
    hmi = HmiServer(
        ctl, tmp_path, DEVICES, cell_name="test-cell", sessions=Sessions(idle_s=60, clock=time)
    )
    await hmi.start()
    try:
        yield Rig(hmi, plc, ctl, time)
    finally:
        await hmi.close()


@contextlib.asynccontextmanager
async def client(rig: Rig, user: str | None = None) -> AsyncIterator[Client]:
    c = await rig.client(user)
    try:
        yield c
    finally:
        await c.close()


def audit_actions(rig: Rig) -> list[tuple[str, str]]:
    return [(e["user"], e["action"]) for e in rig.hmi.audit.read(1000)]


async def test_no_session_is_401_and_pages_redirect_to_login(rig):
    async with client(rig) as c:
        for path in ("/api/status", "/api/view", "/api/parts", "/api/audit", "/api/events"):
            assert (await c.get(path)).status == 401, path
        r = await c.post("/api/command", {"name": "reset"}, csrf=False)
        assert r.status == 401
        page = await c.get("/")
        assert page.status == 302 and page.headers["Location"] == "/login"
        assert (await c.get("/login")).status == 200
        assert (await c.get("/static/app.js")).status == 200
        assert (await c.get("/static/../server.py")).status == 404


async def test_login_refuses_a_wrong_password_and_status_needs_a_session(rig):
    async with client(rig) as c:
        r = await c.post("/api/login", {"username": "olga", "password": "nope"}, csrf=False)
        assert r.status == 401
        r = await c.post("/api/login", {"username": "nobody", "password": PASSWORD}, csrf=False)
        assert r.status == 401
    async with client(rig, "olga") as c:
        r = await c.get("/api/status")
        assert r.status == 200
        status = await r.json()
        assert status["state"] == "STOPPED" and status["counters"]["inspected"] == 0
    assert ("olga", "login_failed") in audit_actions(rig)
    assert "correct horse" not in (rig.hmi.data_dir / "users.json").read_text()


async def test_operator_is_refused_engineer_and_admin_actions(rig):
    async with client(rig, "olga") as c:
        assert (await c.get("/api/audit")).status == 403
        assert (await c.get("/audit")).status == 403
        r = await c.post("/api/users", {"name": "mallory", "role": "admin", "password": "x" * 12})
        assert r.status == 403
    assert "mallory" not in rig.hmi.users.users()
    async with client(rig, "erik") as c:
        assert (await c.get("/api/audit")).status == 200
        r = await c.post("/api/users", {"name": "mallory", "role": "admin", "password": "x" * 12})
        assert r.status == 403
    async with client(rig, "ada") as c:
        r = await c.post("/api/users", {"name": "max", "role": "operator", "password": "x" * 12})
        assert r.status == 200
    assert rig.hmi.users.get("max") is not None


async def test_state_changing_requests_need_the_csrf_token_and_the_same_origin(rig):
    async with client(rig, "olga") as c:
        assert (await c.post("/api/command", {"name": "reset"}, csrf=False)).status == 403
        c_token, c.csrf = c.csrf, "forged"
        assert (await c.post("/api/command", {"name": "reset"})).status == 403
        c.csrf = c_token
        evil = {"Origin": "http://evil.example"}
        assert (await c.post("/api/command", {"name": "reset"}, headers=evil)).status == 403
        await scans(rig.ctl, 4)
        assert rig.ctl.packml.state is State.STOPPED
        # form posts (not JSON) are refused too
        r = await c.http.post(
            c.base + "/api/command", data={"name": "reset"}, headers={CSRF_HEADER: c.csrf}
        )
        assert r.status == 415
        await r.read()
    assert not any(a == "command" for _, a in audit_actions(rig))


async def test_bad_commands_are_refused_and_change_nothing(rig):
    async with client(rig, "olga") as c:
        r = await c.post("/api/command", {"name": "launch"})
        assert r.status == 400 and "unknown command" in (await r.json())["error"]
        r = await c.post("/api/command", {"name": "start"})  # STOPPED does not accept start
        body = await r.json()
        assert r.status == 409 and body["allowed"] == ["reset", "abort"]
        assert (await c.post("/api/command", ["reset"])).status == 400
        r = await c.http.post(
            c.base + "/api/command",
            data=b"{not json",
            headers={CSRF_HEADER: c.csrf, "Content-Type": "application/json"},
        )
        assert r.status == 400
        await r.read()
        huge = {"name": "reset", "pad": "x" * 100_000}
        assert (await c.post("/api/command", huge)).status == 413
    await scans(rig.ctl, 4)
    assert rig.ctl.packml.state is State.STOPPED
    assert ("olga", "command_refused") in audit_actions(rig)
    assert not any(a == "command" for _, a in audit_actions(rig))


async def test_a_command_reaches_the_controller_and_the_audit_log(rig):
    async with client(rig, "olga") as c:
        view = await (await c.get("/api/view")).json()
        assert view["allowed_commands"] == ["reset", "abort"]
        assert view["links"]["plc"]["simulated"] is True
        r = await c.post("/api/command", {"name": "reset"})
        assert r.status == 202
        await scans(rig.ctl, 4)
        assert rig.ctl.packml.state is State.EXECUTE  # the Fake controller auto-starts
        view = await (await c.get("/api/view")).json()
        assert "stop" in view["allowed_commands"] and "start" not in view["allowed_commands"]
        assert view["links"]["plc"]["up"] is True and view["links"]["robot"]["configured"] is False
    entry = rig.hmi.audit.read(10, "command")[0]
    assert entry["user"] == "olga" and entry["command"] == "reset" and entry["role"] == "operator"


async def test_acknowledge_reaches_the_status_store_and_cleared_alarms_wait_for_it(rig):
    status = rig.ctl.status
    status.raise_alarm(AlarmCode.DOOR_OPEN, "door opened while running")
    status.raise_alarm(AlarmCode.ESTOP, "emergency stop")
    async with client(rig, "olga") as c:
        view = await (await c.get("/api/view")).json()
        assert [a["name"] for a in view["alarms"]] == ["ESTOP", "DOOR_OPEN"]
        assert view["banner"]["name"] == "ESTOP" and view["interlocks"]["estop"]["tripped"]
        r = await c.post("/api/alarms/ack", {"code": int(AlarmCode.DOOR_OPEN)})
        assert r.status == 200
        door = next(a for a in status.snapshot().alarms if a.code is AlarmCode.DOOR_OPEN)
        assert door.acknowledged and status.has_alarm(AlarmCode.DOOR_OPEN)
        status.reset_alarms()  # both conditions gone: the store drops them
        view = await (await c.get("/api/view")).json()
        states = {a["name"]: a["state"] for a in view["alarms"]}
        assert states == {"ESTOP": "cleared_unack"}
        assert (await c.post("/api/alarms/ack", {"code": int(AlarmCode.ESTOP)})).status == 200
        assert (await (await c.get("/api/view")).json())["alarms"] == []
        assert (await c.post("/api/alarms/ack", {"code": 99})).status == 404
        hist = await (await c.get("/api/alarms/history?search=door")).json()
        assert [(a["name"], a["acknowledged_by"]) for a in hist["alarms"]] == [
            ("DOOR_OPEN", "olga")
        ]
    acks = rig.hmi.audit.read(10, "acknowledge")
    assert [(e["user"], e["alarm"]) for e in acks] == [("olga", "ESTOP"), ("olga", "DOOR_OPEN")]


async def test_sessions_expire_when_idle(rig):
    async with client(rig, "olga") as c:
        assert (await c.get("/api/status")).status == 200
        rig.time.t += 61
        assert (await c.get("/api/status")).status == 401


async def _next_event(resp: aiohttp.ClientResponse) -> dict:
    data = b""
    while True:
        line = await asyncio.wait_for(resp.content.readline(), 5.0)
        assert line, "the event stream ended"
        if line.startswith(b"data: "):
            data = line[6:]
        elif line == b"\n" and data:
            return json.loads(data)


async def test_the_event_stream_sends_each_change(rig):
    async with client(rig, "olga") as c:
        resp = await c.http.get(c.base + "/api/events")
        try:
            assert resp.headers["Content-Type"].startswith("text/event-stream")
            first = await _next_event(resp)
            assert first["state"] == "STOPPED"
            rig.ctl.request(Command.RESET)
            await scans(rig.ctl, 4)
            for _ in range(10):
                view = await _next_event(resp)
                if view["state"] == "EXECUTE":
                    break
            assert view["state"] == "EXECUTE"
        finally:
            resp.close()


@pytest.fixture
def store(tmp_path):
    s = ResultStore(tmp_path / "store")
    s.open()
    for serial, verdict in ((1, Verdict.OK), (2, Verdict.NOK), (3, Verdict.INCOMPLETE)):
        pid = s.begin_part(serial, 1, "emblem", 2)
        path = s.save_image(pid, "c0", np.zeros((4, 4), np.uint8))
        s.add_capture(
            pid,
            0,
            yaw_deg=0.0,
            pitch_deg=30.0,
            image_path=path,
            overlay_path=None,
            dx_px=0.0,
            dy_px=0.0,
            quality=1.0,
            outcome=CaptureOutcome.CLEAN,
            reason="",
        )
        s.finish_part(pid, verdict, f"because {verdict.value}", 1.5)
    yield s
    s.close()


async def test_results_pages_read_the_store(tmp_path, store):
    UserStore.in_data_dir(tmp_path).add("olga", Role.OPERATOR, PASSWORD)
    _, ctl = make()
    hmi = HmiServer(ctl, tmp_path, DEVICES, store=store)
    await hmi.start()
    try:
        async with client(Rig(hmi, None, ctl, FakeTime()), "olga") as c:
            body = await (await c.get("/api/parts?verdict=NOK")).json()
            assert body["source"] == "store" and [p["serial"] for p in body["parts"]] == [2]
            body = await (await c.get("/api/parts?serial=3")).json()
            assert [p["verdict"] for p in body["parts"]] == ["INCOMPLETE"]
            assert (await c.get("/api/parts?verdict=MAYBE")).status == 400
            assert (await c.get("/api/parts?serial=x")).status == 400
            pid = body["parts"][0]["id"]
            detail = await (await c.get(f"/api/parts/{pid}")).json()
            assert detail["part"]["reason"] == "because INCOMPLETE"
            cap = detail["captures"][0]
            img = await c.get(f"/api/parts/{pid}/captures/{cap['id']}/image")
            assert img.status == 200 and (await img.read()).startswith(b"\x89PNG")
            assert (await c.get(f"/api/parts/{pid}/captures/{cap['id']}/overlay")).status == 404
            assert (await c.get("/api/parts/999")).status == 404
            csv = await c.get("/api/parts.csv")
            text = (await csv.read()).decode()
            assert csv.status == 200 and text.splitlines()[0].startswith("id,serial")
            assert len(text.splitlines()) == 4
    finally:
        await hmi.close()


def test_users_are_stored_as_salted_scrypt_hashes(tmp_path):
    users = UserStore.in_data_dir(tmp_path)
    first = users.ensure_first_admin()
    assert first is not None and users.ensure_first_admin() is None
    assert users.authenticate("admin", first) is not None
    users.add("a", Role.OPERATOR, PASSWORD)
    users.add("b", Role.OPERATOR, PASSWORD)
    a, b = users.get("a"), users.get("b")
    assert a and b and a.hash.startswith("scrypt$") and a.hash != b.hash
    assert users.authenticate("a", "wrong password") is None
    with pytest.raises(ValueError):
        users.add("a", Role.OPERATOR, PASSWORD)
    with pytest.raises(ValueError):
        users.add("c", "superuser", PASSWORD)
    with pytest.raises(ValueError):
        users.add("d", Role.OPERATOR, "short")
    assert (tmp_path / "users.json").stat().st_mode & 0o077 == 0


def test_cell_users_add_reads_the_password_from_stdin(tmp_path, monkeypatch, capsys):
    import io

    from cell.cli import main

    monkeypatch.setattr("sys.stdin", io.StringIO(PASSWORD + "\n"))
    assert main(["users", "add", "erik", "--role", "engineer", "--data", str(tmp_path)]) == 0
    assert UserStore.in_data_dir(tmp_path).authenticate("erik", PASSWORD) is not None
    monkeypatch.setattr("sys.stdin", io.StringIO(PASSWORD + "\n"))
    assert main(["users", "add", "erik", "--role", "admin", "--data", str(tmp_path)]) == 2
    assert main(["users", "list", "--data", str(tmp_path)]) == 0
    assert "erik\tengineer" in capsys.readouterr().out


async def test_without_a_store_results_are_this_runs_history(rig):
    plc, ctl = rig.plc, rig.ctl
    from fakes import run_part, start

    await start(ctl)
    await run_part(plc, ctl, serial=5)
    async with client(rig, "olga") as c:
        body = await (await c.get("/api/parts")).json()
        assert body["source"] == "history"
        assert [(p["serial"], p["verdict"]) for p in body["parts"]] == [(5, "OK")]
        assert (await c.get("/api/parts?since=1")).status == 400  # no wall-clock times there
        assert (await c.get("/api/parts.csv")).status == 404
        assert (await (await c.get("/api/parts/last")).json())["stored"] is None


async def test_the_protective_stop_unlock_is_an_engineers_refused_before_5_s(tmp_path):
    import time as wall

    users = UserStore.in_data_dir(tmp_path)
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.add("erik", Role.ENGINEER, PASSWORD)
    clock = FakeTime()
    clock.t = wall.time()
    unlocked: list[bool] = []

    async def unlock() -> None:
        unlocked.append(True)

    _, ctl = make()
    hmi = HmiServer(ctl, tmp_path, DEVICES, clock=clock, unlock=unlock)
    await hmi.start()
    rig = Rig(hmi, None, ctl, clock)
    try:
        async with client(rig, "olga") as c:
            assert (await c.post("/api/robot/unlock", {"reason": "cleared"})).status == 403
        async with client(rig, "erik") as c:
            assert (await c.post("/api/robot/unlock", {"reason": "cleared"})).status == 409
            ctl.status.raise_alarm(AlarmCode.ROBOT_PROTECTIVE_STOP, "protective stop")
            view = await (await c.get("/api/view")).json()
            assert view["protective_stop"]["text"] == "protective stop"
            r = await c.post("/api/robot/unlock", {"reason": "cleared"})
            assert r.status == 409 and "5 s" in (await r.json())["error"]
            clock.t += 6.0
            assert (await c.post("/api/robot/unlock", {"reason": ""})).status == 400
            assert unlocked == []
            assert (
                await c.post("/api/robot/unlock", {"reason": "part jammed, removed"})
            ).status == 200
        assert unlocked == [True]
        entry = hmi.audit.read(1, "unlock")[0]
        assert (entry["user"], entry["action"], entry["reason"]) == (
            "erik",
            "unlock",
            "part jammed, removed",
        )
    finally:
        await hmi.close()


async def test_a_taken_port_is_refused_and_leaves_nothing_running(rig, tmp_path):
    _, ctl = make()
    port = int(rig.hmi.url.rsplit(":", 1)[1])
    second = HmiServer(ctl, tmp_path / "b", DEVICES, port=port)
    with pytest.raises(OSError):
        await second.start()
    # conftest fails the test if the live view's task was left running


async def test_a_route_that_names_no_right_is_refused_and_unknown_paths_are_404(tmp_path):
    from aiohttp import web

    UserStore.in_data_dir(tmp_path).add("ada", Role.ADMIN, PASSWORD)
    _, ctl = make()
    hmi = HmiServer(ctl, tmp_path, DEVICES)

    async def naked(request: web.Request) -> web.Response:
        return web.json_response({"secret": True})

    hmi.app.router.add_get("/api/naked", naked)
    await hmi.start()
    try:
        async with client(Rig(hmi, None, ctl, FakeTime()), "ada") as c:
            assert (await c.get("/api/naked")).status == 403
            assert (await c.get("/api/nothing-here")).status == 404
    finally:
        await hmi.close()


async def test_five_wrong_passwords_lock_the_name_for_a_while(rig):
    async with client(rig) as c:
        for _ in range(5):
            bad = {"username": "olga", "password": "wrong guess"}
            assert (await c.post("/api/login", bad, csrf=False)).status == 401
        good = {"username": "olga", "password": PASSWORD}
        assert (await c.post("/api/login", good, csrf=False)).status == 429
    async with client(rig, "erik"):  # another name is not locked
        pass
