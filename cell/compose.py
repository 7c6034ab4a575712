"""The composition root: the one module that knows both the real drivers and the twins.

It builds a cell from a config file (see :mod:`cell.config`) and names the entry points of the
``cell`` command and of the standalone twins.
"""

from __future__ import annotations

# Subcommands of ``cell``: modules exposing ``register(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = ("cell.cli.twin",)

# ``cell twin NAME``: modules exposing ``add_arguments(parser)`` and ``run(args) -> int``.
TWINS: dict[str, tuple[str, str]] = {}
