"""The dashboard server (29999): one text line per request, one answer line, as on PolyScope 5.

The answers are the strings ur-rtde's ``DashboardClient`` matches (``Stopped``, ``Starting
program``, ``Protective stop releasing``, a ``PolyscopeVersion`` with ``d.d.d.d``, a numeric serial
number, ``true`` for remote control). ``unlock protective stop`` is the only way out of a
protective stop, and it is refused during the first seconds after the stop, as on a real robot.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

from cell.protocols.loopback import LOOPBACK, LoopbackServer
from sim.robot.controller import RobotMode, SafetyMode

if TYPE_CHECKING:
    from sim.robot.controller import UrControllerSim

log = logging.getLogger(__name__)

DASHBOARD_PORT = 29999
GREETING = "Connected: Universal Robots Dashboard Server"
SERIAL_NUMBER = "20235500001"


class DashboardServer(LoopbackServer):
    def __init__(self, ctl: UrControllerSim, host: str = LOOPBACK, port: int = DASHBOARD_PORT):
        super().__init__(host=host, port=port)
        self._ctl = ctl
        self.log: list[str] = []

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writer.write((GREETING + "\n").encode())
        await writer.drain()
        while line := await reader.readline():
            request = line.decode("utf-8", "replace").strip()
            answer = await self.answer(request)
            self.log = [*self.log[-49:], request]
            writer.write((answer + "\n").encode())
            await writer.drain()
            if request.lower() == "quit":
                break

    async def answer(self, request: str) -> str:
        ctl = self._ctl
        cmd = request.lower()
        major, minor, bugfix, build = ctl.controller_version
        pstop = ctl.safety_mode == SafetyMode.PROTECTIVE_STOP
        simple: dict[str, Callable[[], str]] = {
            "polyscopeversion": lambda: f"URSoftware {major}.{minor}.{bugfix}.{build} (twin)",
            "version": lambda: f"{major}.{minor}.{bugfix}.{build}",
            "get serial number": lambda: SERIAL_NUMBER,
            "get robot model": lambda: "UR5",
            "is in remote control": lambda: "true",
            "running": lambda: f"Program running: {str(ctl.program_running).lower()}",
            "robotmode": lambda: f"Robotmode: {ctl.robot_mode.name}",
            "safetymode": lambda: f"Safetymode: {ctl.safety_mode.name}",
            "safetystatus": lambda: f"Safetystatus: {ctl.safety_mode.name}",
            "get loaded program": lambda: (
                "No program loaded"
                if ctl.program_name is None
                else f"Loaded program: <{ctl.program_name}>"
            ),
            "isprogramsaved": lambda: "false <unnamed>",
            "get operational mode": lambda: "NONE",
            "close popup": lambda: "closing popup",
            "close safety popup": lambda: "closing safety popup",
            "quit": lambda: "Disconnected",
        }
        if cmd in simple:
            return simple[cmd]()
        if cmd == "programstate":
            state = "PLAYING" if ctl.program_running else "STOPPED"
            return f"{state} {ctl.program_name or '<unnamed>'}"
        if cmd == "stop":
            await ctl.stop_program()
            return "Stopped"
        if cmd == "pause":
            return "Failed to execute: pause" if not ctl.program_running else "Pausing program"
        if cmd == "play":
            # URP programs are not part of the twin; an uploaded script cannot be replayed
            return "Failed to execute: play"
        if cmd == "unlock protective stop":
            return ctl.unlock_protective_stop()
        if cmd == "power on":
            if ctl.robot_mode == RobotMode.POWER_OFF:
                ctl.robot_mode = RobotMode.IDLE
            return "Powering on"
        if cmd == "power off":
            await ctl.stop_program()
            ctl.robot_mode = RobotMode.POWER_OFF
            return "Powering off"
        if cmd == "brake release":
            if ctl.robot_mode == RobotMode.IDLE:
                ctl.robot_mode = RobotMode.RUNNING
            return "Brake releasing"
        if cmd == "restart safety":
            return "Restarting safety"
        if cmd == "shutdown":
            return "Shutting down"
        if cmd.startswith("popup "):
            return "showing popup"
        if cmd.startswith("addtolog "):
            ctl.messages.append(request[9:])
            return "Added log message"
        if cmd.startswith("load "):
            return f"File not found: {request[5:]}"
        if cmd.startswith("setuserrole "):
            return "Setting user role: " + request[12:]
        del pstop
        return f"could not understand: '{request}'"
