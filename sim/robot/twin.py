"""The robot twin as a whole: the controller and its four ports on one loopback address.

ur-rtde's ports are fixed (29999 dashboard, 30003 script, 30004 RTDE), so parallel twins differ
by host (127.0.0.N). The control port (JSON lines, :mod:`sim.control`) serves the faults of
:mod:`sim.robot.faults` and inspection commands. Construction does no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cell.clock import Clock
from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from sim.control import ControlServer
from sim.robot.controller import UrControllerSim
from sim.robot.dashboard import DASHBOARD_PORT, DashboardServer
from sim.robot.faults import RobotFaults
from sim.robot.rtde_server import RTDE_PORT, RtdeServer
from sim.robot.script_server import SCRIPT_PORT, ScriptServer


@dataclass(frozen=True)
class TwinPorts:
    dashboard: int = DASHBOARD_PORT
    script: int = SCRIPT_PORT
    rtde: int = RTDE_PORT
    control: int = 0


class RobotTwin:
    def __init__(
        self,
        host: str = "127.0.0.1",
        *,
        layout: CellLayout = DEFAULT_LAYOUT,
        clock: Clock | None = None,
        rate_hz: float = 125.0,
        speed: float = 1.0,
        unlock_delay_s: float = 5.0,
        ports: TwinPorts = TwinPorts(),
    ) -> None:
        self.host = host
        self.ports = ports
        self.controller = UrControllerSim(
            layout, clock=clock, rate_hz=rate_hz, speed=speed, unlock_delay_s=unlock_delay_s
        )
        self.rtde = RtdeServer(self.controller, host, ports.rtde)
        self.dashboard = DashboardServer(self.controller, host, ports.dashboard)
        self.script = ScriptServer(self.controller, host, ports.script)
        self.faults = RobotFaults(self)
        self.control = ControlServer(self.faults.handlers(), host, ports.control)

    async def start(self) -> None:
        await self.controller.start()
        await self.start_ports()
        await self.control.start()

    async def start_ports(self) -> None:
        await self.dashboard.start()
        await self.script.start()
        await self.rtde.start()

    async def close_ports(self) -> None:
        await self.rtde.close()
        await self.script.close()
        await self.dashboard.close()

    async def close(self) -> None:
        await self.faults.close()
        await self.control.close()
        await self.close_ports()
        await self.controller.close()

    def describe(self) -> dict[str, Any]:
        return {
            "twin": "robot",
            "host": self.host,
            "control": self.control.address,
            "dashboard": f"{self.host}:{self.ports.dashboard}",
            "script": f"{self.host}:{self.ports.script}",
            "rtde": f"{self.host}:{self.ports.rtde}",
        }
