"""The operator HMI in a real Chromium (Debian's package, driven by Playwright) against
``cell run --hmi`` on the backbone cell: the PLC and screen twins as their own processes on the
real wire (no camera or robot, so every part is INCOMPLETE). Log in, start the line, watch
verdicts arrive, acknowledge the alarm of an e-stop pressed on the PLC twin, an operator refused
an engineer's page, an admin managing users; and on an in-process HMI with a results store: a
part's drawing with its defects, the alarm history after a restart, interlocks without a PLC
reading. ``HMI_SCREENSHOTS=DIR`` saves each page as a PNG (docs/hmi/)."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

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
