"""Fuzzing the JSON-lines framing (cell.protocols.jsonlines) under the controller's operator port
(cell.operator_port): every line gets one JSON answer, ``{"ok": true, ...}`` or ``{"ok": false,
"error": TEXT}`` naming what is wrong; a refused request queues nothing and acknowledges nothing;
the port keeps serving after any line."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from fakes import make
from hypothesis import given
from hypothesis import strategies as st

from cell.operator_port import OPERATOR_COMMANDS, operator_server
from cell.protocols.jsonlines import MAX_LINE
from cell.status import AlarmCode

from .strategies import NASTY

CODES = [int(c) for c in AlarmCode]
REQUESTS = st.one_of(
    st.fixed_dictionaries(
        {"cmd": st.just("command")},
        optional={
            "name": st.sampled_from([*OPERATOR_COMMANDS, "RESET", "complete", "launch"]) | NASTY,
            "by": NASTY,
        },
    ),
    st.fixed_dictionaries(
        {"cmd": st.just("acknowledge")},
        optional={"codes": st.lists(st.sampled_from(CODES) | NASTY, max_size=4) | NASTY},
    ),
    st.fixed_dictionaries({"cmd": st.sampled_from(["status", "stat", "", "STATUS"])}),
    st.dictionaries(st.sampled_from(["cmd", "name", "codes"]) | st.text(max_size=5), NASTY),
    NASTY,
)


def encode(value: Any) -> bytes:
    return json.dumps(value, allow_nan=True).encode()


LINES = st.one_of(
    REQUESTS.map(encode),
    REQUESTS.map(encode).flatmap(
        lambda b: st.integers(0, max(0, len(b) - 1)).map(lambda i: b[:i] + b[i + 1 :])
    ),
    st.binary(max_size=60),
    st.sampled_from([b"[" * 100_000, b'{"cmd": "status"' + b" " * 10, b"\xff\xfe", b"NaN"]),
).map(lambda b: b.replace(b"\n", b" "))


def state(ctl: Any) -> tuple[Any, ...]:
    snap = ctl.status.snapshot()
    return tuple(ctl._pending), tuple((a.code, a.acknowledged) for a in snap.alarms)


def answer_of(server: Any, line: bytes) -> dict[str, Any]:
    answer = asyncio.run(server.handle_line(line))
    json.dumps(answer)  # what the port writes back must itself be JSON
    return answer


@given(st.lists(LINES, min_size=1, max_size=5))
def test_every_request_line_gets_one_clear_answer(lines: list[bytes]) -> None:
    _, ctl = make()
    ctl.status.raise_alarm(AlarmCode.DOOR_OPEN, "fuzz")
    server = operator_server(ctl)
    for line in lines:
        before = state(ctl)
        answer = answer_of(server, line)
        assert isinstance(answer, dict) and isinstance(answer.get("ok"), bool), answer
        if not answer["ok"]:
            assert isinstance(answer["error"], str) and answer["error"].strip(), answer
            assert state(ctl) == before, (line, answer)  # nothing queued, nothing acknowledged


class Writer:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, data: bytes) -> None:
        self.data += data

    async def drain(self) -> None:
        return None


@given(st.lists(LINES, min_size=1, max_size=5))
def test_the_framing_answers_line_for_line_and_keeps_serving(lines: list[bytes]) -> None:
    _, ctl = make()
    server = operator_server(ctl)
    stream = b"".join(line + b"\n" for line in lines)

    async def serve() -> bytes:
        reader = asyncio.StreamReader(limit=MAX_LINE)
        reader.feed_data(stream)
        reader.feed_eof()
        writer = Writer()
        await server.handle(reader, writer)  # type: ignore[arg-type]
        return bytes(writer.data)

    out = asyncio.run(serve()).splitlines()
    assert len(out) == len(lines)
    for raw in out:
        answer = json.loads(raw)
        assert answer["ok"] or answer["error"]


# ------------------------------------------------------------- what the fuzzing found (plain)


def test_found_deeply_nested_json_is_a_bad_request_not_a_dropped_connection() -> None:
    _, ctl = make()
    answer = answer_of(operator_server(ctl), b"[" * 100_000)  # was a RecursionError
    assert answer == {"ok": False, "error": "bad request: JSON nested too deeply"}


def test_found_bad_alarm_codes_are_named_and_acknowledge_nothing() -> None:
    _, ctl = make()
    ctl.status.raise_alarm(AlarmCode.DOOR_OPEN, "fuzz")
    server = operator_server(ctl)
    for codes in (5, "4", [4, 999], [4, "x"], [True], [4.0], {"4": 1}):
        answer = answer_of(server, encode({"cmd": "acknowledge", "codes": codes}))
        assert not answer["ok"] and "codes must be a list of alarm codes" in answer["error"]
        assert not ctl.status.snapshot().alarms[0].acknowledged  # [4, 999] marked none
    answer = answer_of(server, encode({"cmd": "acknowledge", "codes": [4]}))
    assert answer["ok"] and answer["alarms"][0]["acknowledged"]
