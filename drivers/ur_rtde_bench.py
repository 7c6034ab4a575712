"""Faults against the ur-rtde driver, repeated: ``python -m drivers.ur_rtde_bench --runs 20``.

Starts ``cell twin robot`` on a loopback address (its own process, as ur-rtde needs), drives it
with :class:`drivers.ur_robot.UrRobot` and injects each fault while a move runs: an RTDE stall,
dropped connections, a controller restart, a protective stop, the program stopped from the
dashboard, and two faults of the worker process itself (a segfault, a hang). Each run checks that
the move ends with the right error within a bound (never a hang) and that the driver moves again
once the cause is gone, and prints one table: runs, right errors, moves after, worker crashes not
injected, hangs, time from the fault to the error (detect) and from the cause gone to the first
answer (back: for the faults that cost the worker, a fresh one started and connected; for a
protective stop, from the operator's unlock). The HIL tests (hil_tests/test_robot_faults_hil.py)
run each scenario once.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import select
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell.hal import DeviceDisconnected, DeviceError, DeviceTimeout, ProtectiveStop
from drivers.ur_robot import UrRobot

WORK = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
FAR = (0.8, -1.57, 1.57, -1.57, -1.57, 0.0)  # about 3 s at SLOW: long enough to fault mid-move
SLOW = 0.3
INTO_MOVE_S = 0.5
HANG_S = 60.0  # a call that has not ended by then counts as a hang
UNLOCK_DELAY_S = 1.0
DOWN_S = 1.0


class TwinRig:
    """``cell twin robot --host HOST`` in its own process, its control and dashboard ports."""

    def __init__(self, host: str, log_dir: Path | None = None) -> None:
        self.host = host
        log_dir = log_dir or Path(tempfile.mkdtemp(prefix="robot-twin-"))
        self._log = (log_dir / f"robot-twin-{host}.stderr").open("wb")
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cell",
                "twin",
                "robot",
                "--host",
                host,
                "--unlock-delay",
                str(UNLOCK_DELAY_S),
            ],
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
        )
        assert self.process.stdout is not None
        ready, _, _ = select.select([self.process.stdout], [], [], 30.0)
        if not ready:
            self.stop()
            raise RuntimeError(f"robot twin on {host} printed nothing in 30 s")
        self.info = json.loads(self.process.stdout.readline())

    def control(self, cmd: str, **args: Any) -> dict[str, Any]:
        host, port = str(self.info["control"]).rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5) as s:
            s.sendall((json.dumps({"cmd": cmd, **args}) + "\n").encode())
            with s.makefile() as f:
                answer = json.loads(f.readline())
        if not answer.get("ok"):
            raise RuntimeError(f"twin refused {cmd}: {answer}")
        return dict(answer)

    def dashboard(self, line: str) -> str:
        """One request on the dashboard port, as another client (the pendant's user) sends it."""
        with socket.create_connection((self.host, 29999), timeout=5) as s, s.makefile("rw") as f:
            f.readline()  # greeting
            f.write(line + "\n")
            f.flush()
            return f.readline().strip()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
        if self.process.stdout is not None:
            self.process.stdout.close()
        self._log.close()


@dataclass
class Run:
    fault: str
    error: BaseException | None  # what the faulted move raised (None: it finished)
    right: bool
    detect_s: float  # fault injected -> the move's error
    back_s: float  # cause gone -> the robot answers again (nan: it never did)
    moved_after: bool
    hung: bool
    crashes: int  # workers that died of a signal we did not send


def _drops_by_crash(robot: UrRobot, seen: list[str]) -> int:
    why = robot.last_drop or ""
    if why and why not in seen:
        seen.append(why)
    return sum("died of" in w for w in seen)


async def _answers_again(robot: UrRobot, tries: int = 30) -> bool:
    """The operator's reset: asks the robot until it answers (each try bounded by the driver's
    own deadlines; a try made while the cause is still there fails and is retried)."""
    for _ in range(tries):
        try:
            await asyncio.wait_for(robot.safety(), HANG_S)
            return True
        except DeviceError:
            await asyncio.sleep(0.2)
    return False


async def _move_again(robot: UrRobot, tries: int = 30) -> bool:
    """The operator's next start: moves until one finishes, retried as above."""
    for _ in range(tries):
        try:
            await asyncio.wait_for(robot.move_joints(WORK, 1.05, 1.4), HANG_S)
            return True
        except DeviceError:
            await asyncio.sleep(0.2)
    return False


async def run_fault(robot: UrRobot, rig: TwinRig, fault: str) -> Run:
    """One fault in the middle of a move, then the recovery. ``fault`` is a key of FAULTS."""
    inject, expected, clear = FAULTS[fault]
    seen: list[str] = []
    await _move_again(robot)
    task = asyncio.create_task(robot.move_joints(FAR, SLOW, 1.0))
    await asyncio.sleep(INTO_MOVE_S)
    t0 = time.monotonic()
    await inject(robot, rig)
    error: BaseException | None = None
    hung = False
    try:
        await asyncio.wait_for(task, HANG_S)
    except TimeoutError:
        hung = True
    except DeviceError as exc:
        error = exc
    detect = time.monotonic() - t0
    crashes = _drops_by_crash(robot, seen)
    gone_at = await clear(robot, rig, t0)
    answers = await _answers_again(robot)
    back = time.monotonic() - gone_at if answers else float("nan")
    moved = await _move_again(robot)
    crashes = _drops_by_crash(robot, seen)
    right = error is not None and expected(error)
    if fault == "worker_segfault":
        crashes -= 1  # the one we injected
    return Run(fault, error, right, detect, back, moved, hung, max(crashes, 0))


# ------------------------------------------------------------------------------ the faults


def _twin(cmd: str, **args: Any) -> Callable[[UrRobot, TwinRig], Awaitable[None]]:
    async def inject(_: UrRobot, rig: TwinRig) -> None:
        await asyncio.to_thread(rig.control, cmd, **args)

    return inject


async def _dashboard_stop(_: UrRobot, rig: TwinRig) -> None:
    answer = await asyncio.to_thread(rig.dashboard, "stop")
    assert answer == "Stopped", answer


def _signal(sig: signal.Signals) -> Callable[[UrRobot, TwinRig], Awaitable[None]]:
    async def inject(robot: UrRobot, _: TwinRig) -> None:
        pid = robot.worker_pid
        assert pid is not None
        os.kill(pid, sig)

    return inject


async def _now(_: UrRobot, __: TwinRig, t0: float) -> float:
    return time.monotonic()


async def _resume(_: UrRobot, rig: TwinRig, t0: float) -> float:
    await asyncio.to_thread(rig.control, "resume")
    return time.monotonic()


async def _ports_back(_: UrRobot, __: TwinRig, t0: float) -> float:
    return max(time.monotonic(), t0 + DOWN_S)


async def _unlock(robot: UrRobot, _: TwinRig, t0: float) -> float:
    await asyncio.sleep(UNLOCK_DELAY_S + 0.2)
    gone = time.monotonic()
    for _try in range(20):  # the twin refuses an unlock in its first second
        try:
            await robot.unlock_protective_stop()
            break
        except DeviceError:
            await asyncio.sleep(0.25)
    return gone


def _is(kind: type[DeviceError], text: str) -> Callable[[BaseException], bool]:
    return lambda e: type(e) is kind and text in str(e)


FAULTS: dict[
    str,
    tuple[
        Callable[[UrRobot, TwinRig], Awaitable[None]],
        Callable[[BaseException], bool],
        Callable[[UrRobot, TwinRig, float], Awaitable[float]],
    ],
] = {
    "stall": (_twin("stall"), _is(DeviceTimeout, "no RTDE data"), _resume),
    "drop": (_twin("drop"), _is(DeviceDisconnected, "link"), _now),
    "restart": (
        _twin("restart", down_s=DOWN_S),
        _is(DeviceDisconnected, "link"),
        _ports_back,
    ),
    "protective_stop": (_twin("protective_stop"), _is(ProtectiveStop, "protective stop"), _unlock),
    "dashboard_stop": (_dashboard_stop, _is(DeviceError, "control script stopped"), _now),
    "worker_segfault": (_signal(signal.SIGSEGV), _is(DeviceDisconnected, "SIGSEGV"), _now),
    "worker_hang": (_signal(signal.SIGSTOP), _is(DeviceTimeout, "no sign of life"), _now),
}


def make_robot(host: str) -> UrRobot:
    """The driver as the cell builds it, with deadlines short enough for a bench."""
    return UrRobot(host, timeout_s=5.0, move_timeout_s=30.0, connect_timeout_s=15.0, stale_s=2.0)


# ------------------------------------------------------------------------------- the table


def _fmt(values: list[float]) -> str:
    v = [x for x in values if x == x]
    if not v:
        return "-"
    return f"{statistics.median(v):.2f} / {max(v):.2f}"


def table(runs: list[Run]) -> str:
    lines = [
        "| fault | runs | right error | moved after | crashes | hangs | detect p50 / max [s] "
        "| back p50 / max [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for fault in FAULTS:
        rs = [r for r in runs if r.fault == fault]
        if not rs:
            continue
        lines.append(
            f"| {fault} | {len(rs)} | {sum(r.right for r in rs)} | {sum(r.moved_after for r in rs)} "
            f"| {sum(r.crashes for r in rs)} | {sum(r.hung for r in rs)} "
            f"| {_fmt([r.detect_s for r in rs])} | {_fmt([r.back_s for r in rs])} |"
        )
    return "\n".join(lines)


async def read_latency(robot: UrRobot, n: int = 100) -> str:
    """What a read costs through the worker: each waits for an RTDE package sent after it was
    asked for (one period at most: 8 ms at 125 Hz) plus the pipe's round trip."""
    times = []
    for _ in range(n):
        t = time.perf_counter()
        await robot.actual_pose()
        times.append((time.perf_counter() - t) * 1000)
        await asyncio.sleep(0.003)  # not in step with the stream
    times.sort()
    return (
        f"actual_pose() through the worker, {n} reads: p50 {statistics.median(times):.1f} ms, "
        f"p95 {times[int(0.95 * (n - 1))]:.1f} ms, max {times[-1]:.1f} ms "
        f"(RTDE at {robot.frequency_hz:.0f} Hz)"
    )


async def bench(host: str, faults: list[str], runs: int) -> list[Run]:
    rig = TwinRig(host)
    results: list[Run] = []
    try:
        async with make_robot(host) as robot:
            print(await read_latency(robot), flush=True)
            for i in range(runs):
                for fault in faults:
                    r = await run_fault(robot, rig, fault)
                    results.append(r)
                    print(
                        f"{i + 1:3d} {fault:16s} right={r.right} moved={r.moved_after} "
                        f"detect={r.detect_s:.2f}s back={r.back_s:.2f}s "
                        f"error={type(r.error).__name__}: {r.error}",
                        flush=True,
                    )
    finally:
        rig.stop()
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drivers.ur_rtde_bench", description=__doc__)
    parser.add_argument("--runs", type=int, default=5, help="rounds over the faults")
    parser.add_argument("--faults", default=",".join(FAULTS), help="comma-separated")
    parser.add_argument("--host", default="127.0.0.45", help="loopback address for the twin")
    args = parser.parse_args(argv)
    faults = [f for f in args.faults.split(",") if f]
    unknown = [f for f in faults if f not in FAULTS]
    if unknown:
        parser.error(f"unknown faults {unknown}; known: {', '.join(FAULTS)}")
    load = os.getloadavg()
    started = time.monotonic()
    results = asyncio.run(bench(args.host, faults, args.runs))
    print()
    print(table(results))
    print(
        f"\n{len(results)} runs in {time.monotonic() - started:.0f} s; load average at the start "
        f"{load[0]:.2f} on {os.cpu_count()} cores, at the end {os.getloadavg()[0]:.2f}; "
        f"ur-rtde loaded in this process: {'rtde_control' in sys.modules}"
    )
    bad = [r for r in results if not (r.right and r.moved_after) or r.hung or r.crashes]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
