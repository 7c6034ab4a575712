"""The operator HMI in a real Chromium (Debian's package, driven by Playwright) against
``cell run --hmi`` on the backbone cell: the PLC and screen twins as their own processes on the
real wire (no camera or robot, so every part is INCOMPLETE). Log in, start the line, watch
verdicts arrive, acknowledge the alarm of an e-stop pressed on the PLC twin, an operator refused
an engineer's page, an admin managing users; and on an in-process HMI with a results store: a
part's drawing with its defects, the alarm history after a restart, interlocks without a PLC
reading. ``HMI_SCREENSHOTS=DIR`` saves each page as a PNG (docs/hmi/)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
PASSWORD = "line-shift-1"
SHOTS = os.environ.get("HMI_SCREENSHOTS")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]
sync_api = pytest.importorskip("playwright.sync_api")
expect = sync_api.expect
WAIT_MS = 20_000  # every wait for the page is bounded


def shot(page, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / f"{name}.png"))


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory) -> Iterator[dict]:
    """``cell run --hmi 127.0.0.1:0`` on the backbone cell feeding 3 parts; users made first."""
    from cell.hmi import Role, UserStore

    tmp = tmp_path_factory.mktemp("hmi")
    data = yaml.safe_load((ROOT / "cell" / "data" / "backbone-cell.yaml").read_text())
    data["recipes_dir"] = str(ROOT / "recipes")
    data["data_dir"] = str(tmp / "data")
    data["devices"]["plc"]["twin"]["args"] = ["--parts", "3", "--index-s", "0.5"]
    config = tmp / "cell.yaml"
    config.write_text(yaml.safe_dump(data))
    users = UserStore.in_data_dir(tmp / "data")
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.add("erik", Role.ENGINEER, PASSWORD)
    users.add("ada", Role.ADMIN, PASSWORD)
    cmd = [sys.executable, "-m", "cell", "run", "--config", str(config)]
    cmd += ["--operator-port", "0", "--hmi", "127.0.0.1:0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    try:
        first = json.loads(proc.stdout.readline())  # blocks until the cell is up (or exits)
        assert first["hmi"].startswith("http://127.0.0.1:")
        yield first
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()


@pytest.fixture
def browser() -> Iterator[object]:
    """One Chromium per test: Playwright's sync API keeps its own event loop running while it is
    open, which must not span the asyncio fixtures of other tests (conftest's task check)."""
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"], headless=True)
        try:
            yield b
        finally:
            b.close()


def log_in(browser, base: str, user: str, screenshot: str | None = None):
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    page.goto(base + "/")
    expect(page).to_have_url(base + "/login")
    page.get_by_test_id("login-username").fill(user)
    page.get_by_test_id("login-password").fill(PASSWORD)
    if screenshot:
        shot(page, screenshot)
    page.get_by_test_id("login-submit").click()
    expect(page).to_have_url(base + "/")
    return page


def drawn(page, testid: str) -> None:
    """The drawing's image has loaded (an SVG the browser could draw)."""
    img = page.get_by_test_id(testid)
    expect(img).to_be_visible()
    page.wait_for_function(
        "id => document.querySelector(`[data-testid=${id}]`).naturalWidth > 0", arg=testid
    )


def control(address: str, cmd: str) -> dict:
    """One request to a twin's JSON-lines control port (blocking: Playwright's loop is running)."""
    host, port = address.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=5.0) as sock:
        sock.sendall(json.dumps({"cmd": cmd}).encode() + b"\n")
        answer = sock.makefile("rb").readline()
    return dict(json.loads(answer))


def test_operator_starts_the_line_and_verdicts_arrive(cell_run, browser):
    base = cell_run["hmi"]
    page = log_in(browser, base, "olga", screenshot="login")
    state = page.get_by_test_id("packml-state")
    expect(state).to_have_text("STOPPED")
    expect(page.get_by_test_id("cmd-start")).to_be_disabled()
    expect(page.get_by_test_id("link-plc")).to_contain_text("UP")
    expect(page.get_by_test_id("link-plc")).to_contain_text("SIMULATED")
    expect(page.get_by_test_id("link-screen")).to_contain_text("SIMULATED")
    expect(page.get_by_test_id("link-robot")).to_contain_text("not in this cell")
    expect(page.get_by_test_id("link-camera")).to_contain_text("not in this cell")
    # the PLC twin's inputs, and the recipe it asks for as the cell's book has it (plate.yaml)
    expect(page.get_by_test_id("interlock-estop")).to_have_text("OK")
    expect(page.get_by_test_id("interlock-door")).to_have_text("CLOSED")
    shot(page, "overview-stopped")
    page.get_by_test_id("cmd-reset").click()
    expect(state).to_have_text("IDLE")
    page.get_by_test_id("cmd-start").click()
    expect(state).to_have_text("EXECUTE")
    expect(page.get_by_test_id("cmd-start")).to_be_disabled()
    expect(page.get_by_test_id("cmd-stop")).to_be_enabled()
    processed = page.get_by_test_id("counter-processed")
    expect(processed).to_have_text(re.compile(r"^[23]$"), timeout=30_000)  # 3 parts fed
    expect(page.get_by_test_id("last-verdict")).to_have_text("INCOMPLETE")
    expect(page.get_by_test_id("last-reason")).to_contain_text("Why incomplete")
    expect(processed).to_have_text("3", timeout=30_000)  # the twin feeds no more
    status = page.request.get(base + "/api/status").json()  # the page shows the store
    assert status["counters"] == {"inspected": 3, "ok": 0, "nok": 0, "incomplete": 3}
    assert status["last_result"]["verdict"] == "INCOMPLETE"
    expect(page.get_by_test_id("counter-defective")).to_have_text("3")
    expect(page.get_by_test_id("recipe")).to_have_text("1 plate-12mm v1")
    assert status["recipe"] == {"id": 1, "name": "plate-12mm", "version": 1}
    assert status["interlocks"] == {"estop_ok": True, "door_closed": True}
    shot(page, "overview")
    page.get_by_test_id("cmd-stop").click()  # the end of the shift, from the page too
    expect(state).to_have_text("STOPPED")
    expect(page.get_by_test_id("cmd-reset")).to_be_enabled()
    page.goto(base + "/results")
    rows = page.get_by_test_id("result-row")
    expect(rows.first).to_be_visible()
    expect(rows).to_have_count(3)
    assert all(v == "INCOMPLETE" for v in rows.evaluate_all("rs => rs.map(r => r.dataset.verdict)"))
    shot(page, "results")
    page.context.close()


def test_an_estop_alarm_from_the_plc_twin_is_acknowledged(cell_run, browser):
    base, plc = cell_run["hmi"], cell_run["twins"]["plc"]["control"]
    page = log_in(browser, base, "olga")
    control(plc, "estop")
    try:
        expect(page.get_by_test_id("packml-state")).to_have_text("ABORTED")
        row = page.get_by_test_id("alarm-list").locator("tr[data-alarm=ESTOP]")
        expect(row).to_contain_text("active unack")
        expect(page.get_by_test_id("alarm-banner")).to_contain_text("ESTOP")
        expect(page.get_by_test_id("interlock-estop")).to_contain_text("TRIPPED")
        expect(page.get_by_test_id("cmd-clear")).to_be_enabled()
        expect(page.get_by_test_id("state-hint")).to_contain_text("then Clear")
        expect(page.get_by_test_id("cmd-start")).to_be_disabled()
        shot(page, "overview-estop-alarm")
        row.get_by_test_id("alarm-ack").click()
        expect(row).to_contain_text("active ack")
        expect(row).to_contain_text("olga")
        expect(row.get_by_test_id("alarm-ack")).to_be_disabled()
        alarms = page.request.get(base + "/api/status").json()["alarms"]
        assert [(a["name"], a["acknowledged"]) for a in alarms if a["name"] == "ESTOP"] == [
            ("ESTOP", True)
        ]
    finally:
        control(plc, "estop_release")
    estop = page.get_by_test_id("interlock-estop")
    expect(estop).to_contain_text("OK")  # the input is back; its alarm stays until a clear
    expect(estop).to_contain_text("alarm latched")
    page.get_by_test_id("cmd-clear").click()
    expect(page.get_by_test_id("packml-state")).to_have_text("STOPPED")
    expect(page.get_by_test_id("alarm-list").locator("tr[data-alarm=ESTOP]")).to_have_count(0)
    page.goto(base + "/alarms")
    expect(page.locator("#alarm-history")).to_contain_text("ESTOP")
    shot(page, "alarms")
    page.context.close()


def test_an_operator_is_refused_what_an_engineer_may_do(cell_run, browser):
    base = cell_run["hmi"]
    page = log_in(browser, base, "olga")
    expect(page.locator("#nav-audit")).to_be_hidden()
    assert page.request.get(base + "/api/audit").status == 403
    assert page.goto(base + "/audit").status == 403
    page.context.close()
    page = log_in(browser, base, "erik")
    page.goto(base + "/audit")
    log = page.get_by_test_id("audit-list")
    expect(log).to_contain_text("olga")  # her login, just before
    expect(log).to_contain_text("erik")
    shot(page, "audit")
    page.context.close()


# ---------------------------------------------------------------------- a part with captures
class _ServedHmi:
    """An in-process HMI on the Fake controller and a results store with captures, served from
    a thread's event loop (the backbone cell stores nothing)."""

    def __init__(self, data_dir: Path, port: int = 0) -> None:
        self.data_dir = data_dir
        self.port = port
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        self.url = ""
        self.controller: Any = None
        self.plc: Any = None
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.stop = asyncio.Event()

    def _serve(self) -> None:
        self.loop.run_until_complete(self._main())
        self.loop.close()

    async def _main(self) -> None:
        sys.path.insert(0, str(ROOT / "tests"))
        from fakes import FakePlc, ScriptedInspector, run_part, start

        from cell.clock import ManualClock
        from cell.config import CellSettings
        from cell.controller import CellController
        from cell.hmi import DeviceInfo, HmiServer, Role, UserStore
        from cell.recipe.book import RecipeBook
        from cell.recipe.schema import load_recipe
        from cell.results.alarm_journal import AlarmJournal
        from cell.status import CellStatus, Verdict

        UserStore.in_data_dir(self.data_dir).add("olga", Role.OPERATOR, PASSWORD, replace=True)
        store = _store_with_captures(self.data_dir / "store")
        plc = FakePlc()
        self.plc = plc
        journal = AlarmJournal.in_data_dir(self.data_dir)  # as cell run has it: DATA/alarms.sqlite
        # the Fake PLC asks for recipe 1: here the demo's emblem, whose mesh the drawings show
        demo = load_recipe(ROOT / "recipes" / "emblem-demo.yaml")
        book = RecipeBook({1: demo})
        ctl = CellController(
            plc,
            ScriptedInspector(Verdict.NOK),
            CellStatus(journal=journal),
            ManualClock(),
            CellSettings(scan_period_s=0.01),
            auto_start=True,
            recipe_info=lambda rid: (demo.name, demo.version) if rid == 1 else None,
        )
        devices = [DeviceInfo(n, "sim", True) for n in ("plc", "screen", "robot", "camera")]
        hmi = HmiServer(
            ctl,
            self.data_dir,
            devices,
            cell_name="sim-cell",
            store=store,
            port=self.port,
            recipes=book,
        )
        await hmi.start()
        await start(ctl)
        await run_part(plc, ctl, serial=12)
        self.controller = ctl
        self.url = hmi.url
        self.ready.set()
        await self.stop.wait()
        await hmi.close()
        store.close()
        journal.close()

    def call(self, fn: Any, *args: Any) -> Any:
        """Run ``fn(*args)`` (a coroutine function or not) on the HMI's loop and wait for it."""

        async def run() -> Any:
            out = fn(*args)
            return await out if asyncio.iscoroutine(out) else out

        return asyncio.run_coroutine_threadsafe(run(), self.loop).result(10)


def _store_with_captures(folder: Path):
    from cell.cycle import CaptureOutcome, Defect
    from cell.results.store import ResultStore

    store = ResultStore(folder)
    store.open()
    yy, xx = np.mgrid[0:240, 0:320]
    for serial, verdict in ((11, "OK"), (12, "NOK")):
        pid = store.begin_part(serial, 1, "emblem-demo", 1, "emblem-demo-v1")
        for i in range(2):
            img = ((np.sin(xx / (6 + 3 * i)) * np.sin(yy / 9) + 1) * 100).astype(np.uint8)
            path = store.save_image(pid, f"capture-{i}", np.dstack([img] * 3))
            overlay = None
            if verdict == "NOK" and i == 1:
                marked = np.dstack([img] * 3)
                marked[100:130, 150:153] = marked[100:130, 180:183] = (255, 0, 0)
                marked[100:103, 150:183] = marked[127:130, 150:183] = (255, 0, 0)
                overlay = store.save_image(pid, f"capture-{i}-overlay", marked)
            cid = store.add_capture(
                pid,
                i,
                yaw_deg=30.0 * i,
                pitch_deg=35.0,
                image_path=path,
                overlay_path=overlay,
                dx_px=0.4,
                dy_px=-0.2,
                quality=0.97,
                outcome=CaptureOutcome.DEFECT if overlay else CaptureOutcome.CLEAN,
                reason="1 blob" if overlay else "",
            )
            if overlay:
                store.add_defect(
                    pid, cid, Defect(i, "dark", 85, 31.0, (166.0, 115.0), (12.0, -8.5, 3.1))
                )
        store.finish_part(pid, verdict, "1 defect" if verdict == "NOK" else "clean", 3.7)
    return store


@contextlib.contextmanager
def serving(data_dir: Path, port: int = 0) -> Iterator[_ServedHmi]:
    s = _ServedHmi(data_dir, port)
    s.thread.start()
    try:
        assert s.ready.wait(20), "the in-process HMI did not start"
        yield s
    finally:
        s.loop.call_soon_threadsafe(s.stop.set)
        s.thread.join(20)


@pytest.fixture
def served(tmp_path) -> Iterator[_ServedHmi]:
    with serving(tmp_path) as s:
        yield s


def test_a_parts_detail_page_shows_its_captures_and_defects(served, browser):
    page = log_in(browser, served.url, "olga")
    expect(page.get_by_test_id("last-verdict")).to_have_text("NOK")
    expect(page.locator("#last-captures img")).to_have_count(2)  # the store's part, serial 12
    drawn(page, "last-drawing")  # the emblem's top view, its one defect marked
    expect(page.get_by_test_id("recipe")).to_have_text("1 emblem-demo v1")
    shot(page, "overview-last-part-nok")
    page.goto(served.url + "/results")
    page.get_by_test_id("filter-verdict").select_option("NOK")
    page.locator("#filters button").click()
    expect(page.get_by_test_id("result-row")).to_have_count(1)
    page.get_by_test_id("result-row").locator("a").click()
    expect(page.get_by_test_id("part-verdict")).to_have_text("NOK")
    imgs = page.locator("#part-captures img")
    expect(imgs).to_have_count(2)
    page.wait_for_function(
        "() => [...document.querySelectorAll('#part-captures img')].every(i => i.naturalWidth > 0)"
    )
    expect(page.locator("#part-defects tr")).to_have_count(1)
    drawn(page, "part-drawing")
    src = page.get_by_test_id("part-drawing").get_attribute("src")
    svg = page.request.get(served.url + src).text()
    assert 'class="part"' in svg and re.findall(r'data-n="(\d+)"', svg) == ["1"]
    assert "top view of emblem.ply" in svg
    shot(page, "part-detail")
    csv = page.request.get(served.url + "/api/parts.csv")
    assert csv.status == 200 and len(csv.text().splitlines()) == 3
    page.context.close()


def test_the_page_reconnects_by_itself_after_the_controller_restarts(tmp_path, browser):
    with serving(tmp_path) as first:
        url, port = first.url, int(first.url.rsplit(":", 1)[1])
        page = log_in(browser, url, "olga")
        expect(page.get_by_test_id("packml-state")).to_have_text("EXECUTE")
        expect(page.locator("#conn")).to_have_text("live")
    expect(page.locator("#conn")).to_contain_text("connection lost")
    with serving(tmp_path, port):  # the controller is back on the same address
        # its sessions died with it: the page goes to the login page by itself
        expect(page).to_have_url(url + "/login")
        page.get_by_test_id("login-username").fill("olga")
        page.get_by_test_id("login-password").fill(PASSWORD)
        page.get_by_test_id("login-submit").click()
        expect(page.get_by_test_id("packml-state")).to_have_text("EXECUTE")
        expect(page.locator("#conn")).to_have_text("live")
    page.context.close()


def test_a_protective_stop_says_what_to_do_and_only_an_engineer_may_unlock(served, browser):
    from cell.status import AlarmCode

    page = log_in(browser, served.url, "olga")
    panel = page.get_by_test_id("protective-stop")
    expect(panel).to_be_hidden()
    status = served.controller.status
    served.loop.call_soon_threadsafe(
        status.raise_alarm, AlarmCode.ROBOT_PROTECTIVE_STOP, "robot protective stop"
    )
    expect(panel).to_be_visible()
    expect(panel).to_contain_text("Nothing")
    expect(page.get_by_test_id("robot-unlock")).to_be_disabled()  # an operator's page
    expect(page.get_by_test_id("alarm-banner")).to_contain_text("ROBOT_PROTECTIVE_STOP")
    shot(page, "overview-protective-stop")
    page.context.close()


def test_the_alarm_history_is_still_there_after_a_restart(tmp_path, browser):
    """Raise an alarm, acknowledge it on the page, clear it; restart controller and HMI on the
    same data folder: the history shows it with who acknowledged, searchable; an alarm the old
    run left active is closed as 'controller restarted', still waiting for its acknowledgement."""
    from cell.status import AlarmCode

    with serving(tmp_path) as first:
        page = log_in(browser, first.url, "olga")
        status = first.controller.status
        first.call(status.raise_alarm, AlarmCode.DOOR_OPEN, "door opened while running")
        first.call(status.raise_alarm, AlarmCode.PART_LEFT, "part 12 left the cell")
        row = page.get_by_test_id("alarm-list").locator("tr[data-alarm=DOOR_OPEN]")
        row.get_by_test_id("alarm-ack").click()
        expect(row).to_contain_text("olga")
        first.call(status.reset_alarms, {AlarmCode.PART_LEFT})  # the door closed; the part not
        expect(row).to_have_count(0)
        page.context.close()
    with serving(tmp_path) as again:  # a new controller and HMI, the same DATA/alarms.sqlite
        page = log_in(browser, again.url, "olga")
        left = page.get_by_test_id("alarm-list").locator("tr[data-alarm=PART_LEFT]")
        expect(left).to_contain_text("cleared unack")  # ended with its controller, not seen
        page.goto(again.url + "/alarms")
        history = page.get_by_test_id("alarm-history")
        door = history.locator("tr[data-alarm=DOOR_OPEN]")
        expect(door).to_contain_text("olga")
        expect(door).to_contain_text("closed")
        expect(history.locator("tr[data-alarm=PART_LEFT]")).to_contain_text("controller restarted")
        page.get_by_test_id("alarm-search").fill("olga")
        page.get_by_test_id("alarm-state").select_option("cleared_ack")
        page.get_by_test_id("alarm-search-submit").click()
        expect(history.get_by_test_id("history-row")).to_have_count(1)
        expect(history.get_by_test_id("history-row")).to_contain_text("DOOR_OPEN")
        page.get_by_test_id("alarm-search").fill("")
        page.get_by_test_id("alarm-state").select_option("")
        page.get_by_test_id("alarm-search-submit").click()
        expect(history.get_by_test_id("history-row")).to_have_count(2)
        shot(page, "alarms-history-after-restart")
        page.context.close()


def test_interlocks_without_a_plc_reading_are_not_available(served, browser):
    page = log_in(browser, served.url, "olga")
    expect(page.get_by_test_id("interlock-door")).to_have_text("CLOSED")
    served.plc.down = True
    served.call(served.controller.scan)
    for name in ("interlock-estop", "interlock-door"):
        expect(page.get_by_test_id(name)).to_have_text("NOT AVAILABLE")  # never shown as OK
    expect(page.get_by_test_id("link-plc")).to_contain_text("DOWN")
    page.context.close()


def test_an_admin_manages_users_and_others_are_refused_the_page(cell_run, browser):
    base = cell_run["hmi"]
    page = log_in(browser, base, "olga")
    expect(page.locator("#nav-users")).to_be_hidden()
    assert page.goto(base + "/users").status == 403
    page.context.close()
    page = log_in(browser, base, "ada")
    page.locator("#nav-users").click()
    expect(page).to_have_url(base + "/users")
    rows = page.get_by_test_id("user-row")
    expect(rows).to_have_count(3)
    page.get_by_test_id("user-name").fill("max")
    page.get_by_test_id("user-role").select_option("operator")
    page.get_by_test_id("user-password").fill("max-shift-2")
    page.get_by_test_id("user-add").click()
    expect(page.get_by_test_id("users-msg")).to_have_text("max added (operator)")
    expect(rows).to_have_count(4)
    maxrow = page.locator("tr[data-user=max]")
    maxrow.get_by_test_id("user-toggle").click()
    expect(maxrow).to_contain_text("DISABLED")
    expect(page.locator("tr[data-user=ada]").get_by_test_id("user-toggle")).to_be_disabled()
    shot(page, "users")
    refused = page.request.post(
        base + "/api/login", data={"username": "max", "password": "max-shift-2"}
    )
    assert refused.status == 401  # disabled
    maxrow.get_by_test_id("user-toggle").click()
    expect(maxrow).to_contain_text("enabled")
    page.get_by_test_id("reset-name").select_option("max")
    page.get_by_test_id("reset-submit").click()  # no password given: one is made, shown once
    msg = page.get_by_test_id("users-msg")
    expect(msg).to_contain_text("new password for max")
    made = re.search(r"max: (\S+) \(shown once\)", msg.inner_text()).group(1)
    page.context.close()
    other = browser.new_context()
    ok = other.request.post(base + "/api/login", data={"username": "max", "password": made})
    assert ok.status == 200 and ok.json()["role"] == "operator"
    other.close()
    page = log_in(browser, base, "erik")
    assert page.goto(base + "/users").status == 403  # an engineer neither
    page.goto(base + "/audit")
    log = page.get_by_test_id("audit-list")
    for action in ("user_add", "user_disable", "user_enable", "user_password_reset"):
        expect(log).to_contain_text(action)
    assert made not in log.inner_text()
    page.context.close()
