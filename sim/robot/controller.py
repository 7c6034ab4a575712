"""The emulated UR controller: joint state, modes, safety, IO, registers and the control cycle.

One control cycle (``tick``) advances simulated time by what the injected clock says has passed
(the clock may be accelerated; every time here is simulated seconds), moves the arm along its
active motion, servo or speed target, and wakes whoever waits for the cycle (the RTDE stream, the
native control script). ``actual`` values are the simulated state: a move ended by a protective
stop leaves the arm where it stopped.

Safety is as a UR controller's: a move that would collide or leave the joint limits ends in a
protective stop (the scan in :mod:`sim.robot.motion` says where); the running program stops, and
the stop stays until the dashboard's ``unlock protective stop``, which is refused during the
first ``unlock_delay_s`` after the stop, as on PolyScope. Nothing resets it automatically.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable, Coroutine, Mapping
from enum import IntEnum
from typing import Any

import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.geometry import kinematics as kin
from cell.geometry.kinematics import Vec
from cell.geometry.layout import DEFAULT_LAYOUT, HOME_Q, CellLayout
from sim.robot.collision import CollisionChecker
from sim.robot.motion import Motion, Planner

log = logging.getLogger(__name__)


class RobotMode(IntEnum):
    POWER_OFF = 3
    IDLE = 5
    RUNNING = 7


class SafetyMode(IntEnum):
    NORMAL = 1
    PROTECTIVE_STOP = 3


class RuntimeState(IntEnum):
    STOPPED = 1
    PLAYING = 2


# how fast the arm stops when its program is stopped (the twin's choice: ur-rtde's stopJ default)
PROGRAM_STOP_DECEL_RAD_S2 = 2.0
UNLOCK_TOO_EARLY = (
    "Cannot unlock protective stop until 5s after occurrence. "
    "Always inspect cause of protective stop before unlocking"
)


class UrControllerSim:
    """A UR5e controller running the cell's MuJoCo model. Construction does no I/O."""

    def __init__(
        self,
        layout: CellLayout = DEFAULT_LAYOUT,
        *,
        clock: Clock | None = None,
        rate_hz: float = 125.0,
        speed: float = 1.0,
        q_start: Vec = HOME_Q,
        unlock_delay_s: float = 5.0,
        controller_version: tuple[int, int, int, int] = (5, 15, 0, 0),
    ) -> None:
        self.layout = layout
        self.clock: Clock = clock or MonotonicClock()
        self.rate_hz = rate_hz
        self.tick_s = speed / rate_hz  # simulated seconds per cycle at the nominal rate
        self.unlock_delay_s = unlock_delay_s
        self.controller_version = controller_version
        self.checker = CollisionChecker(layout)
        self.planner = Planner(self.checker)
        self.q = np.asarray(q_start, dtype=float).copy()
        self.qd: np.ndarray = np.zeros(6)
        self.target_q = self.q.copy()
        self.tcp_offset: tuple[float, ...] = layout.tcp_offset
        self.payload_kg = layout.tool_mass_kg
        self.payload_cog_m: tuple[float, ...] = layout.tool_cog_m
        self.robot_mode = RobotMode.RUNNING
        self.safety_mode = SafetyMode.NORMAL
        self.protective_stop_reason: str | None = None
        self._stopped_at_s = 0.0
        self.speed_fraction = 1.0
        self.sim_time_s = 0.0
        self.tick = 0
        # registers and IO
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.digital_out = 0  # bits 0-7 standard, 8-15 configurable, 16-17 tool
        self.digital_in = 0
        self.analog_out = [0.0, 0.0]
        # motion
        self._motion: Motion | None = None
        self._motion_t = 0.0
        self._motion_done: asyncio.Future[bool] | None = None
        self._servo_target: np.ndarray | None = None
        self._servo_time_s = 0.008
        self._speed_target: np.ndarray | None = None
        self._speed_accel = 1.0
        self._speed_now: np.ndarray = np.zeros(6)
        self._armed_stop_after_s: float | None = None
        # program
        self.program_name: str | None = None
        self._program: asyncio.Task[None] | None = None
        self.program_factory: Callable[[UrControllerSim, str], Coroutine[Any, Any, None]] | None
        self.program_factory = None
        self.messages: list[str] = []
        # cycle
        self._loop_task: asyncio.Task[None] | None = None
        self._tick_future: asyncio.Future[int] | None = None
        self.stalled = False
        self._outputs_tick = -1
        self._outputs: dict[str, Any] = {}

    # ------------------------------------------------------------------------- lifecycle

    async def start(self) -> None:
        if self._loop_task is None:
            self._loop_task = asyncio.create_task(self._run(), name="ur-controller-cycle")

    async def close(self) -> None:
        await self.stop_program()
        if self._loop_task is not None:
            self._loop_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._loop_task
            self._loop_task = None
        self._finish_motion(False)

    async def _run(self) -> None:
        last = self.clock.now_s()
        while True:
            await self.clock.sleep(self.tick_s)
            now = self.clock.now_s()
            dt = min(max(now - last, 0.0), 5 * self.tick_s)
            last = now
            self.step(dt)

    async def wait_tick(self) -> int:
        """Wait for the next control cycle (the script's ``sync()``)."""
        if self._tick_future is None or self._tick_future.done():
            self._tick_future = asyncio.get_running_loop().create_future()
        return await asyncio.shield(self._tick_future)

    sync = wait_tick

    # ---------------------------------------------------------------------------- cycle

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` simulated seconds (one control cycle)."""
        q_prev = self.q.copy()
        self.sim_time_s += dt
        if self.safety_mode == SafetyMode.NORMAL:
            if self._motion is not None:
                self._step_motion(dt)
            elif self._servo_target is not None:
                self._step_servo(dt)
            elif self._speed_target is not None:
                self._step_speed(dt)
        self.qd = (self.q - q_prev) / dt if dt > 0 else np.zeros(6)
        self.tick += 1
        fut, self._tick_future = self._tick_future, None
        if fut is not None and not fut.done():
            fut.set_result(self.tick)

    def _step_motion(self, dt: float) -> None:
        m = self._motion
        assert m is not None
        self._motion_t += dt * self.speed_fraction
        self.q = m.q_at(self._motion_t)
        armed = self._armed_stop_after_s
        if armed is not None and self._motion_t >= armed:
            self._armed_stop_after_s = None
            self.protective_stop("injected fault: protective stop during a move")
            return
        if self._motion_t >= m.duration_s:
            if m.stop_s is not None:
                self.protective_stop(m.stop_reason or "safety")
            else:
                self.q = m.target_q.copy()
                self._finish_motion(True)

    def _check_step(self, q_new: np.ndarray) -> bool:
        if not kin.within_limits(q_new):
            self.protective_stop("joint limit")
            return False
        contacts = self.checker.contacts(q_new)
        if contacts:
            self.protective_stop(f"collision: {contacts[0]}")
            return False
        return True

    def _step_servo(self, dt: float) -> None:
        assert self._servo_target is not None
        limit = kin.MAX_JOINT_SPEED_RAD_S * dt * self.speed_fraction
        q_new = self.q + np.clip(self._servo_target - self.q, -limit, limit)
        if self._check_step(q_new):
            self.q = q_new

    def _step_speed(self, dt: float) -> None:
        assert self._speed_target is not None
        dv = self._speed_accel * dt
        self._speed_now = self._speed_now + np.clip(
            self._speed_target * self.speed_fraction - self._speed_now, -dv, dv
        )
        q_new = self.q + self._speed_now * dt
        if self._check_step(q_new):
            self.q = q_new

    # --------------------------------------------------------------------------- motion

    def _finish_motion(self, ok: bool) -> None:
        self._motion = None
        fut, self._motion_done = self._motion_done, None
        if fut is not None and not fut.done():
            fut.set_result(ok)

    def begin(self, motion: Motion) -> asyncio.Future[bool]:
        """Start a motion (replacing any other) and return a future: True when it completed,
        False when something stopped it."""
        self._finish_motion(False)
        self._servo_target = None
        self._speed_target = None
        if self.safety_mode != SafetyMode.NORMAL:
            fut: asyncio.Future[bool] = asyncio.get_running_loop().create_future()
            fut.set_result(False)
            return fut
        self._motion = motion
        self._motion_t = 0.0
        self.target_q = motion.target_q.copy()
        self._motion_done = asyncio.get_running_loop().create_future()
        return self._motion_done

    async def execute(self, motion: Motion) -> bool:
        """Run a motion to its end. Cancelling the caller leaves the motion running."""
        return await asyncio.shield(self.begin(motion))

    def stop_motion(self, decel: float, linear: bool = False) -> asyncio.Future[bool]:
        """stopj (rad/s^2) or stopl (m/s^2): decelerate from the present velocity."""
        if linear:
            plan = self.planner.stop_linear(self.q, self.qd, decel, self.tcp_offset)
        else:
            plan = self.planner.stop(self.q, self.qd, decel)
        return self.begin(plan)

    def set_servo_target(self, q: Vec, time_s: float) -> None:
        self._finish_motion(False)
        self._speed_target = None
        self._servo_target = np.asarray(q, float).copy()
        self.target_q = self._servo_target.copy()
        self._servo_time_s = max(time_s, 1e-3)

    def set_speed_target(self, qd: Vec, accel: float) -> None:
        self._finish_motion(False)
        self._servo_target = None
        if self._speed_target is None:
            self._speed_now = self.qd.copy()
        self._speed_target = np.asarray(qd, float).copy()
        self._speed_accel = max(accel, 1e-3)

    def end_servo_and_speed(self) -> None:
        self._servo_target = None
        self._speed_target = None

    @property
    def moving(self) -> bool:
        return self._motion is not None or bool(np.any(np.abs(self.qd) > 1e-6))

    def arm_protective_stop(self, after_s: float) -> None:
        """Fault: the next (or present) move ends in a protective stop ``after_s`` into it."""
        self._armed_stop_after_s = max(0.0, after_s) + (self._motion_t if self._motion else 0.0)

    # --------------------------------------------------------------------------- safety

    def protective_stop(self, reason: str) -> None:
        if self.safety_mode == SafetyMode.PROTECTIVE_STOP:
            return
        log.warning("protective stop: %s", reason)
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self.protective_stop_reason = reason
        self._stopped_at_s = self.sim_time_s
        self.qd = np.zeros(6)
        self.end_servo_and_speed()
        self._finish_motion(False)
        self.messages.append(f"Protective stop: {reason}")
        self._cancel_program()

    def unlock_protective_stop(self) -> str:
        """The dashboard's unlock; returns its answer line."""
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP:
            return "Protective stop releasing"
        if self.sim_time_s - self._stopped_at_s < self.unlock_delay_s:
            return UNLOCK_TOO_EARLY
        self.safety_mode = SafetyMode.NORMAL
        self.protective_stop_reason = None
        return "Protective stop releasing"

    # -------------------------------------------------------------------------- program

    @property
    def program_running(self) -> bool:
        return self._program is not None and not self._program.done()

    def start_program(self, name: str, body: Coroutine[Any, Any, None]) -> bool:
        """Run a program (replacing a running one). Refused while protectively stopped."""
        self._cancel_program()
        if self.safety_mode != SafetyMode.NORMAL or self.robot_mode != RobotMode.RUNNING:
            body.close()
            self.messages.append(f"program {name} not started: robot not ready")
            return False
        self.program_name = name
        self._program = asyncio.create_task(self._guard(name, body), name=f"program-{name}")
        return True

    async def _guard(self, name: str, body: Coroutine[Any, Any, None]) -> None:
        try:
            await body
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # a script runtime error stops the program, as on PolyScope
            log.warning("program %s stopped: %s", name, exc)
            self.messages.append(f"Runtime error in {name}: {exc}")

    def _cancel_program(self) -> None:
        if self._program is not None and not self._program.done():
            self._program.cancel()
        self.end_servo_and_speed()

    async def stop_program(self) -> None:
        """The program is stopped (dashboard ``stop``, power off, a restart): the arm
        decelerates and stays, as a stopped program leaves it, instead of going on to the
        target of the move it was in."""
        task = self._program
        self._cancel_program()
        if self._motion is not None and self.safety_mode == SafetyMode.NORMAL:
            self.stop_motion(PROGRAM_STOP_DECEL_RAD_S2)
        if task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    # ----------------------------------------------------------------------- RTDE side

    def stream_stalled(self) -> bool:
        return self.stalled

    def tcp_pose(self, q: Vec | None = None) -> tuple[float, ...]:
        return kin.fk_pose(self.q if q is None else q, self.tcp_offset)

    def _snapshot(self) -> dict[str, Any]:
        running = self.program_running
        pstop = self.safety_mode == SafetyMode.PROTECTIVE_STOP
        q = tuple(float(v) for v in self.q)
        qd = tuple(float(v) for v in self.qd)
        pose = self.tcp_pose()
        dt = 1e-3
        pose2 = self.tcp_pose(self.q + self.qd * dt)
        tcp_speed = tuple((b - a) / dt for a, b in zip(pose, pose2, strict=True))
        return {
            "timestamp": self.sim_time_s,
            "actual_q": q,
            "target_q": tuple(float(v) for v in self.target_q),
            "actual_qd": qd,
            "target_qd": qd,
            "actual_TCP_pose": pose,
            "target_TCP_pose": self.tcp_pose(self.target_q),
            "actual_TCP_speed": tcp_speed,
            "target_TCP_speed": tcp_speed,
            "joint_mode": (253,) * 6,
            "joint_temperatures": (30.0,) * 6,
            "robot_mode": int(self.robot_mode),
            "safety_mode": int(self.safety_mode),
            "safety_status": int(self.safety_mode),
            "runtime_state": int(RuntimeState.PLAYING if running else RuntimeState.STOPPED),
            "robot_status_bits": 1 | (2 if running else 0),
            "safety_status_bits": (4 | 1024) if pstop else 1,
            "speed_scaling": 0.0 if pstop else 1.0,
            "target_speed_fraction": self.speed_fraction,
            "actual_digital_output_bits": self.digital_out,
            "actual_digital_input_bits": self.digital_in,
            "standard_analog_output0": self.analog_out[0],
            "standard_analog_output1": self.analog_out[1],
            "payload": self.payload_kg,
            "payload_cog": self.payload_cog_m,
            "actual_main_voltage": 48.0,
            "actual_robot_voltage": 48.0,
            "tool_output_voltage": 24,
        }

    def output_values(self, names: list[str]) -> list[Any]:
        if self._outputs_tick != self.tick:
            self._outputs = self._snapshot()
            self._outputs_tick = self.tick
        out = []
        for n in names:
            v = self._outputs.get(n)
            if v is None:
                v = self._register_value(n)
            out.append(v)
        return out

    def _register_value(self, name: str) -> Any:
        from sim.robot.rtde_fields import OUTPUT_TYPES

        for prefix, store in (
            ("output_int_register_", self.out_int),
            ("output_double_register_", self.out_double),
            ("input_int_register_", self.in_int),
            ("input_double_register_", self.in_double),
        ):
            if name.startswith(prefix):
                return store[int(name[len(prefix) :])]
        t = OUTPUT_TYPES.get(name, "DOUBLE")
        if t == "VECTOR6D":
            return (0.0,) * 6
        if t == "VECTOR3D":
            return (0.0,) * 3
        if t.startswith("VECTOR6"):
            return (0,) * 6
        return 0.0 if t == "DOUBLE" else (False if t == "BOOL" else 0)

    def apply_inputs(self, values: Mapping[str, Any]) -> None:
        for name, v in values.items():
            if name.startswith("input_int_register_"):
                self.in_int[int(name[19:])] = int(v)
            elif name.startswith("input_double_register_"):
                self.in_double[int(name[22:])] = float(v)
        for field, shift in (("standard", 0), ("configurable", 8), ("tool", 16)):
            mask = values.get(f"{field}_digital_output_mask")
            if mask:
                bits = int(values.get(f"{field}_digital_output", 0))
                self.digital_out = (self.digital_out & ~(mask << shift)) | ((bits & mask) << shift)
        if values.get("speed_slider_mask") == 1 and "speed_slider_fraction" in values:
            self.speed_fraction = float(min(max(values["speed_slider_fraction"], 0.0), 1.0))
        amask = values.get("standard_analog_output_mask")
        if amask:
            for i in (0, 1):
                key = f"standard_analog_output_{i}"
                if amask & (1 << i) and key in values:
                    self.analog_out[i] = float(values[key])
