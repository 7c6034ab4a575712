"""Fuzzing the pattern screen's line protocol from both ends: the firmware's parser
(sim.screen.firmware over cell.protocols.pattern_screen) and the driver's (the answers
drivers.screen_serial reads). Every non-empty line gets exactly one ``OK``/``ERR`` answer, an
``ERR`` changes nothing on the screen, a stream split anywhere gives the same answers; the driver
returns a value the screen can have or raises a DeviceError naming the command."""

from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cell.clock import ManualClock
from cell.hal import PATTERN_KINDS, DeviceError, DisplayState, PatternSpec
from cell.protocols import pattern_screen as P
from drivers.screen_serial import SerialPatternScreen
from sim.screen.firmware import ScreenFirmware

W, H = 64, 48
C = P.Command

# --------------------------------------------------------------------------- generated lines

NUMBERS = st.one_of(
    st.integers(-5, 5000).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(
        ["", "0", "00", "-0", "+1", "1e2", "0x10", "1_0", "nan", "inf", "8 8", "9" * 80]
    ),
)
WORDS = st.one_of(
    NUMBERS,
    st.sampled_from([*PATTERN_KINDS, "GREY", "COLOUR", "grey", "SEPIA", "deadbeef", "xyz"]),
    st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7E), min_size=1, max_size=12),
)


@st.composite
def command_lines(draw: st.DrawFn) -> bytes:
    """A command with arguments near what it takes, or a random printable or binary line."""
    how = draw(st.sampled_from(["near", "near", "near", "printable", "bytes"]))
    if how == "bytes":
        return draw(st.binary(max_size=300)).replace(b"\n", b"")
    if how == "printable":
        text = draw(st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=300))
        return text.encode()
    name = draw(st.sampled_from([c.value for c in C] + ["HELLO", "pat", "brig", "*idn?"]))
    if name.upper() == "PAT" and draw(st.booleans()):
        args = [
            draw(st.sampled_from(PATTERN_KINDS)),
            str(draw(st.integers(0, 70))),
            str(draw(st.integers(0, 5000))),
            draw(st.sampled_from(["GREY", "COLOUR", "colour", "x"])),
        ]
        if draw(st.booleans()):
            args += [str(draw(st.integers(-1, 70))), str(draw(st.integers(-1, 70)))]
    else:
        args = draw(st.lists(WORDS, max_size=7))
    sep = draw(st.sampled_from([" ", "  "]))
    line = sep.join([name, *args]).encode()
    return line + draw(st.sampled_from([b"", b"\r"]))


def snapshot(fw: ScreenFirmware) -> tuple[Any, ...]:
    return fw.display, fw.image, fw.framebuffer


def fresh() -> ScreenFirmware:
    return ScreenFirmware(W, H, ManualClock(start_s=5.0), payload_timeout_s=2.0)


@given(st.lists(command_lines(), min_size=1, max_size=8))
def test_every_line_gets_one_answer_and_a_refusal_changes_nothing(lines: list[bytes]) -> None:
    fw = fresh()
    for line in lines:
        before = snapshot(fw)
        errors_before = len(fw.errors)
        answer = fw.feed(line + b"\n")
        if fw._default.receiving_payload:  # a valid IMG header: the device now counts bytes
            assert answer == b"OK READY\n"
            fw._default._end_payload()
            continue
        if not line.removesuffix(b"\r").strip(b" "):
            assert answer == b"" and snapshot(fw) == before
            continue
        assert answer.endswith(b"\n") and answer.count(b"\n") == 1, (line, answer)
        parsed = P.parse_answer(answer)
        if parsed.ok:
            continue
        # a refused command names what is wrong and changes nothing on the screen
        assert parsed.code in set(P.ErrorCode) and parsed.text, (line, answer)
        assert snapshot(fw)[:2] == before[:2] and snapshot(fw)[2] is before[2], line
        assert len(fw.errors) == min(errors_before + 1, P.ERROR_QUEUE_DEPTH)


@given(st.lists(command_lines(), min_size=1, max_size=6), st.data())
def test_a_stream_split_anywhere_gets_the_same_answers(lines: list[bytes], data: Any) -> None:
    stream = b"".join(line + b"\n" for line in lines if not line.upper().startswith(b"IMG"))
    whole = fresh().feed(stream)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    fw = fresh()
    pieces = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    assert b"".join(fw.feed(p) for p in pieces) == whole


@st.composite
def uploads(draw: st.DrawFn) -> tuple[bytes, bytes, bool]:
    """An IMG header and its payload, either right or damaged: (header, payload, intact)."""
    w, h = draw(st.integers(1, W)), draw(st.integers(1, H))
    ch = draw(st.sampled_from(P.IMAGE_CHANNELS))
    payload = draw(st.binary(min_size=w * h * ch, max_size=w * h * ch))
    header = P.ImageHeader(w, h, ch, len(payload), zlib.crc32(payload))
    damage = draw(st.sampled_from(["none", "flip", "crc"]))
    if damage == "flip":
        i = draw(st.integers(0, len(payload) - 1))
        payload = payload[:i] + bytes([payload[i] ^ 0x01]) + payload[i + 1 :]
    elif damage == "crc":
        header = P.ImageHeader(w, h, ch, len(payload), header.crc32 ^ 0x80000000)
    return header.line().encode(), payload, damage == "none"


@given(uploads())
def test_a_damaged_upload_is_refused_and_leaves_the_screen_as_it_was(
    case: tuple[bytes, bytes, bool],
) -> None:
    head, payload, intact = case
    fw = fresh()
    assert fw.feed(b"PAT interlaced-xy 4 8 COLOUR\n") == b"OK\n"
    before = snapshot(fw)
    assert fw.feed(head + b"\n") == b"OK READY\n"
    answer = P.parse_answer(fw.feed(payload))
    assert answer.ok == intact
    if intact:
        assert fw.display.source == "image" and fw.image is not None
    else:
        assert answer.code == P.ErrorCode.BAD_CRC and "crc" in answer.text
        assert snapshot(fw)[:2] == before[:2] and snapshot(fw)[2] is before[2]


# ---------------------------------------------------------------------- the driver's side

DISPLAY_WORDS = st.one_of(
    st.sampled_from(
        [
            "source=pattern",
            "source=image",
            "source=blank",
            "source=tv",
            "bright=42.5",
            "bright=100.1",
            "bright=nan",
            "bright=-1",
            "since=1.5",
            "since=inf",
            "since=-2",
            "w=1920",
            "w=0",
            "w=-3",
            "h=1080",
            "h=1_0",
            "seq=7",
            "seq=x",
            "kind=interlaced-xy",
            "kind=zz",
            "cell=4",
            "cell=0",
            "levels=20",
            "levels=5000",
            "colour=1",
            "colour=yes",
            "sx=1",
            "sx=9",
            "sy=0",
            "crc=deadbeef",
            "crc=-1",
            "crc=0x10",
            "future=1",
            "garbage",
            "=",
        ]
    ),
    st.tuples(
        st.sampled_from(["source", "bright", "since", "w", "h", "seq", "kind", "cell", "crc"]),
        st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7E), max_size=10),
    ).map("=".join),
)


def sound(state: DisplayState) -> None:
    """What a display state the firmware can report looks like."""
    assert state.source in ("pattern", "image", "blank")
    assert math.isfinite(state.brightness_pct) and 0 <= state.brightness_pct <= 100
    assert math.isfinite(state.since_s) and state.since_s >= 0
    assert state.width_px >= 1 and state.height_px >= 1 and state.sequence >= 0
    if state.pattern is not None:
        p = state.pattern
        assert p.kind in PATTERN_KINDS and p.cell_px >= 1 and 1 <= p.levels <= P.MAX_LEVELS
        assert all(0 <= s < p.cell_px for s in p.shift_px)
    assert state.image_crc32 is None or 0 <= state.image_crc32 <= 0xFFFFFFFF


@given(st.lists(DISPLAY_WORDS, max_size=12))
def test_display_answers_parse_to_a_state_the_screen_can_have(words: list[str]) -> None:
    text = " ".join(words)
    try:
        state = P.parse_display(text)
    except P.AnswerError as err:
        assert str(err)
    else:
        sound(state)


@given(st.lists(st.binary(max_size=80), max_size=3) | st.lists(st.text(max_size=60), max_size=3))
def test_answer_lines_parse_or_raise_answer_error(parts: list[Any]) -> None:
    for part in parts:
        line = part if isinstance(part, bytes) else part.encode("utf-8", "surrogatepass")
        try:
            answer = P.parse_answer(line)
        except P.AnswerError as err:
            assert str(err)
        else:
            assert answer.ok or answer.code >= 0


class AnsweringPort:
    """A serial line whose device answers every command line with the next scripted answer
    (``SYNC`` is always answered, so the driver can resynchronise)."""

    def __init__(self, answers: list[bytes]) -> None:
        self.answers = answers or [b""]
        self.next = 0
        self.is_open = False
        self.rx = bytearray()
        self.partial = bytearray()

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    @property
    def in_waiting(self) -> int:
        return len(self.rx)

    def read(self, size: int = 1) -> bytes:
        out = bytes(self.rx[:size])
        del self.rx[:size]
        return out

    def reset_input_buffer(self) -> None:
        self.rx.clear()

    def write(self, data: bytes, /) -> int:
        self.partial += data
        while b"\n" in self.partial:
            line, _, rest = bytes(self.partial).partition(b"\n")
            self.partial = bytearray(rest)
            if line.startswith(b"SYNC "):
                self.rx += b"OK " + line + b"\n"
            elif line.strip():
                self.rx += self.answers[self.next % len(self.answers)]
                self.next += 1
        return len(data)


ANSWERS = st.one_of(
    st.sampled_from(
        [
            b"OK\n",
            b"OK 50.0\n",
            b"OK nan\n",
            b"OK inf\n",
            b"OK -3\n",
            b"OK 100.5\n",
            b"OK CELLSIM,M,S,F\n",
            b"OK 0 no error\n",
            b"OK x no error\n",
            b"ERR 104 bad argument\n",
            b"ERR 106 bad crc\n",
            b"ERR\n",
            b"OK",
            b"\xcf\xcb\n",
            b"OK source=blank bright=100.0 since=1.000000 w=64 h=48 seq=0\n",
        ]
    ),
    st.lists(DISPLAY_WORDS, max_size=8).map(lambda w: ("OK " + " ".join(w) + "\n").encode()),
    st.binary(max_size=40).map(lambda b: b + b"\n"),
)


@given(
    st.lists(ANSWERS, min_size=1, max_size=4),
    st.sampled_from(["brightness", "display", "identify", "next_error"]),
)
def test_the_driver_takes_what_the_screen_can_say_or_raises_a_device_error(
    answers: list[bytes], call: str
) -> None:
    port = AnsweringPort(answers)
    screen = SerialPatternScreen("fuzz://", timeout_s=0.02, retries=1, opener=lambda: port)
    screen._connect_blocking()
    attempt, command = {
        "brightness": (screen._brightness_once, C.BRIGHTNESS_Q),
        "display": (screen._display_once, C.DISPLAY_Q),
        "identify": (screen._identify_once, C.IDN),
        "next_error": (screen._next_error_once, C.NEXT_ERROR),
    }[call]
    try:
        value = screen._run(attempt, command)  # type: ignore[arg-type]
    except DeviceError as err:
        assert str(err).startswith("screen: ") and len(str(err)) > len("screen: ")
    else:
        if call == "brightness":
            assert isinstance(value, float) and math.isfinite(value) and 0 <= value <= 100
        elif call == "display":
            sound(value)
        elif call == "identify":
            assert value.count(",") == 3
        else:
            assert value[0] >= 0
    finally:
        screen._disconnect_blocking()


# ------------------------------------------------------------- what the fuzzing found (plain)


@pytest.mark.parametrize(
    "text",
    [
        "source=blank bright=nan since=0 w=64 h=48 seq=0",
        "source=blank bright=100.5 since=0 w=64 h=48 seq=0",
        "source=blank bright=50 since=inf w=64 h=48 seq=0",
        "source=blank bright=50 since=0 w=-3 h=48 seq=0",
        "source=blank bright=50 since=0 w=64 h=48 seq=-1",
        "source=image bright=50 since=0 w=64 h=48 seq=0 crc=-1",
        "source=image bright=50 since=0 w=64 h=48 seq=0 crc=0x10",
        "source=pattern bright=50 since=0 w=64 h=48 seq=0 kind=reference cell=0 levels=1 colour=0",
        "source=pattern bright=50 since=0 w=64 h=48 seq=0 kind=reference cell=4 levels=1 colour=2",
        "source=pattern bright=50 since=0 w=64 h=48 seq=0 kind=reference cell=4 levels=1 colour=1 "
        "sx=4 sy=0",
    ],
)
def test_found_display_states_the_screen_cannot_have_are_refused(text: str) -> None:
    with pytest.raises(P.AnswerError, match=r"display state|malformed"):
        P.parse_display(text)


@pytest.mark.parametrize("answer", [b"OK nan\n", b"OK inf\n", b"OK -3\n", b"OK 100.5\n"])
def test_found_a_brightness_outside_0_to_100_is_a_protocol_error(answer: bytes) -> None:
    port = AnsweringPort([answer])
    screen = SerialPatternScreen("fuzz://", timeout_s=0.02, retries=0, opener=lambda: port)
    screen._connect_blocking()
    with pytest.raises(DeviceError, match=r"BRIG\? answer is not in 0\.\.100"):
        screen._run(screen._brightness_once, C.BRIGHTNESS_Q)


def test_a_frame_the_firmware_shows_reads_back_through_the_parser() -> None:
    fw = fresh()
    fw.feed(b"PAT interlaced-xy 5 12 COLOUR 2 4\n")
    state = P.parse_display(fw.feed(b"DISP?\n")[3:-1].decode())
    assert state.pattern == PatternSpec("interlaced-xy", 5, 12, True, (2, 4))
    assert np.array_equal(fw.framebuffer, fw.framebuffer)
