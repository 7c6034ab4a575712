"""``cell teach``: capture N good parts on the cell and write the recipe's golden set into the
cell's data folder, keyed by the recipe file's hash and the camera (its renderer and settings).
``cell run`` and ``cell line`` reuse a matching set and refuse a stale one."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from cell import config


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "teach", help="teach a recipe's golden data on the cell", description=__doc__
    )
    p.add_argument("--config", default=None, help="cell config YAML (default: built-in sim cell)")
    p.add_argument(
        "--recipe", default=None, help="recipe file, name or id (default: the cell's only recipe)"
    )
    p.add_argument("--parts", type=int, default=20, help="good parts to teach (>= 2, default 20)")
    p.add_argument("--data", default=None, help="the cell's data folder (default: the config's)")
    p.add_argument(
        "--span",
        type=float,
        default=3.0,
        help="simulated line only: place the taught parts over +-SPAN sigma of the fixture's "
        "tolerance (0: random placements as in production)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.parts < 2 or args.span < 0:
        print("cell teach: need --parts >= 2 and --span >= 0", file=sys.stderr)
        return 2
    try:
        cfg = config.load(args.config).with_data_dir(args.data)
        which = args.recipe
        if which and Path(which).is_file():  # a recipe file: the cell runs that one
            which = None
            cfg = config.CellConfig(
                cfg.source,
                cfg.cell,
                cfg.devices,
                cfg.recipes_dir,
                (Path(args.recipe),),
                cfg.data_dir,
            )
        return asyncio.run(_teach(cfg, which, args.parts, args.span or None))
    except config.ConfigError as exc:
        print(f"cell teach: {exc}", file=sys.stderr)
        return 2


async def _teach(cfg: config.CellConfig, which: str | None, parts: int, span: float | None) -> int:
    from cell.compose import open_cell
    from cell.compose.teach import TeachError, teach

    cell = await open_cell(cfg, twin_args={"plc": ("--parts", "0")})
    try:
        recipes = [r for r in (cell.book.get(i) for i in cell.book.ids()) if r is not None]
        chosen = [r for r in recipes if which is None or which in (r.name, str(r.id))]
        if len(chosen) != 1:
            names = ", ".join(f"{r.name} (id {r.id})" for r in recipes)
            print(
                f"cell teach: name one recipe with --recipe; the cell has {names}", file=sys.stderr
            )
            return 2
        try:
            golden = await teach(cell, chosen[0], parts, span=span)
        except TeachError as exc:
            print(f"cell teach: {exc}", file=sys.stderr)
            return 1
        print(
            json.dumps(
                {
                    "recipe": chosen[0].name,
                    "golden": golden.version,
                    "parts": parts,
                    "directory": str(golden.directory),
                    "context": golden.manifest.get("context", {}),
                }
            )
        )
        return 0
    finally:
        await cell.close()
