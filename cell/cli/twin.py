"""``cell twin NAME``: run one simulated device in the foreground on 127.0.0.1.

The first line printed is one JSON object with the twin's address, so scripts and test engineers
can start a twin and connect their own tools to it.
"""

from __future__ import annotations

import argparse
import importlib

from cell import compose


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("twin", help="run one simulated device (plc, screen, ...) standalone")
    twins = parser.add_subparsers(dest="twin", metavar="TWIN", required=True)
    for name, (module, summary) in compose.TWINS.items():
        mod = importlib.import_module(module)
        p = twins.add_parser(name, help=summary, description=mod.__doc__)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
