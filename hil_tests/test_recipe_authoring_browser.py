"""Recipe authoring in a real Chromium (Debian's package, driven by Playwright) against ``cell run
--hmi`` on the full simulated cell (PLC, screen and robot twins on the real wire, the camera twin
in the cell; the robot twin on 127.0.0.88 of its own). An engineer takes the emblem from its mesh
to an activated recipe in the browser alone: upload, plan (a coarse grid and a low coverage
target keep it short), edit one capture (the unsaved draft survives a reload), save, teach a few
parts through the running cell's controller, confirm its coverage by render on a few faces,
activate on the running cell; the next part the PLC
asks for with that recipe id runs the saved version, and what the page saved passes ``cell
recipe check`` with its golden data. An operator gets 403 and no Recipes link; a bad mesh and a
bad edit are refused with the reason. ``HMI_SCREENSHOTS=DIR`` saves the pages as PNGs
(docs/hmi/authoring-*.png)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
PASSWORD = "line-shift-1"
CELL = [sys.executable, "-m", "cell"]
SHOTS = os.environ.get("HMI_SCREENSHOTS")
EMBLEM = ROOT / "recipes" / "parts" / "emblem.ply"
ROBOT_HOST = "127.0.0.88"  # the robot twin's ports are fixed: an address of this test's own
RID = 13998  # the PLC's recipe number of the emblem (the sim cell's recipe has it too)
PART_S = 420  # one part of the saved recipe on the simulated cell, on a shared 2-core machine

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]
sync_api = pytest.importorskip("playwright.sync_api")
expect = sync_api.expect
WAIT_MS = 20_000
expect.set_options(timeout=WAIT_MS)
PLAN_MS = 240_000  # a coarse plan on a shared 2-core machine
TAUGHT = """() => /taught 2 parts|the cell: |failed/.test(
  document.querySelector('[data-testid=teach-msg]').textContent)"""
PREVIEW_MS = 180_000  # the camera twin starts in its own process
TEACH_MS = 600_000  # a few rendered parts through the running cell
CONFIRM_MS = 300_000  # a few faces rendered beside the running cell
CONFIRMED = """() => /render-confirmed|failed|cancelled/.test(
  document.querySelector('[data-testid=coverage-confirm-msg]').textContent)"""
ENDED = """() => /%$/.test(document.querySelector('[data-testid=plan-coverage]').textContent)
  || /failed|cancelled/.test(document.querySelector('[data-testid=plan-msg]').textContent)"""


def shot(page, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / f"authoring-{name}.png"), full_page=True)


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory) -> Iterator[dict]:
    from cell.hmi import Role, UserStore

    tmp = tmp_path_factory.mktemp("authoring")
    data = yaml.safe_load((ROOT / "cell" / "data" / "sim-cell.yaml").read_text())
    data["recipes"] = [str(ROOT / "recipes" / "emblem-interlaced-xy.yaml")]
    data["data_dir"] = str(tmp / "data")
    plc_args = ["--recipe-id", str(RID), "--index-s", "0.5", "--parts", "0"]
    data["devices"]["plc"]["twin"]["args"] = plc_args
    data["devices"]["robot"]["host"] = ROBOT_HOST
    config = tmp / "cell.yaml"
    config.write_text(yaml.safe_dump(data))
    users = UserStore.in_data_dir(tmp / "data")
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.add("erik", Role.ENGINEER, PASSWORD)
    cmd = [sys.executable, "-m", "cell", "run", "--config", str(config)]
    cmd += ["--operator-port", "0", "--hmi", "127.0.0.1:0"]
    log = open(tmp / "cell-run.log", "wb")  # noqa: SIM115 (the process writes it until the end)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True, cwd=ROOT)
    assert proc.stdout is not None
    try:
        line = proc.stdout.readline()
        assert line, f"cell run ended: {(tmp / 'cell-run.log').read_text()[-2000:]}"
        first = json.loads(line)
        first["data_dir"] = tmp / "data"
        first["config"] = config
        first["log"] = tmp / "cell-run.log"
        yield first
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()
        log.close()


def log_in(browser, base: str, user: str):
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    page.goto(base + "/login")
    page.get_by_test_id("login-username").fill(user)
    page.get_by_test_id("login-password").fill(PASSWORD)
    page.get_by_test_id("login-submit").click()
    expect(page).to_have_url(base + "/")
    return page


def test_an_operator_gets_403(cell_run, browser):
    base = cell_run["hmi"]
    page = log_in(browser, base, "olga")
    expect(page.locator("#nav-recipes")).to_be_hidden()  # no link to a page it may not open
    assert page.goto(base + "/recipes").status == 403
    assert page.request.get(base + "/api/authoring/recipes").status == 403


def test_a_bad_mesh_is_refused_with_the_reason(cell_run, browser, tmp_path):
    base = cell_run["hmi"]
    page = log_in(browser, base, "erik")
    page.goto(base + "/recipes")
    expect(page.locator("body")).to_have_attribute("data-ready", "1")
    page.get_by_test_id("recipe-new").click()
    bad = tmp_path / "bracket.stl"
    bad.write_bytes(b"solid bracket\n  facet normal 0 0 1\n  nonsense\nendsolid\n")
    page.get_by_test_id("mesh-upload").set_input_files(str(bad))
    msg = page.get_by_test_id("mesh-msg")
    expect(msg).to_contain_text("bracket.stl:")
    expect(msg).to_have_class(re.compile(r"\berr\b"))
    shot(page, "bad-mesh")
    recipes = Path(cell_run["data_dir"]) / "recipes"
    assert not (recipes / "bracket").exists()
    assert not any((recipes / ".uploads").glob("*")) if (recipes / ".uploads").is_dir() else True


def log_tail(path: Path, lines: int = 30) -> str:
    """What ``cell run`` logged that explains a failure: its warnings and errors (an alarm's
    cause, why the cell aborted), then its last lines."""
    text = path.read_text(errors="replace").splitlines() if path.is_file() else []
    said = [x for x in text if " ERROR " in x or " WARNING " in x]
    return "\n".join([*said[-lines:], "--- its last lines:", *text[-lines // 3 :]])


@pytest.mark.timeout(1800)  # plan, teach, one part on the simulated cell, shared 2 cores
def test_an_engineer_takes_the_emblem_from_mesh_to_an_active_recipe(cell_run, browser):
    try:
        mesh_to_active_recipe(cell_run, browser)
    except Exception as exc:  # the cell's own account beside the page's (H1: why it ABORTED)
        tail = log_tail(Path(cell_run["log"]))
        raise AssertionError(f"{exc}\n--- cell run's log (tail):\n{tail}") from exc


def mesh_to_active_recipe(cell_run: dict, browser) -> None:
    base, data = cell_run["hmi"], Path(cell_run["data_dir"])
    page = log_in(browser, base, "erik")
    expect(page.locator("#nav-recipes")).to_be_visible()
    page.goto(base + "/recipes")
    expect(page.locator("body")).to_have_attribute("data-ready", "1")
    page.get_by_test_id("recipe-new").click()
    page.get_by_test_id("mesh-upload").set_input_files(str(EMBLEM))
    expect(page.get_by_test_id("mesh-msg")).to_contain_text("emblem.ply: 6520 faces")
    page.get_by_test_id("recipe-name").fill("emblem")
    page.get_by_test_id("recipe-id").fill("13998")  # the PLC's recipe number of the emblem
    page.get_by_test_id("recipe-material").select_option("metal")
    page.get_by_test_id("recipe-pattern").select_option("interlaced-xy")
    rules = page.get_by_test_id("recipe-admissibility").locator("option").all_inner_texts()
    if "study" in rules:  # the study's lookup: the quick rule (the physics one renders faces)
        page.get_by_test_id("recipe-admissibility").select_option("study")
    # the lighting layout: today's tool projector from recipes/layouts/ (cell plan --layout);
    # one with eight sources is offered with the reason, not to be chosen
    layout = page.get_by_test_id("recipe-layout")
    expect(layout.locator("option[value=ring-projectors]")).to_be_disabled()
    layout.select_option("tool-projector")
    page.get_by_test_id("plan-coverage-target").fill("30")  # a few captures: a short teach
    page.get_by_test_id("plan-step").fill("30")
    page.get_by_test_id("plan-limit").fill("60")
    shot(page, "new")
    page.get_by_test_id("plan-run").click()
    expect(page.get_by_test_id("plan-cancel")).to_be_enabled()
    coverage = page.get_by_test_id("plan-coverage")
    page.wait_for_function(ENDED, timeout=PLAN_MS)  # done, or failed saying why
    assert "failed" not in page.get_by_test_id("plan-msg").inner_text()
    expect(coverage).to_have_text(re.compile(r"^\d+\.\d\d %$"))
    assert float(coverage.inner_text().split()[0]) >= 30.0
    expect(page.get_by_test_id("plan-progress")).to_have_attribute("value", "1")
    rows = page.get_by_test_id("capture-row")
    expect(page.get_by_test_id("check-verdict")).to_contain_text("Would run", timeout=60_000)
    assert rows.count() >= 1
    shot(page, "plan")

    # a bad edit is refused at its field, and Save with it
    yaw = rows.nth(0).get_by_test_id("capture-yaw_deg")
    planned_yaw = yaw.input_value()
    yaw.fill("120")
    yaw.dispatch_event("change")
    problem = page.get_by_test_id("check-problem").first
    expect(problem).to_contain_text("captures[0].yaw_deg: expected a number in [-90.0, 90.0]")
    expect(yaw).to_have_class(re.compile(r"\binvalid\b"))
    expect(page.get_by_test_id("recipe-save")).to_be_disabled()
    shot(page, "bad-edit")
    yaw.fill(planned_yaw)
    yaw.dispatch_event("change")
    # the edit that stays: capture 0's exposure
    exposure = rows.nth(0).get_by_test_id("capture-exposure_us")
    exposure.fill("12000")
    exposure.dispatch_event("change")
    expect(page.get_by_test_id("check-verdict")).to_contain_text("Would run", timeout=60_000)
    # the unsaved draft survives a reload (kept in this browser for this user)
    page.reload()
    expect(page.locator("body")).to_have_attribute("data-ready", "1")
    expect(page.get_by_test_id("draft-text")).to_contain_text("unsaved draft of emblem")
    rows = page.get_by_test_id("capture-row")
    expect(rows.nth(0).get_by_test_id("capture-exposure_us")).to_have_value("12000")
    expect(page.get_by_test_id("check-verdict")).to_contain_text("Would run", timeout=60_000)
    expect(page.get_by_test_id("recipe-save")).to_be_enabled()
    page.get_by_test_id("save-note").fill("capture 0 exposure 12 ms")
    page.get_by_test_id("recipe-save").click()
    expect(page.get_by_test_id("recipe-version")).to_have_text("v1")
    expect(page.get_by_test_id("recipe-diff")).to_contain_text("+++ v1")
    saved = yaml.safe_load((data / "recipes" / "emblem" / "v1.yaml").read_text())
    assert saved["captures"][0]["exposure_us"] == 12000 and saved["id"] == 13998
    assert saved["part"]["mesh"] == "parts/emblem.ply"
    shot(page, "saved")
    # the camera twin's render of capture 0 of the saved version, beside its sensor region
    rows.nth(0).get_by_test_id("capture-preview-button").click()
    caption = page.get_by_test_id("preview-caption")
    expect(caption).to_contain_text("sensor region x", timeout=PREVIEW_MS)
    expect(caption).to_contain_text("exposure 12000 us")
    shot(page, "preview")

    page.get_by_test_id("teach-parts").fill("2")
    page.get_by_test_id("recipe-teach").click()
    page.wait_for_function(TAUGHT, timeout=TEACH_MS)  # taught, or the cell said why not
    expect(page.get_by_test_id("teach-msg")).to_contain_text("taught 2 parts")
    row = page.locator('[data-testid=recipe-row][data-recipe=emblem][data-version="1"]')
    expect(row).to_contain_text("taught (2 parts")
    # confirm by render (cell diag coverage-sample) on a few faces: beside the planner's claim
    page.get_by_test_id("coverage-confirm-faces").fill("8")
    page.get_by_test_id("coverage-confirm").click()
    page.wait_for_function(CONFIRMED, timeout=CONFIRM_MS)
    expect(page.get_by_test_id("coverage-confirm-msg")).to_contain_text("render-confirmed")
    expect(page.get_by_test_id("plan-coverage")).to_have_text(
        re.compile(r"^\d+\.\d\d % · render-confirmed \d+\.\d % ± \d+\.\d \(8 faces\)$")
    )
    assert (
        json.loads((data / "recipes" / "emblem" / "v1.confirm.json").read_text())["faces_rendered"]
        == 8
    )
    shot(page, "confirmed")
    page.get_by_test_id("recipe-activate").click()
    msg = page.get_by_test_id("activate-msg")
    expect(msg).to_contain_text("emblem v1 is active on the running cell", timeout=60_000)
    expect(row).to_contain_text("ACTIVE")
    shot(page, "active")
    assert json.loads((data / "recipes" / "active.json").read_text()) == {"emblem": 1}
    audit = [json.loads(x) for x in (data / "audit.log").read_text().splitlines()]
    assert [e["action"] for e in audit if e["action"].startswith("recipe_activate")] == [
        "recipe_activate"
    ]
    # what the page saved runs on the cell: its dry run, golden data included, passes
    v1 = data / "recipes" / "emblem" / "v1.yaml"
    check = subprocess.run(
        [
            *CELL,
            "recipe",
            "check",
            "--data",
            str(data),
            "--config",
            str(cell_run["config"]),
            str(v1),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert check.returncode == 0, check.stdout + check.stderr
    assert "golden data ok" in check.stdout

    # the running cell runs it: the next part the PLC asks for with this id is emblem v1
    page.goto(base + "/")
    expect(page.get_by_test_id("recipe")).to_have_text(f"{RID} emblem v1")
    serial = run_one_part(cell_run)
    from cell.results.store import ResultStore

    store = ResultStore(data / "store")
    store.open_for_reading()
    try:
        (row,) = [p for p in store.parts() if p.serial == serial]
    finally:
        store.close()
    assert (row.recipe_id, row.recipe_name, row.recipe_version) == (RID, "emblem", 1)
    assert "refused" not in (row.reason or "") and "unknown recipe" not in (row.reason or "")
    shot(page, "ran")


def run_one_part(cell_run: dict) -> int:
    """Feed one good part of the emblem through the PLC twin, start the cell over its operator
    port and wait for the part's result; returns its serial."""
    from cell.protocols.jsonlines import request

    serial = 61001
    plc = cell_run["twins"]["plc"]["control"]
    operator = cell_run["operator"]

    async def go() -> None:
        part = {"serial": serial, "recipe_id": RID, "truth": {"defects": []}}
        await request(plc, "feed", parts=[part])
        for name in ("reset", "start"):
            await request(operator, "command", name=name, by="test")
            await asyncio.sleep(1.0)
        for _ in range(PART_S * 2):
            status = (await request(operator, "status"))["status"]
            last = status.get("last_result") or {}
            if last.get("serial") == serial:
                return
            await asyncio.sleep(0.5)
        raise AssertionError(f"part {serial} got no result in {PART_S} s: {status}")

    # Playwright's sync API keeps an event loop running in this thread: the part in another
    with ThreadPoolExecutor(1) as pool:
        pool.submit(lambda: asyncio.run(go())).result()
    return serial
