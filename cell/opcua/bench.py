"""How fast a PackML state change reaches a subscribed OPC UA client:
``python -m cell.opcua.bench [--changes 100] [--publish-ms 50,100,200] [--scan-ms 50]``.

A controller on a scripted in-memory PLC runs its scan loop on the real clock; the OPC UA server
serves it on 127.0.0.1; an asyncua client (in the same process and event loop, the worst case
for the server) subscribes to ``PackML.Status.StateCurrent`` and to OPC 30050's transition
events (``TransitionEventType`` from the PackML object). The bench alternates Hold and
Unhold through the controller's queue and times each change from the moment the status store
publishes it to the moment the client's subscription delivers it. Each command takes the cell
through an acting state (Holding, Unholding) and on to a waiting state within one scan, so a
client sees the waiting state; that is the change timed (for the events: the transition into it,
HoldingToHeld or UnholdingToExecute). Prints a table per publishing interval
the client asks for. A benchmark, not a test: nothing asserts these times (docs/opcua.md).
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time
from dataclasses import replace
from typing import Any

from asyncua import Client, Node, ua

from cell.clock import MonotonicClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.cycle import Outcome, PartInfo
from cell.hal import PlcInputs, PlcOutputs
from cell.opcua.server import NAMESPACE, OpcUaServer
from cell.opcua.spec import node_id
from cell.packml import Command, State
from cell.status import CellStatus, StatusSnapshot, Verdict


class _Plc:
    """A line that never presents a part: door closed, e-stop fine, heartbeat counting."""

    name = "plc"

    def __init__(self) -> None:
        self.inputs = PlcInputs(
            part_present=False,
            start_request=False,
            door_closed=True,
            estop_ok=True,
            result_ack=False,
            reset_request=False,
            recipe_id=1,
            part_serial=0,
            heartbeat=0,
        )

    async def connect(self) -> None: ...
    async def close(self) -> None: ...

    async def read_inputs(self) -> PlcInputs:
        self.inputs = replace(self.inputs, heartbeat=self.inputs.heartbeat + 1)
        return self.inputs

    async def write_outputs(self, outputs: PlcOutputs) -> None: ...


class _Inspector:
    async def inspect(self, part: PartInfo) -> Outcome:
        return Outcome(Verdict.INCOMPLETE, "bench")


def _p(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * len(ordered)) - 1))]


async def _wait_state(ctl: CellController, state: State, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while ctl.packml.state is not state:
        if time.monotonic() > deadline:
            raise TimeoutError(f"the cell did not reach {state.name}")
        await asyncio.sleep(0.005)


async def measure(changes: int, publish_ms: float, scan_ms: float) -> dict[str, Any]:
    status = CellStatus()
    ctl = CellController(
        _Plc(),
        _Inspector(),
        status,
        MonotonicClock(),
        CellSettings(scan_period_s=scan_ms / 1000.0),
        auto_start=True,
    )
    published: list[tuple[float, State]] = []

    def on_status(snap: StatusSnapshot) -> None:
        if not published or published[-1][1] is not snap.state:
            published.append((time.perf_counter(), snap.state))

    status.subscribe(on_status)
    received: list[tuple[float, int]] = []
    transitions: list[tuple[float, str]] = []

    class Handler:
        def datachange_notification(self, node: Node, val: Any, data: Any) -> None:
            received.append((time.perf_counter(), int(val)))

        def event_notification(self, event: Any) -> None:
            transitions.append((time.perf_counter(), event.ToState.Text))

    runner = asyncio.create_task(ctl.run())
    server = OpcUaServer(ctl, "127.0.0.1", 0, cell_name="bench")
    await server.start()
    try:
        ctl.request(Command.RESET, "bench")
        await _wait_state(ctl, State.EXECUTE)
        async with Client(server.url, timeout=10) as client:
            idx = await client.get_namespace_index(NAMESPACE)
            sub = await client.create_subscription(publish_ms, Handler())
            await sub.subscribe_data_change(
                client.get_node(ua.NodeId(ua.String("PackML.Status.StateCurrent"), ua.Int16(idx)))
            )
            await sub.subscribe_events(
                client.get_node(ua.NodeId(ua.String("PackML"), ua.Int16(idx))),
                client.get_node(node_id(ua.ObjectIds.TransitionEventType)),
            )
            await asyncio.sleep(3 * publish_ms / 1000.0)
            start = len(published)
            for i in range(changes):
                command, target = (
                    (Command.HOLD, State.HELD) if i % 2 == 0 else (Command.UNHOLD, State.EXECUTE)
                )
                ctl.request(command, "bench")
                await _wait_state(ctl, target)
                await asyncio.sleep(max(0.1, 2.5 * publish_ms / 1000.0))
            await asyncio.sleep(0.5)
    finally:
        await server.close()
        ctl.shutdown()
        await runner
    latencies, missed, event_ms, events_missed = [], 0, [], 0
    for t_pub, state in published[start:]:
        if state not in (State.HELD, State.EXECUTE):
            continue  # the acting state, replaced by the waiting one in the same scan
        got = next((t for t, v in received if v == int(state) and t >= t_pub), None)
        if got is None:
            missed += 1
        else:
            latencies.append((got - t_pub) * 1000.0)
        name = state.name.capitalize()
        ev = next((t for t, to in transitions if to == name and t >= t_pub), None)
        if ev is None:
            events_missed += 1
        else:
            event_ms.append((ev - t_pub) * 1000.0)
    return {
        "events_missed": events_missed,
        "event_p50": statistics.median(event_ms) if event_ms else float("nan"),
        "event_p95": _p(event_ms, 0.95) if event_ms else float("nan"),
        "publish_ms": publish_ms,
        "changes": len(latencies) + missed,
        "missed": missed,
        "p50": statistics.median(latencies) if latencies else float("nan"),
        "p95": _p(latencies, 0.95) if latencies else float("nan"),
        "max": max(latencies) if latencies else float("nan"),
    }


async def _main(changes: int, intervals: list[float], scan_ms: float) -> None:
    print(f"state change -> subscribed client, {changes} changes each, scan {scan_ms:g} ms")
    print(
        "| publishing interval | changes | missed | p50 ms | p95 ms | max ms "
        "| transition events missed | event p50 ms | event p95 ms |"
    )
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for interval in intervals:
        r = await measure(changes, interval, scan_ms)
        print(
            f"| {r['publish_ms']:g} ms | {r['changes']} | {r['missed']} | {r['p50']:.1f} "
            f"| {r['p95']:.1f} | {r['max']:.1f} | {r['events_missed']} "
            f"| {r['event_p50']:.1f} | {r['event_p95']:.1f} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--changes", type=int, default=100, help="state changes per interval")
    ap.add_argument("--publish-ms", default="50,100,200", help="publishing intervals to try [ms]")
    ap.add_argument("--scan-ms", type=float, default=50.0, help="the controller's scan period")
    args = ap.parse_args()
    intervals = [float(x) for x in args.publish_ms.split(",") if x]
    asyncio.run(_main(args.changes, intervals, args.scan_ms))


if __name__ == "__main__":
    main()
