"""RTDE (protocol version 2) on port 30004: recipes, the output stream, inputs into the controller.

Each package is ``uint16 size`` (header included, big-endian), ``uint8 type``, payload. Output
recipes are streamed as ``U`` packages after ``S``; input ``U`` packages are applied to the
controller at once, with or without ``S`` (``rtde_io`` never sends ``S``). Input fields are owned
by one connection at a time: a second connection asking for a field in use is answered
``IN_USE``, as on a real controller (a second control interface fails the same way).

Bad input: a setup the emulator cannot serve (an unknown name, a frequency that is no rate, no
recipe id left) is answered with recipe id 0 and the types, ``NOT_FOUND``/``IN_USE`` naming the
fields at fault; an input package with a non-finite double is logged and applied not at all; a
package whose size is below its own header puts the stream out of step and ends the connection.
"""

from __future__ import annotations

import asyncio
import logging
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from cell.protocols.loopback import LOOPBACK, LoopbackServer
from sim.robot.rtde_fields import (
    INPUT_TYPES,
    OUTPUT_TYPES,
    flatten,
    recipe_format,
    unpack_lenient,
)

log = logging.getLogger(__name__)

RTDE_PORT = 30004
HEADER = struct.Struct(">HB")
MAX_RECIPES = 255
"""Recipe ids are one byte; 0 means refused."""
MAX_EVERY = 1e6
"""The slowest output stream, in controller ticks a package (a frequency near 0 Hz)."""

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")


def _finite(value: Any) -> bool:
    values = value if isinstance(value, tuple) else (value,)
    return all(not isinstance(v, float) or math.isfinite(v) for v in values)


class RtdeBackend(Protocol):
    """What the RTDE server needs from the controller."""

    controller_version: tuple[int, int, int, int]
    rate_hz: float

    def output_values(self, names: list[str]) -> list[Any]: ...

    def apply_inputs(self, values: Mapping[str, Any]) -> None: ...

    def stream_stalled(self) -> bool: ...

    async def wait_tick(self) -> int:
        """Wait for the controller's next control cycle; returns its number."""
        ...


@dataclass
class _OutputRecipe:
    names: list[str]
    types: list[str]
    packer: struct.Struct
    every_ticks: int


@dataclass
class _Session:
    writer: asyncio.StreamWriter
    outputs: dict[int, _OutputRecipe] = field(default_factory=dict)
    inputs: dict[int, tuple[list[str], list[str]]] = field(default_factory=dict)
    next_output_id: int = 1
    next_input_id: int = 1
    started: bool = False
    stream: asyncio.Task[None] | None = None


class RtdeServer(LoopbackServer):
    """Serves RTDE for one controller."""

    def __init__(self, backend: RtdeBackend, host: str = LOOPBACK, port: int = RTDE_PORT):
        super().__init__(host=host, port=port)
        self._backend = backend
        self._owners: dict[str, _Session] = {}

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        session = _Session(writer)
        try:
            while True:
                head = await reader.readexactly(HEADER.size)
                size, kind = HEADER.unpack(head)
                if size < HEADER.size:  # the stream is out of step: nothing after it can be read
                    log.warning("RTDE package size %d is below its 3-byte header: hung up", size)
                    return
                payload = await reader.readexactly(size - HEADER.size)
                self._handle(session, kind, payload)
                await writer.drain()
        finally:
            self._end(session)

    def _end(self, session: _Session) -> None:
        if session.stream is not None:
            session.stream.cancel()
        for name in [n for n, s in self._owners.items() if s is session]:
            del self._owners[name]

    def _send(self, session: _Session, kind: int, payload: bytes) -> None:
        session.writer.write(HEADER.pack(HEADER.size + len(payload), kind) + payload)

    def _handle(self, session: _Session, kind: int, payload: bytes) -> None:
        if kind == REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack_from(">H", payload) if len(payload) >= 2 else (0,)
            self._send(session, kind, bytes([1 if version in (1, 2) else 0]))
        elif kind == GET_URCONTROL_VERSION:
            self._send(session, kind, struct.pack(">4I", *self._backend.controller_version))
        elif kind == SETUP_OUTPUTS:
            self._setup_outputs(session, payload)
        elif kind == SETUP_INPUTS:
            self._setup_inputs(session, payload)
        elif kind == START:
            session.started = True
            if session.stream is None or session.stream.done():
                session.stream = asyncio.create_task(self._stream(session), name="rtde-stream")
            self._send(session, kind, b"\x01")
        elif kind == PAUSE:
            session.started = False
            if session.stream is not None:
                session.stream.cancel()
                session.stream = None
            self._send(session, kind, b"\x01")
        elif kind == DATA_PACKAGE and payload:
            recipe = session.inputs.get(payload[0])
            if recipe is None:
                log.debug("RTDE data package for input recipe %d, not set up: ignored", payload[0])
                return
            names, types = recipe
            values = unpack_lenient(payload[1:], names, types)
            bad = [n for n, v in values.items() if not _finite(v)]
            if bad:  # applied whole or not at all
                log.warning("RTDE input package refused: %s not finite", ", ".join(bad))
                return
            self._backend.apply_inputs(values)
        elif kind == TEXT_MESSAGE:
            log.info("RTDE text message from client: %r", payload)
        else:
            log.debug("RTDE package type %r ignored", chr(kind))

    @staticmethod
    def _names(text: bytes) -> list[str]:
        return [n.strip() for n in text.decode("ascii", "replace").split(",") if n.strip()]

    def _setup_outputs(self, session: _Session, payload: bytes) -> None:
        (frequency,) = struct.unpack_from(">d", payload) if len(payload) >= 8 else (0.0,)
        names = self._names(payload[8:])
        types = [OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
        # refused as a controller does (recipe id 0): an unknown name, no name, a frequency
        # that is no rate, or no recipe id left (one byte on the wire)
        bad_rate = not (math.isfinite(frequency) and frequency >= 0)
        if "NOT_FOUND" in types or not names or bad_rate or session.next_output_id > MAX_RECIPES:
            if bad_rate:
                log.warning("RTDE output recipe refused: frequency %r Hz", frequency)
            self._send(session, SETUP_OUTPUTS, b"\x00" + ",".join(types).encode())
            return
        rate = self._backend.rate_hz
        every = max(1, round(min(rate / frequency, MAX_EVERY))) if frequency > 0 else 1
        recipe_id = session.next_output_id
        session.next_output_id += 1
        session.outputs[recipe_id] = _OutputRecipe(names, types, recipe_format(types), every)
        self._send(session, SETUP_OUTPUTS, bytes([recipe_id]) + ",".join(types).encode())

    def _setup_inputs(self, session: _Session, payload: bytes) -> None:
        names = self._names(payload)
        types = []
        for n in names:
            owner = self._owners.get(n)
            if n not in INPUT_TYPES:
                types.append("NOT_FOUND")
            elif owner is not None and owner is not session:
                types.append("IN_USE")
            else:
                types.append(INPUT_TYPES[n])
        full = session.next_input_id > MAX_RECIPES
        if any(t in ("NOT_FOUND", "IN_USE") for t in types) or not names or full:
            self._send(session, SETUP_INPUTS, b"\x00" + ",".join(types).encode())
            return
        for n in names:
            self._owners[n] = session
        recipe_id = session.next_input_id
        session.next_input_id += 1
        session.inputs[recipe_id] = (names, types)
        self._send(session, SETUP_INPUTS, bytes([recipe_id]) + ",".join(types).encode())

    async def _stream(self, session: _Session) -> None:
        try:
            while session.started:
                tick = await self._backend.wait_tick()
                if self._backend.stream_stalled():
                    continue
                for recipe_id, r in session.outputs.items():
                    if tick % r.every_ticks:
                        continue
                    values = flatten(self._backend.output_values(r.names), r.types)
                    self._send(session, DATA_PACKAGE, bytes([recipe_id]) + r.packer.pack(*values))
                if session.writer.transport.get_write_buffer_size() > 1 << 20:
                    # a client that stopped reading: drop it rather than buffer without end
                    session.writer.close()
                    return
        except (ConnectionError, asyncio.CancelledError):
            pass
