"""Faults of the robot twin, as a Python API and as control-port commands (docs/robot-twin.md).

- ``protective_stop`` (``after_s``): the present move, or the next one, ends in a protective stop
  ``after_s`` simulated seconds into it (0: at once if moving). It persists until unlocked.
- ``stall`` (``duration_s``, default until ``resume``): the RTDE stream stops sending; the
  connections stay open. ur-rtde gives up after 2.5 s without data.
- ``resume``: end a stall.
- ``drop``: close every dashboard, script and RTDE connection at once (the ports stay up).
- ``stop_program``: the running program is stopped as by ``stop`` on the dashboard (someone at
  the pendant or another dashboard client); the arm decelerates and stays.
- ``restart`` (``down_s``): a controller restart: every connection closes, the ports are down
  for ``down_s`` wall seconds, the program is gone, registers are cleared; the arm keeps its pose.
Inspection: ``state`` (joints, TCP pose, modes, program, IO), ``messages`` (the log the twin keeps
instead of PolyScope's), ``set_inputs`` (digital input bits the PLC or a test drives).
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import TYPE_CHECKING, Any

from sim.control import Handler

if TYPE_CHECKING:
    from sim.robot.controller import UrControllerSim
    from sim.robot.twin import RobotTwin


class RobotFaults:
    def __init__(self, twin: RobotTwin) -> None:
        self._twin = twin
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def _ctl(self) -> UrControllerSim:
        return self._twin.controller

    def protective_stop(self, after_s: float = 0.0) -> None:
        ctl = self._ctl
        if after_s <= 0 and ctl.moving:
            ctl.protective_stop("injected fault: protective stop")
        else:
            ctl.arm_protective_stop(after_s)

    def stall(self, duration_s: float | None = None) -> None:
        self._ctl.stalled = True
        if duration_s is not None:
            self._later(duration_s, self.resume)

    def resume(self) -> None:
        self._ctl.stalled = False

    async def drop(self) -> None:
        twin = self._twin
        await twin.rtde.drop_connections()
        await twin.script.drop_connections()
        await twin.dashboard.drop_connections()

    async def stop_program(self) -> None:
        self._ctl.messages.append("program stopped from the dashboard (injected fault)")
        await self._ctl.stop_program()

    async def restart(self, down_s: float = 2.0) -> None:
        twin, ctl = self._twin, self._ctl
        await twin.close_ports()
        await ctl.stop_program()
        ctl.in_int[:] = [0] * 48
        ctl.in_double[:] = [0.0] * 48
        ctl.out_int[:] = [0] * 48
        ctl.out_double[:] = [0.0] * 48
        ctl.stalled = False
        ctl.messages.append(f"controller restart: ports down for {down_s} s")

        async def back() -> None:
            await twin.start_ports()

        self._later(down_s, back)

    def _later(self, delay_s: float, fn: Any) -> None:
        async def run() -> None:
            await asyncio.sleep(delay_s)  # wall time: faults are about the wire, not the arm
            result = fn()
            if asyncio.iscoroutine(result):
                await result

        task = asyncio.create_task(run(), name="robot-fault-timer")
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def close(self) -> None:
        for t in list(self._tasks):
            t.cancel()
        for t in list(self._tasks):
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t

    def state(self) -> dict[str, Any]:
        ctl = self._ctl
        return {
            "q_rad": [float(v) for v in ctl.q],
            "tcp_pose": list(ctl.tcp_pose()),
            "tcp_offset": list(ctl.tcp_offset),
            "robot_mode": ctl.robot_mode.name,
            "safety_mode": ctl.safety_mode.name,
            "protective_stop_reason": ctl.protective_stop_reason,
            "program_running": ctl.program_running,
            "program": ctl.program_name,
            "digital_out": ctl.digital_out,
            "digital_in": ctl.digital_in,
            "speed_fraction": ctl.speed_fraction,
            "sim_time_s": ctl.sim_time_s,
            "stalled": ctl.stalled,
            "rtde_clients": self._twin.rtde.clients,
        }

    def handlers(self) -> dict[str, Handler]:
        async def drop(_: dict[str, Any]) -> dict[str, Any]:
            await self.drop()
            return {}

        async def restart(a: dict[str, Any]) -> dict[str, Any]:
            await self.restart(float(a.get("down_s", 2.0)))
            return {}

        async def stop_program(_: dict[str, Any]) -> dict[str, Any]:
            await self.stop_program()
            return {}

        def pstop(a: dict[str, Any]) -> dict[str, Any]:
            self.protective_stop(float(a.get("after_s", 0.0)))
            return {}

        def stall(a: dict[str, Any]) -> dict[str, Any]:
            d = a.get("duration_s")
            self.stall(None if d is None else float(d))
            return {}

        def resume(_: dict[str, Any]) -> dict[str, Any]:
            self.resume()
            return {}

        def set_inputs(a: dict[str, Any]) -> dict[str, Any]:
            self._ctl.digital_in = int(a["bits"])
            return {}

        return {
            "protective_stop": pstop,
            "stall": stall,
            "resume": resume,
            "drop": drop,
            "restart": restart,
            "stop_program": stop_program,
            "state": lambda _a: self.state(),
            "messages": lambda _a: {"messages": self._ctl.messages[-50:]},
            "set_inputs": set_inputs,
        }
