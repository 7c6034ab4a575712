"""The robot twin's program-stop fault in process, on a manual clock: a program stopped mid-move
(dashboard ``stop``, the ``stop_program`` fault) stops the arm short of its target instead of
letting the move run on."""

from __future__ import annotations

import asyncio

import numpy as np

from cell.clock import ManualClock
from sim.robot.controller import UrControllerSim
from sim.robot.twin import RobotTwin

WORK = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
FAR = (0.8, -1.57, 1.57, -1.57, -1.57, 0.0)


async def _run_cycles(ctl: UrControllerSim, clock: ManualClock, n: int) -> None:
    for _ in range(n):
        clock.advance(ctl.tick_s)
        await asyncio.sleep(0)
        ctl.step(ctl.tick_s)


async def _moving_program(ctl: UrControllerSim, clock: ManualClock) -> asyncio.Future[bool]:
    ctl.q = np.array(WORK)
    done: asyncio.Future[bool] = asyncio.get_running_loop().create_future()

    async def program() -> None:
        done.set_result(await ctl.execute(ctl.planner.movej(ctl.q, FAR, 0.5, 1.0)))

    assert ctl.start_program("test", program())
    await _run_cycles(ctl, clock, 60)  # 0.48 s into a move of about 2 s
    assert ctl.moving and ctl.program_running
    return done


async def test_a_stopped_program_stops_the_arm_short_of_its_target() -> None:
    clock = ManualClock()
    ctl = UrControllerSim(clock=clock, rate_hz=125.0)
    done = await _moving_program(ctl, clock)
    await ctl.stop_program()
    await _run_cycles(ctl, clock, 125)
    assert not ctl.program_running and not ctl.moving
    assert 0.05 < ctl.q[0] < 0.6  # it went on a little (decelerating), not to 0.8
    assert np.allclose(ctl.qd, 0.0)
    assert done.done() is False or done.result() is False


async def test_stop_program_fault_is_the_dashboard_stop() -> None:
    clock = ManualClock()
    twin = RobotTwin("127.0.0.1", clock=clock)  # no ports opened: the fault API only
    ctl = twin.controller
    await _moving_program(ctl, clock)
    handler = twin.faults.handlers()["stop_program"]
    result = handler({})
    assert await result == {}  # type: ignore[misc]
    await _run_cycles(ctl, clock, 125)
    assert not ctl.program_running and not ctl.moving and ctl.q[0] < 0.6
    assert any("stopped from the dashboard" in m for m in ctl.messages)
