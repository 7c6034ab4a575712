"""The controller's operator port: PackML commands, alarm acknowledge and status over the same
JSON-lines framing as the twins' control ports (:mod:`cell.protocols.jsonlines`).

Commands (docs/protocols/operator-port.md):
``status`` -> the StatusSnapshot as JSON; ``command`` with ``name`` in reset, start, stop, hold,
unhold, abort, clear -> queued for the next scan; ``acknowledge`` (optional ``codes``) ->
marks alarms seen (they stay until a reset finds their condition gone).
"""

from __future__ import annotations

from typing import Any

from cell.controller import CellController
from cell.packml import Command
from cell.protocols.jsonlines import ControlServer
from cell.status import AlarmCode

OPERATOR_COMMANDS = {c.name.lower(): c for c in Command if c is not Command.COMPLETE}


def operator_server(
    controller: CellController, host: str = "127.0.0.1", port: int = 0
) -> ControlServer:
    def status(_: dict[str, Any]) -> dict[str, Any]:
        return {"status": controller.status.snapshot().to_dict()}

    def command(args: dict[str, Any]) -> dict[str, Any]:
        name = str(args.get("name", "")).lower()
        if name not in OPERATOR_COMMANDS:
            raise ValueError(f"unknown command {name!r}; known: {sorted(OPERATOR_COMMANDS)}")
        controller.request(OPERATOR_COMMANDS[name], str(args.get("by", "operator port")))
        return {"queued": name, "state": controller.packml.state.name}

    def acknowledge(args: dict[str, Any]) -> dict[str, Any]:
        codes = args.get("codes")
        known = {int(c) for c in AlarmCode}
        if codes is not None and not (
            isinstance(codes, list)
            and all(isinstance(c, int) and not isinstance(c, bool) and c in known for c in codes)
        ):
            # checked whole before any alarm is marked: a bad list acknowledges none
            raise ValueError(f"codes must be a list of alarm codes {sorted(known)}, got {codes!r}")
        controller.acknowledge(
            None if codes is None else [AlarmCode(c) for c in codes],
            str(args.get("by", "operator port"))[:64],
        )
        return {"alarms": [a.to_dict() for a in controller.status.snapshot().alarms]}

    return ControlServer(
        {"status": status, "command": command, "acknowledge": acknowledge}, host, port
    )
