"""Run the pattern-screen twin in the foreground: firmware behind a pty and ``socket://`` on
127.0.0.1, plus its control port.

The first line printed is one JSON object, e.g. ``{"twin": "screen", "url":
"socket://127.0.0.1:15021", "pty": "/dev/pts/7", "control": "127.0.0.1:40211", ...}``. Connect
with any serial terminal (``python -m serial.tools.miniterm /dev/pts/7``) or the driver
(``SerialPatternScreen(url)``). SIGINT or SIGTERM stops it cleanly (exit 0).
Protocol and faults: docs/protocols/pattern-screen.md.
"""

from __future__ import annotations

import argparse
import asyncio

from cell.protocols.loopback import serve_until_signal
from cell.protocols.pattern_screen import PAYLOAD_TIMEOUT_S
from sim.screen.firmware import ScreenFirmware
from sim.screen.host import ScreenHost


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=15021, help="TCP port, 0 = a free one")
    parser.add_argument("--no-pty", action="store_true", help="serve TCP only, no pty")
    parser.add_argument("--control-port", type=int, default=0, help="control port, 0 = free")
    parser.add_argument("--width", type=int, default=1920, help="native width in pixels")
    parser.add_argument("--height", type=int, default=1080, help="native height in pixels")
    parser.add_argument(
        "--payload-timeout",
        type=float,
        default=PAYLOAD_TIMEOUT_S,
        help="seconds of silence after which an image upload is abandoned",
    )


def run(args: argparse.Namespace) -> int:
    return asyncio.run(_serve(args))


async def _serve(args: argparse.Namespace) -> int:
    firmware = ScreenFirmware(args.width, args.height, payload_timeout_s=args.payload_timeout)
    host = ScreenHost(
        firmware,
        host=args.host,
        port=args.port,
        pty=not args.no_pty,
        control_port=args.control_port,
    )
    return await serve_until_signal(
        host.start,
        host.close,
        host.addresses,
        name="screen twin",
        where=f"{args.host}:{args.port}",
    )
