"""The operator HMI in a real Chromium (Debian's package, driven by Playwright) on an in-process
HMI over a results store, no cell: a part's detail page with its captures and defects, the page
reconnecting after the controller restarts, the protective-stop panel, the alarm history after a
restart, interlocks without a PLC reading. Helpers and the browser fixture:
hil_tests/test_hmi_browser.py (``cell run --hmi`` on the backbone cell)."""

from __future__ import annotations

import asyncio
import contextlib
import re
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_hmi_browser import PASSWORD, ROOT, drawn, expect, log_in, pytestmark, shot  # noqa: F401 (pytestmark: the same marks)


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
