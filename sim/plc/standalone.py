"""Run the line PLC twin: a Modbus TCP server (unit id 1, map in docs/plc-register-map.md) whose
line indexes parts past the inspection cell, plus a JSON-lines control port for faults and the
ground-truth log (docs/protocols/plc-twin.md).

The first line printed is one JSON object, e.g.
{"twin": "plc", "address": "127.0.0.1:15020", "control": "127.0.0.1:40123"}.
Runs until SIGINT or SIGTERM. Without --parts or --manifest the infeed never runs dry.
"""

from __future__ import annotations

import argparse
import asyncio

from cell.clock import AcceleratedClock
from cell.protocols.loopback import serve_until_signal
from sim.control import ControlServer

from .line import Line, LineConfig
from .parts import load_manifest
from .server import PlcTwin


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="Modbus bind address")
    parser.add_argument("--port", type=int, default=15020, help="Modbus TCP port (0 = free)")
    parser.add_argument("--control-port", type=int, default=0, help="control port (0 = free)")
    supply = parser.add_mutually_exclusive_group()
    supply.add_argument(
        "--parts", type=int, default=None, help="feed N generated parts (default: endless)"
    )
    supply.add_argument("--manifest", help="feed the parts of a JSON manifest file")
    parser.add_argument("--recipe-id", type=int, default=1, help="recipe id of generated parts")
    parser.add_argument("--index-s", type=float, default=2.0, help="conveyor index time [s]")
    parser.add_argument(
        "--result-timeout-s", type=float, default=30.0, help="PLC-side wait for a result [s]"
    )
    parser.add_argument("--scan-s", type=float, default=0.02, help="PLC scan period [s]")
    parser.add_argument("--speed", type=float, default=1.0, help="clock factor (2 = twice as fast)")


def run(args: argparse.Namespace) -> int:
    return asyncio.run(_serve(args))


async def _serve(args: argparse.Namespace) -> int:
    clock = AcceleratedClock(args.speed)
    line = Line(
        LineConfig(index_s=args.index_s, result_timeout_s=args.result_timeout_s),
        start_s=clock.now_s(),
    )
    if args.manifest:
        line.feed(load_manifest(args.manifest, args.recipe_id))
    elif args.parts is not None:
        line.feed_generated(args.parts, args.recipe_id)
    else:
        line.feed_endless(args.recipe_id)
    twin = PlcTwin(line, host=args.host, port=args.port, clock=clock, scan_s=args.scan_s)
    control = ControlServer(twin.control_handlers(), port=args.control_port)

    async def start() -> None:
        await twin.start()
        await control.start()

    async def close() -> None:
        await control.close()
        await twin.close()

    return await serve_until_signal(
        start,
        close,
        lambda: {"twin": "plc", "address": twin.address, "control": control.address},
        name="plc twin",
        where=f"{args.host}:{args.port}",
    )
