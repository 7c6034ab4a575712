"""Benchmark (not a test): how fast a state change reaches an open page, and what open pages cost
the scan loop. ``python -m cell.hmi.bench [--changes 60] [--pages 10] [--seconds 6]``

A controller scanning every 50 ms on a loopback PLC image (no line, no parts) serves the HMI in
a thread's event loop; Debian's Chromium (Playwright) opens the overview. Hold and unhold are
requested in turn; the page records, with a MutationObserver, when ``packml-state`` shows each
state, and the status store's subscriber when the store changed: the difference is store to
page. Command to page adds the wait for the next scan. Then the scan period (between PLC reads)
with no page open and with ``--pages`` pages open, under the same hold/unhold load. Targets
(issue 17): store to page p95 <= 250 ms (aim 100 ms); ten pages raise the scan p95 by <= 10 %.
Everything runs on this machine: the browsers share its cores with the controller.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import secrets
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cell.clock import MonotonicClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.cycle import Outcome, PartInfo
from cell.hal import PlcInputs, PlcOutputs
from cell.hmi.server import HmiServer
from cell.hmi.users import Role, UserStore
from cell.hmi.view import DeviceInfo
from cell.packml import Command, State
from cell.status import CellStatus, StatusSnapshot, Verdict

CHROMIUM = "/usr/bin/chromium"
_OBSERVE = """() => {
  window.__seen = [];
  const target = document.querySelector('[data-testid=packml-state]');
  new MutationObserver(() => window.__seen.push([Date.now() / 1000, target.textContent]))
    .observe(target, {childList: true, characterData: true, subtree: true});
}"""


class _LoopbackPlc:
    """A PLC image with the door closed and the e-stop chain ok that never presents a part;
    records when the controller reads it (one read per scan)."""

    name = "plc"

    def __init__(self) -> None:
        self.beat = 0
        self.reads: list[float] = []

    async def connect(self) -> None: ...
    async def close(self) -> None: ...

    async def read_inputs(self) -> PlcInputs:
        self.reads.append(time.monotonic())
        self.beat += 1
        return PlcInputs(False, False, True, True, False, False, 1, 0, self.beat)

    async def write_outputs(self, outputs: PlcOutputs) -> None: ...


class _NoParts:
    async def inspect(self, part: PartInfo) -> Outcome:
        return Outcome(Verdict.INCOMPLETE, "benchmark")


@dataclass
class _Cell:
    data_dir: Path
    password: str = field(default_factory=lambda: secrets.token_urlsafe(12))
    loop: asyncio.AbstractEventLoop = field(default_factory=asyncio.new_event_loop)
    ready: threading.Event = field(default_factory=threading.Event)
    changes: list[tuple[float, str]] = field(default_factory=list)
    plc: _LoopbackPlc = field(default_factory=_LoopbackPlc)
    url: str = ""
    controller: CellController | None = None

    def serve(self) -> None:
        self.loop.run_until_complete(self._main())
        self.loop.close()

    async def _main(self) -> None:
        UserStore.in_data_dir(self.data_dir).add("bench", Role.OPERATOR, self.password)
        status = CellStatus()
        ctl = CellController(
            self.plc, _NoParts(), status, MonotonicClock(), CellSettings(scan_period_s=0.05)
        )
        self.controller = ctl
        last = [status.snapshot().state]

        def on_change(snap: StatusSnapshot) -> None:
            if snap.state != last[0]:
                last[0] = snap.state
                self.changes.append((time.time(), snap.state.name))

        status.subscribe(on_change)
        devices = [DeviceInfo("plc", "modbus", True)]
        hmi = HmiServer(ctl, self.data_dir, devices, cell_name="bench")
        await hmi.start()
        self.url = hmi.url
        run = asyncio.create_task(ctl.run())
        self.ready.set()
        try:
            await run
        finally:
            await hmi.close()

    def request(self, command: Command) -> float:
        assert self.controller is not None
        t = time.time()
        self.loop.call_soon_threadsafe(self.controller.request, command, "bench")
        return t

    def state(self) -> State:
        assert self.controller is not None
        return self.controller.packml.state

    def stop(self) -> None:
        if self.controller is not None:
            self.loop.call_soon_threadsafe(self.controller.shutdown)


def _wait_state(cell: _Cell, state: State, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while cell.state() is not state:
        if time.monotonic() > deadline:
            raise RuntimeError(f"the controller did not reach {state.name}")
        time.sleep(0.005)


def _toggle(cell: _Cell, n: int, spacing_s: float) -> list[tuple[float, str]]:
    """Hold and unhold in turn ``n`` times; returns (request time, expected final state)."""
    sent = []
    for i in range(n):
        hold = i % 2 == 0
        t = cell.request(Command.HOLD if hold else Command.UNHOLD)
        _wait_state(cell, State.HELD if hold else State.EXECUTE)
        sent.append((t, "HELD" if hold else "EXECUTE"))
        time.sleep(spacing_s)
    return sent


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * len(ordered)) - 1))]


def _row(name: str, values_s: list[float]) -> str:
    ms = [v * 1000 for v in values_s]
    return (
        f"{name:<44} {len(ms):>5} {statistics.median(ms):>8.1f} {_pct(ms, 0.95):>8.1f}"
        f" {max(ms):>8.1f}"
    )


def _scan_periods(cell: _Cell, seconds: float) -> list[float]:
    start = len(cell.plc.reads)
    end_at = time.monotonic() + seconds
    i = 0
    while time.monotonic() < end_at:
        hold = i % 2 == 0
        cell.request(Command.HOLD if hold else Command.UNHOLD)
        _wait_state(cell, State.HELD if hold else State.EXECUTE)
        time.sleep(0.1)
        i += 1
    if cell.state() is State.HELD:
        cell.request(Command.UNHOLD)
        _wait_state(cell, State.EXECUTE)
    reads = cell.plc.reads[start:]
    return [b - a for a, b in itertools.pairwise(reads)]


async def _sse_clients(url: str, password: str, n: int) -> None:
    """``n`` event-stream readers, each with its own session, reading until killed (run in a
    process of its own so that only the server's side of the cost lands on the controller)."""
    import aiohttp

    async def reader(http: aiohttp.ClientSession, ready: asyncio.Event) -> None:
        r = await http.post(url + "/api/login", json={"username": "bench", "password": password})
        r.raise_for_status()
        async with http.get(url + "/api/events") as events:
            ready.set()
            async for _ in events.content:
                pass

    sessions = [aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) for _ in range(n)]
    readies = [asyncio.Event() for _ in range(n)]
    tasks = [asyncio.create_task(reader(h, e)) for h, e in zip(sessions, readies, strict=True)]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in readies)), 60)
    print("ready", flush=True)
    try:
        await asyncio.gather(*tasks)
    finally:
        for h in sessions:
            await h.close()


def _scan_periods_with_clients(cell: _Cell, n: int, seconds: float) -> list[float]:
    import subprocess

    cmd = [sys.executable, "-m", "cell.hmi.bench", "--sse-clients", cell.url, str(n)]
    child = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdin is not None and child.stdout is not None
        child.stdin.write(cell.password + "\n")
        child.stdin.close()
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the event-stream clients did not start")
        return _scan_periods(cell, seconds)
    finally:
        child.terminate()
        child.wait(10)
        if child.stdout is not None:
            child.stdout.close()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--sse-clients"]:  # the child of _scan_periods_with_clients
        password = sys.stdin.readline().strip()
        with contextlib.suppress(KeyboardInterrupt):
            asyncio.run(_sse_clients(argv[1], password, int(argv[2])))
        return 0
    ap = argparse.ArgumentParser(prog="python -m cell.hmi.bench", description=__doc__)
    ap.add_argument("--changes", type=int, default=60, help="hold/unhold commands to time")
    ap.add_argument("--pages", type=int, default=10, help="pages open for the scan-period run")
    ap.add_argument("--seconds", type=float, default=6.0, help="length of each scan-period run")
    args = ap.parse_args(argv)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("python -m cell.hmi.bench: needs playwright (the dev extras)", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).exists():
        print(
            f"python -m cell.hmi.bench: needs {CHROMIUM} (apt-get install chromium)",
            file=sys.stderr,
        )
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        cell = _Cell(Path(tmp))
        thread = threading.Thread(target=cell.serve, daemon=True)
        thread.start()
        if not cell.ready.wait(20):
            print("python -m cell.hmi.bench: the HMI did not start", file=sys.stderr)
            return 1
        try:
            result = _measure(cell, args, sync_playwright)
        finally:
            cell.stop()
            thread.join(10)
    print(result)
    return 0


def _measure(cell: _Cell, args: argparse.Namespace, sync_playwright: Any) -> str:
    cell.request(Command.RESET)
    _wait_state(cell, State.IDLE)
    cell.request(Command.START)
    _wait_state(cell, State.EXECUTE)
    base_periods = _scan_periods(cell, args.seconds)
    sse_periods = _scan_periods_with_clients(cell, args.pages, args.seconds)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"], headless=True)
        pages: list[Any] = []
        for _ in range(max(1, args.pages)):
            # A context each: a browser keeps at most 6 HTTP/1.1 connections to one host, and
            # every open page holds one for its event stream.
            page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
            page.goto(cell.url + "/login")
            page.get_by_test_id("login-username").fill("bench")
            page.get_by_test_id("login-password").fill(cell.password)
            page.get_by_test_id("login-submit").click()
            page.wait_for_url(cell.url + "/")
            page.locator("[data-testid=packml-state]", has_text="EXECUTE").wait_for()
            pages.append(page)
        loaded_periods = _scan_periods(cell, args.seconds)
        for page in pages[1:]:
            page.close()
        page = pages[0]
        page.evaluate(_OBSERVE)
        first_change = len(cell.changes)
        sent = _toggle(cell, args.changes, spacing_s=0.15)
        time.sleep(0.5)
        seen: list[tuple[float, str]] = page.evaluate("() => window.__seen")
        browser.close()
    store_to_page, command_to_page = [], []
    for t_req, final in sent:
        t_store = next(t for t, s in cell.changes[first_change:] if s == final and t >= t_req)
        t_page = next((t for t, s in seen if s == final and t >= t_store - 0.002), None)
        if t_page is None:
            continue
        store_to_page.append(max(0.0, t_page - t_store))
        command_to_page.append(t_page - t_req)
    head = f"{'':<44} {'n':>5} {'p50 ms':>8} {'p95 ms':>8} {'max ms':>8}"
    base95, loaded95 = _pct(base_periods, 0.95), _pct(loaded_periods, 0.95)
    sse95 = _pct(sse_periods, 0.95)
    lines = [
        head,
        _row("state change: store -> page", store_to_page),
        _row("state change: command -> page", command_to_page),
        _row("scan period, no page open", base_periods),
        _row(f"scan period, {args.pages} event streams (no browser)", sse_periods),
        _row(f"scan period, {len(pages)} Chromium pages open", loaded_periods),
        f"scan period p95: {base95 * 1000:.1f} ms; with {args.pages} streams "
        f"{sse95 * 1000:.1f} ms ({100 * (sse95 / base95 - 1):+.1f} %); with {len(pages)} pages "
        f"{loaded95 * 1000:.1f} ms ({100 * (loaded95 / base95 - 1):+.1f} %, the browsers on "
        "this machine's cores)",
        "targets: store -> page p95 <= 250 ms; ten pages raise the scan p95 by <= 10 %",
        f"missed: {len(sent) - len(store_to_page)} of {len(sent)} changes not seen by the page",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
