"""JSON lines over TCP: the control port of every twin (fault injection, inspection) and of the
controller (operator commands, status).

JSON lines over TCP on 127.0.0.1: one request object per line, one answer object per line.
A request is ``{"cmd": NAME, ...arguments}``; the answer is ``{"ok": true, ...}`` or
``{"ok": false, "error": TEXT}``. Each twin documents its commands in docs/protocols/.
Bad JSON or an unknown command gets an error answer; the port keeps working.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Awaitable, Callable, Mapping
from typing import Any

from cell.protocols.loopback import LOOPBACK, LoopbackServer

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any]], Awaitable[dict[str, Any]] | dict[str, Any]]
MAX_LINE = 1 << 20


class ControlServer(LoopbackServer):
    """Serves ``handlers`` (command name -> handler) on a JSON-lines TCP port."""

    def __init__(self, handlers: Mapping[str, Handler], host: str = LOOPBACK, port: int = 0):
        super().__init__(host=host, port=port, limit=MAX_LINE)
        self._handlers = dict(handlers)

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        while True:
            try:
                line = await reader.readline()
            except (ValueError, asyncio.LimitOverrunError):
                writer.write(b'{"ok": false, "error": "line too long"}\n')
                break
            if not line:
                break
            answer = await self.handle_line(line)
            writer.write(json.dumps(answer).encode() + b"\n")
            await writer.drain()

    async def handle_line(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
            if not isinstance(request, dict) or not isinstance(request.get("cmd"), str):
                raise ValueError('a request is an object with a "cmd" string')
        except ValueError as exc:
            return {"ok": False, "error": f"bad request: {exc}"}
        except RecursionError:  # json nests one frame a level: "[[[[..." a megabyte long
            return {"ok": False, "error": "bad request: JSON nested too deeply"}
        name = request.pop("cmd")
        handler = self._handlers.get(name)
        if handler is None:
            return {
                "ok": False,
                "error": f"unknown command {name!r}; known: {sorted(self._handlers)}",
            }
        try:
            outcome = handler(request)
            result: dict[str, Any] = await outcome if isinstance(outcome, Awaitable) else outcome
        except Exception as exc:  # an injected fault must never take the twin down
            log.warning("control command %s failed: %s", name, exc)
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        return {"ok": True, **(result or {})}


async def request(address: str, cmd: str, timeout_s: float = 5.0, **args: Any) -> dict[str, Any]:
    """Send one control request to a twin (``address`` is ``host:port``) and return its answer."""
    host, port = address.rsplit(":", 1)
    reader, writer = await asyncio.wait_for(
        asyncio.open_connection(host, int(port), limit=MAX_LINE), timeout_s
    )
    try:
        writer.write(json.dumps({"cmd": cmd, **args}).encode() + b"\n")
        await writer.drain()
        line = await asyncio.wait_for(reader.readline(), timeout_s)
        return dict(json.loads(line))
    finally:
        writer.close()
        with contextlib.suppress(Exception):
            await writer.wait_closed()
