"""A native copy of ur-rtde's control script (``def rtde_control(): ... end``) and a tiny URScript
subset for other programs.

The twin has no URScript interpreter. It recognises the uploaded control script and reads what
changes between ur-rtde releases from the text itself: the register offsets (``reg_offset_float``
and ``reg_offset_int``), the command numbers of ``process_cmd`` (each ``elif cmd == N:`` block is
named by its first ``textmsg``/comment), the realtime command set of the main loop, and the
``movej``/``movel`` lines injected into ``exec_move_path``. Then it runs the script's main loop
natively, speaking to the client only through the RTDE registers, as the real script does.
"""

from __future__ import annotations

import ast
import asyncio
import logging
import re
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from cell.geometry import kinematics as kin
from sim.robot.motion import MotionError

if TYPE_CHECKING:
    from sim.robot.controller import UrControllerSim

log = logging.getLogger(__name__)


class ScriptRuntimeError(Exception):
    """What a URScript runtime error is: the program stops."""


@dataclass(frozen=True)
class PathMove:
    kind: str  # "movej" | "movel"
    target: tuple[float, ...]
    a: float
    v: float
    progress: int | None = None  # the signal_async_progress() value before this move


@dataclass(frozen=True)
class ControlScript:
    """What the twin reads from an uploaded ur-rtde control script."""

    float_offset: int
    int_offset: int
    commands: dict[int, str]
    realtime: frozenset[int]
    path: tuple[PathMove, ...] = field(default=())


_BLOCK = re.compile(r"^\s*(?:el)?if cmd == (\d+):", re.M)
_LABEL = re.compile(r'textmsg\("([^"]+)"|#\s*(\w+)|exec_stopl_stopj\(cmd,\s*"(\w+)')
_MOVE = re.compile(
    r"^\s*(movej|movel)\((p?)\[([^\]]*)\]\s*,\s*a=([-\d.e+]+)\s*,\s*v=([-\d.e+]+)", re.M
)
_PROGRESS = re.compile(r"signal_async_progress\((\d+)\)")


def _offset(text: str, name: str) -> int:
    m = re.search(rf"global {name}\s*=\s*(?:#[^\n]*\n)?\s*(\d+)", text)
    return int(m.group(1)) if m else 0


def recognise(name: str, text: str) -> ControlScript | None:
    """The control script's facts, or None when ``text`` is not ur-rtde's control script."""
    if name != "rtde_control" or "NODE_CONTROL_LOOP_BEGINS" not in text:
        return None
    body = text.split("def process_cmd(cmd):", 1)[-1].split("# HEADER_END", 1)[0]
    starts = list(_BLOCK.finditer(body))
    commands: dict[int, str] = {}
    for i, m in enumerate(starts):
        block = body[m.end() : starts[i + 1].start() if i + 1 < len(starts) else len(body)]
        label = _LABEL.search(block)
        if label is None:
            continue
        word = next(g for g in label.groups() if g)
        word = "stop_script" if "stop script" in word.lower() else word.split()[0].strip(":")
        commands.setdefault(int(m.group(1)), word.lower())
    loop = text.split("NODE_CONTROL_LOOP_BEGINS", 1)[-1]
    rt_line = re.search(r"if (cmd == \d+(?: or cmd == \d+)*):", loop)
    realtime = (
        frozenset(int(n) for n in re.findall(r"\d+", rt_line.group(1))) if rt_line else frozenset()
    )
    path = parse_path(text.split("def exec_move_path():", 1)[-1].split("\n    end", 1)[0])
    return ControlScript(
        _offset(text, "reg_offset_float"), _offset(text, "reg_offset_int"), commands, realtime, path
    )


def parse_path(text: str) -> tuple[PathMove, ...]:
    moves: list[PathMove] = []
    pending: int | None = None
    for line in text.splitlines():
        pm = _PROGRESS.search(line)
        if pm:
            pending = int(pm.group(1))
            continue
        m = _MOVE.match(line)
        if m:
            target = tuple(float(x) for x in m.group(3).split(","))
            moves.append(
                PathMove(m.group(1), target, float(m.group(4)), float(m.group(5)), pending)
            )
            pending = None
    return tuple(moves)


class ControlLoop:
    """The control script's main loop and command handlers, run natively on the controller."""

    def __init__(self, ctl: UrControllerSim, script: ControlScript) -> None:
        self.ctl = ctl
        self.s = script
        self.move_task: asyncio.Task[None] | None = None
        self.async_wr_count = 0
        self.async_op_id = 0
        self.stop_type = 0

    # registers, offset as the script does
    def rf(self, i: int) -> float:
        return self.ctl.in_double[i + self.s.float_offset]

    def ri(self, i: int) -> int:
        return self.ctl.in_int[i + self.s.int_offset]

    def wi(self, i: int, v: int) -> None:
        self.ctl.out_int[i + self.s.int_offset] = int(v)

    def wf(self, i: int, v: float) -> None:
        self.ctl.out_double[i + self.s.float_offset] = float(v)

    def vec(self, start: int) -> tuple[float, ...]:
        return tuple(self.rf(start + k) for k in range(6))

    def out_vec(self, values: kin.Vec) -> None:
        for k, v in enumerate(values):
            self.wf(k, v)

    def progress(self, value: int) -> None:
        """write_async_progress_register: op id bits 24-30, write count 16-23, running bit 15."""
        self.async_wr_count = (self.async_wr_count + 1) % 128
        if value == 0:
            self.async_op_id = (self.async_op_id + 1) % 128
        reg = self.async_wr_count * 65536 + self.async_op_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self.wi(2, reg)

    async def run(self) -> None:
        self.ctl.messages.append("RTDE Control Script Loaded (native copy in the twin)")
        self.progress(-1)
        self.wi(0, 1)
        executing = False
        keep_running = True
        try:
            while keep_running:
                cmd = self.ri(0)
                if cmd in self.s.realtime:
                    keep_running = await self.process(cmd)
                    self.wi(0, 1)
                elif cmd == 0:
                    executing = False
                    self.wi(0, 1)
                else:
                    if not executing:
                        keep_running = await self.process(cmd)
                    executing = True
                await self.ctl.sync()
        finally:
            if self.move_task is not None:
                self.move_task.cancel()

    async def _motion(self, kind: str, target: kin.Vec, v: float, a: float) -> bool:
        ctl = self.ctl
        try:
            if kind == "movej":
                plan = ctl.planner.movej(ctl.q, target, v, a)
            else:
                plan = ctl.planner.movel(ctl.q, target, v, a, ctl.tcp_offset)
        except MotionError as exc:
            raise ScriptRuntimeError(str(exc)) from exc
        return await ctl.execute(plan)

    def _target(self, kind: str, values: tuple[float, ...]) -> tuple[str, tuple[float, ...]]:
        """movej_ik and movel_fk convert their target; returns (motion kind, target)."""
        if kind == "movej_ik":
            q = kin.ik_nearest(values, self.ctl.q, self.ctl.tcp_offset)
            if q is None:
                raise ScriptRuntimeError("get_inverse_kin: no solution")
            return "movej", q
        if kind == "movel_fk":
            return "movel", kin.fk_pose(values, self.ctl.tcp_offset)
        return kind, values

    def stop_async_move(self) -> None:
        if self.move_task is not None and not self.move_task.done():
            self.move_task.cancel()
            self.progress(-1)
        self.move_task = None

    async def _move_thread(
        self, moves: list[tuple[str, tuple[float, ...], float, float, int | None]]
    ) -> None:
        try:
            for kind, target, v, a, prog in moves:
                if prog is not None:
                    self.progress(prog)
                if not await self._motion(kind, target, v, a):
                    break
        finally:
            self.move_task = None
        self.progress(-1)

    async def _moves(
        self,
        moves: list[tuple[str, tuple[float, ...], float, float, int | None]],
        asynchronous: bool,
    ) -> None:
        self.stop_async_move()
        if asynchronous:
            # "started" is written before the command is acknowledged, so a client polling
            # the progress right after the call sees the operation running
            self.progress(0)
            self.move_task = asyncio.create_task(self._move_thread(moves), name="move_thrd")
            return
        for kind, target, v, a, prog in moves:
            if prog is not None:
                self.progress(prog)
            if not await self._motion(kind, target, v, a):
                return

    async def process(self, cmd: int) -> bool:
        name = self.s.commands.get(cmd, "")
        ctl = self.ctl
        if name in ("movej", "movej_ik", "movel", "movel_fk"):
            kind, target = self._target(name, self.vec(0))
            await self._moves([(kind, target, self.rf(6), self.rf(7), None)], self.ri(1) == 1)
        elif name == "move_path":
            moves = [(m.kind, m.target, m.v, m.a, m.progress) for m in self.s.path]
            await self._moves(moves, self.ri(1) == 1)
        elif name in ("stopl", "stopj"):
            self.stop_async_move()
            self.stop_type = 1 if name == "stopl" else 0
            fut = ctl.stop_motion(self.rf(0), linear=name == "stopl")
            if self.ri(1) != 1:
                await asyncio.shield(fut)
        elif name == "speedj":
            ctl.set_speed_target(self.vec(0), self.rf(6))
        elif name == "servoj":
            ctl.set_servo_target(self.vec(0), self.rf(8))
        elif name in ("speed_stop", "servo_stop"):
            ctl.end_servo_and_speed()
            await asyncio.shield(ctl.stop_motion(self.rf(0), linear=name == "servo_stop"))
        elif name == "set_tcp":
            ctl.tcp_offset = self.vec(0)
        elif name == "set_payload":
            ctl.payload_kg = self.rf(0)
            cog = (self.rf(1), self.rf(2), self.rf(3))
            if any(cog):
                ctl.payload_cog_m = cog
        elif name in ("get_inverse_kin_args", "get_inverse_kin_default"):
            near = self.vec(6) if name == "get_inverse_kin_args" else ctl.q
            q = kin.ik_nearest(self.vec(0), near, ctl.tcp_offset)
            if q is None:
                raise ScriptRuntimeError("get_inverse_kin: no solution")
            self.out_vec(q)
        elif name == "get_forward_kinematics_default":
            self.out_vec(ctl.tcp_pose())
        elif name == "get_forward_kinematics_args":
            # the script reads the TCP offset from registers 6-11 even when the client sent only
            # the six joint values (stale values then), exactly as on a real controller
            self.out_vec(kin.fk_pose(self.vec(0), self.vec(6)))
        elif name == "get_tcp_offset":
            self.out_vec(ctl.tcp_offset)
        elif name == "pose_trans":
            t = kin.pose_to_matrix(self.vec(0)) @ kin.pose_to_matrix(self.vec(6))
            self.out_vec(kin.matrix_to_pose(t))
        elif name == "get_target_waypoint":
            self.out_vec(ctl.tcp_pose(ctl.target_q))
        elif name == "get_actual_joint_positions_history":
            self.out_vec(ctl.q)
        elif name == "get_steptime":
            self.wf(0, 1.0 / ctl.rate_hz)
        elif name == "get_joint_torques":
            self.out_vec((0.0,) * 6)
        elif name in ("get_inverse_kin_has_solution_default", "get_inverse_kin_has_solution_args"):
            self.wi(1, int(len(kin.ik(self.vec(0), ctl.tcp_offset)) > 0))
        elif name == "get_actual_tool_flange_pose":
            self.out_vec(kin.fk_pose(ctl.q))
        elif name == "is_pose_within_safety_limits":
            self.wi(1, int(len(kin.ik(self.vec(0), ctl.tcp_offset)) > 0))
        elif name == "is_joints_within_safety_limits":
            self.wi(1, int(kin.within_limits(self.vec(0))))
        elif name == "is_steady":
            self.wi(1, int(not ctl.moving))
        elif name == "protective_stop":
            ctl.protective_stop("protective_stop() called by the program")
        elif name == "stop_script":
            return False
        elif name:
            log.debug("control script command %s (%d) accepted without effect", name, cmd)
        else:
            log.info("control script command %d is unknown to the twin; done without effect", cmd)
        self.wi(0, 2)
        return True


# ------------------------------------------------------------------ other programs: a subset


def _number(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float | bool):
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_number(node.operand)
    if isinstance(node, ast.BinOp):
        a, b = _number(node.left), _number(node.right)
        ops = {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}
        for op, value in ops.items():
            if isinstance(node.op, op):
                return value
        if isinstance(node.op, ast.Div) and b != 0:
            return a / b
    if isinstance(node, ast.Name) and node.id in ("True", "False"):
        return float(node.id == "True")
    raise ScriptRuntimeError(f"expression not supported by the twin: {ast.dump(node)}")


async def run_simple_program(ctl: UrControllerSim, name: str, lines: list[str]) -> None:
    """Run a program of plain calls: movej, movel, stopj, stopl, sleep, textmsg, set_tcp,
    set_standard_digital_out, write_output_integer_register. Anything else is a runtime error
    (the program stops), so a test never believes the twin ran code it did not."""
    for raw in lines:
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith("def ") or line == "end":
            continue
        try:
            call = ast.parse(line.replace("p[", "["), mode="eval").body
        except SyntaxError as exc:
            raise ScriptRuntimeError(f"{name}: cannot run {line!r}") from exc
        if not isinstance(call, ast.Call) or not isinstance(call.func, ast.Name):
            raise ScriptRuntimeError(f"{name}: only plain calls are supported, got {line!r}")
        fn = call.func.id
        args = call.args
        kw = {k.arg: _number(k.value) for k in call.keywords if k.arg}
        if fn == "textmsg":
            ctl.messages.append(line)
        elif fn in ("movej", "movel") and args and isinstance(args[0], ast.List):
            target = tuple(_number(e) for e in args[0].elts)
            is_pose = "p[" in line
            v, a = (
                kw.get("v", 1.05 if fn == "movej" else 0.25),
                kw.get("a", 1.4 if fn == "movej" else 1.2),
            )
            if fn == "movej" and is_pose:
                q = kin.ik_nearest(target, ctl.q, ctl.tcp_offset)
                if q is None:
                    raise ScriptRuntimeError("movej: inverse kinematics failed")
                target = q
            try:
                plan = (
                    ctl.planner.movej(ctl.q, target, v, a)
                    if fn == "movej"
                    else ctl.planner.movel(ctl.q, target, v, a, ctl.tcp_offset)
                )
            except MotionError as exc:
                raise ScriptRuntimeError(str(exc)) from exc
            if not await ctl.execute(plan):
                return
        elif fn in ("stopj", "stopl") and args:
            await asyncio.shield(ctl.stop_motion(_number(args[0]), linear=fn == "stopl"))
        elif fn == "sleep" and args:
            await ctl.clock.sleep(_number(args[0]))
        elif fn == "set_tcp" and args and isinstance(args[0], ast.List):
            ctl.tcp_offset = tuple(_number(e) for e in args[0].elts)
        elif fn == "set_standard_digital_out" and len(args) == 2:
            bit = int(_number(args[0]))
            on = _number(args[1]) != 0
            ctl.digital_out = (
                (ctl.digital_out | (1 << bit)) if on else (ctl.digital_out & ~(1 << bit))
            )
        elif fn == "write_output_integer_register" and len(args) == 2:
            ctl.out_int[int(_number(args[0]))] = int(_number(args[1]))
        else:
            raise ScriptRuntimeError(f"{name}: {fn}() is not supported by the twin")


def program_body(ctl: UrControllerSim, name: str, text: str) -> Coroutine[Any, Any, None]:
    """The coroutine that runs one uploaded program."""
    script = recognise(name, text)
    if script is not None:
        return ControlLoop(ctl, script).run()
    return run_simple_program(ctl, name, text.splitlines())
