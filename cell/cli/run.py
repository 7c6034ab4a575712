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
    p.add_argument("--data", default=None, help="the cell's data folder (default: the config's)")
    p.add_argument(
        "--check",
        action="store_true",
        help="commissioning check: connect to every device, read its identity and state, move "
        "nothing, print one line per device (exit 0 when all answer)",
    )
    p.set_defaults(func=run)
    c = sub.add_parser("ctl", help="send an operator command to a running controller")
    c.add_argument("action", choices=[*sorted(OPERATOR_COMMANDS), "status", "acknowledge"])
    c.add_argument("--address", default="127.0.0.1:15000", help="the controller's operator port")
    c.set_defaults(func=ctl)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = config.load(args.config).with_data_dir(args.data)
    except config.ConfigError as exc:
        print(f"cell run: {exc}", file=sys.stderr)
        return 2
    if args.check:
        return _check(cfg)
    try:
        return asyncio.run(_run(cfg, args.operator_port, args.start))
    except config.ConfigError as exc:
        print(f"cell run: {exc}", file=sys.stderr)
        return 2


def _check(cfg: config.CellConfig) -> int:
    from cell.compose.check import check_cell

    results = asyncio.run(check_cell(cfg))
    for r in results:
        print(r.line(), flush=True)
    bad = [r.device for r in results if not r.ok]
    if bad:
        print(f"cell run --check: {', '.join(bad)} failed ({cfg.source})", file=sys.stderr)
        return 2
    print(f"cell run --check: all {len(results)} devices answer ({cfg.source})")
    return 0


async def _run(cfg: config.CellConfig, port: int, start: bool) -> int:
    cell = await compose.build_cell(cfg, auto_start=start)
    assert cell.controller is not None
    problems: dict[int, list[str]] = getattr(cell.inspector, "problems", dict)()
    for rid, why in problems.items():
        print(
            f"cell run: recipe {rid} refused, its parts will be INCOMPLETE: {'; '.join(why)}",
            file=sys.stderr,
            flush=True,
        )
    server = operator_server(cell.controller, port=port)
    await server.start()
    print(
        json.dumps(
            {
                "controller": cfg.cell.name,
                "operator": server.address,
                "data": str(cfg.data_dir),
                "inspects": cell.inspects,
                "simulated": [n for n in cfg.devices if cfg.is_simulated(n)],
                "twins": {n: t.info for n, t in cell.twins.items()},
            }
        ),
        flush=True,
    )
    loop = asyncio.get_running_loop()
    controller = cell.controller
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, controller.shutdown)
    if start:
        controller.request(Command.RESET, "cell run --start")
    try:
        await controller.run()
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
