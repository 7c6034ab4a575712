"""``cell run`` runs the controller in the foreground from a config; ``cell ctl`` sends operator
commands to a running one over its operator port."""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys

from cell import compose, config
from cell.operator_port import OPERATOR_COMMANDS, operator_server
from cell.packml import Command
from cell.protocols.jsonlines import request


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the cell controller from a config (foreground)")
    p.add_argument("--config", default=None, help="cell config YAML (default: built-in sim cell)")
    p.add_argument("--operator-port", type=int, default=15000, help="operator port (0 = free)")
    p.add_argument("--start", action="store_true", help="reset and start at once (auto start)")
    p.set_defaults(func=run)
    c = sub.add_parser("ctl", help="send an operator command to a running controller")
    c.add_argument("action", choices=[*sorted(OPERATOR_COMMANDS), "status", "acknowledge"])
    c.add_argument("--address", default="127.0.0.1:15000", help="the controller's operator port")
    c.set_defaults(func=ctl)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = config.load(args.config)
    except config.ConfigError as exc:
        print(f"cell run: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_run(cfg, args.operator_port, args.start))


async def _run(cfg: config.CellConfig, port: int, start: bool) -> int:
    cell = await compose.build_cell(cfg, auto_start=start)
    server = operator_server(cell.controller, port=port)
    await server.start()
    print(
        json.dumps(
            {
                "controller": cfg.cell.name,
                "operator": server.address,
                "twins": {n: t.info for n, t in cell.twins.items()},
            }
        ),
        flush=True,
    )
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, cell.controller.shutdown)
    if start:
        cell.controller.request(Command.RESET, "cell run --start")
    try:
        await cell.controller.run()
    finally:
        await server.close()
        await cell.close()
    return 0


def ctl(args: argparse.Namespace) -> int:
    async def send() -> dict:
        if args.action == "status":
            return await request(args.address, "status")
        if args.action == "acknowledge":
            return await request(args.address, "acknowledge")
        return await request(args.address, "command", name=args.action, by="cell ctl")

    try:
        answer = asyncio.run(send())
    except OSError as exc:
        print(f"cell ctl: cannot reach the controller at {args.address}: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(answer, indent=2))
    return 0 if answer.get("ok") else 1
