"""``cell demo``: the backbone alone (the full main job is ``cell line``, run by make demo).

Starts the twins as their own processes, connects the real drivers over the real wires, lets the
PLC twin feed a few parts, and runs every part through the handshake. Prints one line per part
and, last, one JSON object with the totals.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from typing import Any

from cell import compose, config
from cell.packml import Command
from cell.protocols.jsonlines import request


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="the backbone alone: PLC and screen twins, handshake", description=__doc__
    )
    p.add_argument("--parts", type=int, default=3, help="parts the PLC twin feeds (default 3)")
    p.add_argument(
        "--config", default="backbone-cell", help="cell config (default: built-in backbone-cell)"
    )
    p.add_argument("--recipe-id", type=int, default=1, help="recipe id the PLC requests")
    p.add_argument("--timeout-s", type=float, default=300.0, help="give up after this long")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.parts < 1:
        print("cell demo: --parts must be >= 1", file=sys.stderr)
        return 2
    try:
        cfg = config.load(args.config)
    except config.ConfigError as exc:
        print(f"cell demo: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_demo(cfg, args.parts, args.recipe_id, args.timeout_s))


async def _plc_log(address: str) -> list[dict[str, Any]]:
    answer = await request(address, "log")
    return list(answer.get("parts", []))


async def _demo(cfg: config.CellConfig, parts: int, recipe_id: int, timeout_s: float) -> int:
    t0 = time.monotonic()
    twin_args = {"plc": ("--parts", str(parts), "--recipe-id", str(recipe_id))}
    cell = await compose.build_cell(cfg, twin_args=twin_args, auto_start=True)
    assert cell.controller is not None
    plc_control = str(cell.twins["plc"].info["control"])
    print(f"cell demo: twins {json.dumps({n: t.info for n, t in cell.twins.items()})}", flush=True)
    runner = asyncio.create_task(cell.controller.run(), name="controller")
    cell.controller.request(Command.RESET, "demo operator")
    done: list[dict[str, Any]] = []
    try:
        while time.monotonic() - t0 < timeout_s and not runner.done():
            done = [p for p in await _plc_log(plc_control) if p.get("bin")]
            if len(done) >= parts:
                break
            await asyncio.sleep(0.2)
    finally:
        cell.controller.shutdown()
        await asyncio.gather(runner, return_exceptions=True)
        await cell.close()

    results = {r.serial: r for r in cell.status.history}
    for entry in done:
        result = results.get(int(entry.get("serial", -1)))
        verdict = result.verdict.value if result else "none"
        reason = result.reason if result else "no result from the cell"
        print(f"part {entry.get('serial')}: {verdict:<10} -> bin {entry.get('bin')}: {reason}")
    counters = cell.status.snapshot().counters
    ok_in_ok_bin = all(
        (e.get("bin") == "ok")
        == (
            results.get(int(e.get("serial", -1))) is not None
            and results[int(e["serial"])].verdict.value == "OK"
        )
        for e in done
    )
    summary = {
        "parts": len(done),
        "ok": counters.ok,
        "nok": counters.nok,
        "incomplete": counters.incomplete,
        "diverted": sum(1 for e in done if e.get("bin") == "reject"),
        "bins_agree_with_verdicts": ok_in_ok_bin,
        "seconds": round(time.monotonic() - t0, 2),
    }
    print(json.dumps(summary), flush=True)
    return 0 if len(done) >= parts and ok_in_ok_bin else 1
