"""Run the robot twin: a UR5e controller emulator on 127.0.0.N that unmodified ur-rtde drives.

Serves the dashboard (29999), script upload (30003) and RTDE (30004) on --host (ur-rtde's ports
are fixed, so parallel twins use different loopback addresses), plus a JSON-lines control port
for faults (docs/robot-twin.md). The first line printed is one JSON object, e.g.
{"twin": "robot", "host": "127.0.0.5", "control": "127.0.0.5:40123", ...}.
Runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import asyncio
from dataclasses import replace

from cell.clock import AcceleratedClock
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from cell.protocols.loopback import serve_until_signal


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to serve on")
    parser.add_argument("--control-port", type=int, default=0, help="control port (0 = free)")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="clock factor: simulated seconds per wall second"
    )
    parser.add_argument(
        "--rate", type=float, default=125.0, help="control cycles per wall second (RTDE max rate)"
    )
    parser.add_argument(
        "--unlock-delay", type=float, default=5.0, help="seconds before a protective stop unlocks"
    )
    parser.add_argument(
        "--port", type=int, default=None, help="ignored: ur-rtde's ports are fixed, pick --host"
    )
    parser.add_argument(
        "--tool-box",
        nargs=7,
        action="append",
        default=[],
        metavar=("NAME", "X", "Y", "Z", "SX", "SY", "SZ"),
        help="one more box the tool carries (a light's housing), centre and full size in the "
        "flange frame [m]; repeatable (the cell's lights, cell.lighting)",
    )


def layout_of(args: argparse.Namespace) -> CellLayout:
    """The cell layout with the tool's extra boxes from ``--tool-box``."""
    extras = []
    for name, *numbers in args.tool_box:
        try:
            x, y, z, sx, sy, sz = (float(v) for v in numbers)
        except ValueError as exc:
            raise SystemExit(f"robot twin: --tool-box {name}: expected 6 numbers ({exc})") from None
        if min(sx, sy, sz) <= 0:
            raise SystemExit(f"robot twin: --tool-box {name}: sizes must be > 0")
        extras.append((name, (x, y, z), (sx, sy, sz)))
    return replace(DEFAULT_LAYOUT, tool_extras=tuple(extras))


def run(args: argparse.Namespace) -> int:
    return asyncio.run(_serve(args))


async def _serve(args: argparse.Namespace) -> int:
    from sim.robot.twin import RobotTwin, TwinPorts

    twin = RobotTwin(
        args.host,
        layout=layout_of(args),
        clock=AcceleratedClock(args.speed),
        rate_hz=args.rate,
        speed=args.speed,
        unlock_delay_s=args.unlock_delay,
        ports=TwinPorts(control=args.control_port),
    )
    return await serve_until_signal(
        twin.start, twin.close, twin.describe, name="robot twin", where=args.host
    )
