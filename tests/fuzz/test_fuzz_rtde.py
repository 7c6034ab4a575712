"""Fuzzing the RTDE emulator's package parser (sim.robot.rtde_server over rtde_fields): any
sequence of packages, near-valid or not, is answered in well-formed packages or ignored; a setup
is granted or refused with recipe id 0 and the fields at fault named (NOT_FOUND, IN_USE); the
controller only ever receives typed, finite values of a recipe's own fields, a whole package or
nothing; a byte stream with a broken frame ends the connection quietly."""

from __future__ import annotations

import asyncio
import contextlib
import math
import struct
from collections.abc import Mapping
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.robot import rtde_server as R
from sim.robot.rtde_fields import FORMATS, INPUT_TYPES, OUTPUT_TYPES


class Backend:
    controller_version = (5, 21, 0, 0)
    rate_hz = 500.0

    def __init__(self) -> None:
        self.applied: list[dict[str, Any]] = []
        self._never = asyncio.Event()

    def output_values(self, names: list[str]) -> list[Any]:
        return [0 for _ in names]

    def apply_inputs(self, values: Mapping[str, Any]) -> None:
        self.applied.append(dict(values))

    def stream_stalled(self) -> bool:
        return False

    async def wait_tick(self) -> int:
        await self._never.wait()  # no tick: these tests judge the parser, not the stream
        return 0


class Writer:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, data: bytes) -> None:
        self.data += data

    async def drain(self) -> None:
        return None

    def close(self) -> None:
        return None


NAMES = st.one_of(
    st.sampled_from(sorted(INPUT_TYPES)),
    st.sampled_from(sorted(OUTPUT_TYPES)),
    st.sampled_from(["", " ", "nope", "actual_q,", ",,", "timestamp ", "é"]),
    st.text(max_size=12),
)
DOUBLES = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([5e-324, 1e-320, 0.0])


def name_list(names: list[str]) -> bytes:
    return ",".join(names).encode("utf-8", "surrogatepass")


@st.composite
def packages(draw: st.DrawFn) -> tuple[int, bytes]:
    kind = draw(
        st.sampled_from([R.SETUP_OUTPUTS, R.SETUP_INPUTS, R.DATA_PACKAGE, R.DATA_PACKAGE])
        | st.sampled_from([R.REQUEST_PROTOCOL_VERSION, R.GET_URCONTROL_VERSION, R.TEXT_MESSAGE])
        | st.sampled_from([R.START, R.PAUSE])
        | st.integers(0, 255)
    )
    if kind == R.SETUP_OUTPUTS:
        freq = (
            struct.pack(">d", draw(DOUBLES)) if draw(st.booleans()) else draw(st.binary(max_size=9))
        )
        return kind, freq + name_list(draw(st.lists(NAMES, max_size=5)))
    if kind == R.SETUP_INPUTS:
        return kind, name_list(draw(st.lists(NAMES, max_size=5)))
    if kind == R.DATA_PACKAGE:
        rid = draw(st.integers(0, 4))
        if draw(st.booleans()):  # values packed as some recipe's types would be
            types = draw(st.lists(st.sampled_from(sorted(FORMATS)), max_size=4))
            body = b""
            for t in types:
                fmt = struct.Struct(">" + FORMATS[t])
                doubles = {"DOUBLE": 1, "VECTOR3D": 3, "VECTOR6D": 6}
                if t in doubles:
                    body += fmt.pack(*[draw(DOUBLES) for _ in range(doubles[t])])
                else:
                    body += draw(st.binary(min_size=fmt.size, max_size=fmt.size))
            return kind, bytes([rid]) + body[: draw(st.integers(0, len(body)))]
        return kind, bytes([rid]) + draw(st.binary(max_size=60))
    return kind, draw(st.binary(max_size=20))


def replies(data: bytes) -> list[tuple[int, bytes]]:
    """The server's answers, checked to be whole packages."""
    out, i = [], 0
    while i < len(data):
        size, kind = R.HEADER.unpack_from(data, i)
        assert size >= R.HEADER.size and i + size <= len(data), data[i:]
        out.append((kind, bytes(data[i + R.HEADER.size : i + size])))
        i += size
    return out


def check_setup(kind: int, payload: bytes, answer: bytes) -> None:
    table = OUTPUT_TYPES if kind == R.SETUP_OUTPUTS else INPUT_TYPES
    rid, types = answer[0], answer[1:].decode().split(",") if answer[1:] else []
    names = R.RtdeServer._names(payload[8:] if kind == R.SETUP_OUTPUTS else payload)
    assert len(types) == len(names)
    for n, t in zip(names, types, strict=True):
        assert t in (table.get(n), "NOT_FOUND", "IN_USE"), (n, t)
        assert (t == "NOT_FOUND") == (n not in table)
    if rid:
        assert names and all(t == table[n] for n, t in zip(names, types, strict=True))


@given(st.lists(packages(), min_size=1, max_size=12))
def test_any_packages_are_answered_whole_and_inputs_reach_the_controller_typed(
    pkgs: list[tuple[int, bytes]],
) -> None:
    async def run() -> None:
        backend = Backend()
        server = R.RtdeServer(backend, port=0)
        other = R._Session(Writer())  # type: ignore[arg-type]
        server._handle(other, R.SETUP_INPUTS, b"speed_slider_mask,speed_slider_fraction")
        writer = Writer()
        session = R._Session(writer)  # type: ignore[arg-type]
        try:
            for kind, payload in pkgs:
                before = len(writer.data)
                server._handle(session, kind, payload)
                for rkind, answer in replies(bytes(writer.data[before:])):
                    assert rkind == kind
                    if kind in (R.SETUP_INPUTS, R.SETUP_OUTPUTS):
                        check_setup(kind, payload, answer)
            for values in backend.applied:
                recipes = [set(names) for names, _ in session.inputs.values()]
                assert any(set(values) <= names for names in recipes), values
                for name, value in values.items():
                    vector = INPUT_TYPES[name].startswith("VECTOR")
                    assert isinstance(value, tuple) == vector
                    for v in value if vector else (value,):
                        assert not isinstance(v, float) or math.isfinite(v), (name, value)
        finally:
            server._end(session)
            server._end(other)
            await asyncio.sleep(0)

    asyncio.run(run())


@given(st.lists(packages(), max_size=6), st.binary(max_size=12))
def test_a_byte_stream_ends_quietly_whatever_its_framing(
    pkgs: list[tuple[int, bytes]], tail: bytes
) -> None:
    stream = b"".join(R.HEADER.pack(len(p) + R.HEADER.size, k) + p for k, p in pkgs) + tail

    async def run() -> None:
        server = R.RtdeServer(Backend(), port=0)
        reader = asyncio.StreamReader()
        reader.feed_data(stream)
        reader.feed_eof()
        # the peer went away mid-package: the link ends (LoopbackServer's rule)
        with contextlib.suppress(asyncio.IncompleteReadError):
            await server.handle(reader, Writer())  # type: ignore[arg-type]

    asyncio.run(run())


# ------------------------------------------------------------- what the fuzzing found (plain)


def setup(server: R.RtdeServer, session: R._Session, kind: int, payload: bytes) -> bytes:
    writer = session.writer
    before = len(writer.data)  # type: ignore[attr-defined]
    server._handle(session, kind, payload)
    (_, answer), *_ = replies(bytes(writer.data[before:]))  # type: ignore[attr-defined]
    return answer


@pytest.mark.parametrize("frequency", [5e-324, 1e-320, float("nan"), float("inf"), -1.0])
def test_found_a_frequency_near_zero_or_no_rate_at_all(frequency: float) -> None:
    async def run() -> bytes:
        server, session = R.RtdeServer(Backend(), port=0), R._Session(Writer())  # type: ignore[arg-type]
        # 1e-320 Hz was an OverflowError (500 / 1e-320 is inf) that dropped the connection
        payload = struct.pack(">d", frequency) + b"timestamp"
        return setup(server, session, R.SETUP_OUTPUTS, payload)

    answer = asyncio.run(run())
    if math.isfinite(frequency) and frequency > 0:
        assert answer == b"\x01DOUBLE"  # the slowest stream the emulator serves
    else:
        assert answer == b"\x00DOUBLE"


def test_found_recipe_ids_run_out_after_255_and_are_refused() -> None:
    async def run() -> None:
        server, session = R.RtdeServer(Backend(), port=0), R._Session(Writer())  # type: ignore[arg-type]
        payload = struct.pack(">d", 125.0) + b"timestamp"
        ids = [setup(server, session, R.SETUP_OUTPUTS, payload)[0] for _ in range(256)]
        assert ids[:255] == list(range(1, 256)) and ids[255] == 0  # was bytes([256])'s ValueError
        ids = [
            setup(server, session, R.SETUP_INPUTS, b"input_int_register_0")[0] for _ in range(256)
        ]
        assert ids[255] == 0

    asyncio.run(run())


def test_found_a_nan_input_is_not_applied() -> None:
    async def run() -> list[dict[str, Any]]:
        backend = Backend()
        server, session = R.RtdeServer(backend, port=0), R._Session(Writer())  # type: ignore[arg-type]
        rid = setup(server, session, R.SETUP_INPUTS, b"speed_slider_mask,speed_slider_fraction")[0]
        server._handle(session, R.DATA_PACKAGE, bytes([rid]) + struct.pack(">Id", 1, math.nan))
        server._handle(session, R.DATA_PACKAGE, bytes([rid]) + struct.pack(">Id", 1, 0.5))
        return backend.applied

    # the NaN fraction was applied (and min/max kept it NaN: the robot's speed became NaN)
    assert asyncio.run(run()) == [{"speed_slider_mask": 1, "speed_slider_fraction": 0.5}]


def test_found_a_package_shorter_than_its_header_ends_the_connection() -> None:
    async def run() -> bytes:
        server, writer = R.RtdeServer(Backend(), port=0), Writer()
        reader = asyncio.StreamReader()
        reader.feed_data(
            R.HEADER.pack(1, R.REQUEST_PROTOCOL_VERSION) + R.HEADER.pack(5, 86) + b"\x00\x02"
        )
        reader.feed_eof()
        await server.handle(reader, writer)  # type: ignore[arg-type]
        return bytes(writer.data)

    assert asyncio.run(run()) == b""  # it was read as an empty package and the stream went on
