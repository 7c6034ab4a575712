"""Recipe authoring in a real Chromium (Debian's package, driven by Playwright) against ``cell run
--hmi`` on the backbone cell (PLC and screen twins on the real wire). An engineer takes the
emblem from its mesh to an activated recipe in the browser alone: upload, plan (a coarse grid and
a low coverage target keep it short), edit one capture, save, teach a few parts on the simulated
cell (``cell teach`` spawns its twins), activate; what the page saved passes ``cell recipe
check`` with its golden data. An operator gets 403; a bad mesh and a bad edit are refused with
the reason. ``HMI_SCREENSHOTS=DIR`` saves the pages as PNGs (docs/hmi/authoring-*.png)."""

from __future__ import annotations

import json
import os
import re
import signal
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
EMBLEM = ROOT / "recipes" / "parts" / "emblem.ply"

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
TEACH_MS = 420_000  # the simulated cell's start and a few rendered parts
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
    data = yaml.safe_load((ROOT / "cell" / "data" / "backbone-cell.yaml").read_text())
    data["recipes_dir"] = str(ROOT / "recipes")
    data["data_dir"] = str(tmp / "data")
    data["devices"]["plc"]["twin"]["args"] = ["--parts", "0"]
    config = tmp / "cell.yaml"
    config.write_text(yaml.safe_dump(data))
    users = UserStore.in_data_dir(tmp / "data")
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.add("erik", Role.ENGINEER, PASSWORD)
    cmd = [sys.executable, "-m", "cell", "run", "--config", str(config)]
    cmd += ["--operator-port", "0", "--hmi", "127.0.0.1:0"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT
    )
    assert proc.stdout is not None
    try:
        first = json.loads(proc.stdout.readline())
        first["data_dir"] = tmp / "data"
        yield first
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()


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


@pytest.mark.timeout(900)  # plan, teach on the simulated cell, on a shared 2-core machine
def test_an_engineer_takes_the_emblem_from_mesh_to_an_active_recipe(cell_run, browser):
    base, data = cell_run["hmi"], Path(cell_run["data_dir"])
    page = log_in(browser, base, "erik")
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
    page.get_by_test_id("recipe-activate").click()
    expect(page.get_by_test_id("activate-msg")).to_contain_text("emblem v1 is active")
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
        [sys.executable, "-m", "cell", "recipe", "check", "--data", str(data), str(v1)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert check.returncode == 0, check.stdout + check.stderr
    assert "golden data ok" in check.stdout
