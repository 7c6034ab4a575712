"""The script port (30003): receives URScript programs and hands each one to the controller.

Framing as on a controller's secondary/realtime interface: a program is a top-level
``def NAME():`` (or ``sec NAME():``) block up to the ``end`` at column 0; other top-level lines
run as one-line programs. A new program replaces the running one. ur-rtde's control script is
recognised and run natively (:mod:`sim.robot.script_runtime`); other programs run if they use
only the small subset the twin knows, else they stop with a runtime error (logged, and shown on
the control port's ``messages``).
"""

from __future__ import annotations

import asyncio
import logging
import re
from typing import TYPE_CHECKING

from cell.protocols.loopback import LOOPBACK, LoopbackServer
from sim.robot.script_runtime import program_body

if TYPE_CHECKING:
    from sim.robot.controller import UrControllerSim

log = logging.getLogger(__name__)

SCRIPT_PORT = 30003
_DEF = re.compile(r"^(?:def|sec)\s+(\w+)\s*\(")


class ProgramFramer:
    """Splits a byte stream into complete programs: (name, text)."""

    def __init__(self) -> None:
        self._buffer = ""
        self._block: list[str] | None = None
        self._name = ""

    def feed(self, data: bytes) -> list[tuple[str, str]]:
        self._buffer += data.decode("utf-8", "replace")
        done: list[tuple[str, str]] = []
        while "\n" in self._buffer:
            line, self._buffer = self._buffer.split("\n", 1)
            if self._block is not None:
                self._block.append(line)
                if line.rstrip() == "end":
                    done.append((self._name, "\n".join(self._block) + "\n"))
                    self._block = None
                continue
            m = _DEF.match(line)
            if m:
                self._name = m.group(1)
                self._block = [line]
            elif line.strip() and not line.lstrip().startswith("#"):
                done.append(("line", line + "\n"))
        return done


class ScriptServer(LoopbackServer):
    def __init__(self, ctl: UrControllerSim, host: str = LOOPBACK, port: int = SCRIPT_PORT):
        super().__init__(host=host, port=port)
        self._ctl = ctl
        self.received: list[tuple[str, str]] = []

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        framer = ProgramFramer()
        while data := await reader.read(65536):
            for name, text in framer.feed(data):
                self.received = [*self.received[-7:], (name, text)]
                log.info("program %s received (%d bytes)", name, len(text))
                self._ctl.start_program(name, program_body(self._ctl, name, text))
