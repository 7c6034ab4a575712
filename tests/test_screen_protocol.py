"""The pattern screen's line protocol as pure functions (cell.protocols.pattern_screen)."""

from __future__ import annotations

import re
import zlib
from pathlib import Path

import numpy as np
import pytest

from cell.hal import PATTERN_KINDS, DisplayState, PatternSpec
from cell.protocols import pattern_screen as P

DOC = Path(__file__).resolve().parents[1] / "docs" / "protocols" / "pattern-screen.md"


def req(line: str) -> P.Request:
    return P.parse_request(line)


# ------------------------------------------------------------------------------------ answers


@pytest.mark.parametrize(
    ("line", "answer"),
    [
        (b"OK\n", P.Answer(True, "")),
        (b"OK 42.5\n", P.Answer(True, "42.5")),
        (b"OK READY\r\n", P.Answer(True, "READY")),
        (
            b"ERR 104 brightness out of range 0..100\n",
            P.Answer(False, "brightness out of range 0..100", 104),
        ),
        (b"ERR 103", P.Answer(False, "", 103)),
    ],
)
def test_answers_parse(line: bytes, answer: P.Answer) -> None:
    assert P.parse_answer(line) == answer


@pytest.mark.parametrize(
    "line",
    [b"", b"OKAY\n", b"ERR x bad\n", b"ok\n", b"\xcf\xcb\n", b"OK \x00\n", b"OK " + b"a" * 2000],
)
def test_malformed_answers_raise(line: bytes) -> None:
    with pytest.raises(P.AnswerError):
        P.parse_answer(line)


def test_answer_lines_format() -> None:
    assert P.ok_line() == b"OK\n"
    assert P.ok_line("READY") == b"OK READY\n"
    assert P.err_line(P.ErrorCode.BAD_CRC) == b"ERR 106 bad crc\n"
    assert P.err_line(P.ErrorCode.BAD_ARGUMENT, "usage: BRIG <0..100>") == (
        b"ERR 104 usage: BRIG <0..100>\n"
    )


# ----------------------------------------------------------------------------------- requests


def test_lines_are_checked_for_length_and_characters() -> None:
    assert P.check_line(b"*IDN?\r") == "*IDN?"
    assert P.check_line(b"x" * P.MAX_LINE) == "x" * P.MAX_LINE
    with pytest.raises(P.RequestError) as too_long:
        P.check_line(b"x" * (P.MAX_LINE + 1))
    assert too_long.value.code == P.ErrorCode.LINE_TOO_LONG
    for bad in (b"BRIG\t50", b"\xff\xfe", b"*IDN?\x00"):
        with pytest.raises(P.RequestError) as err:
            P.check_line(bad)
        assert err.value.code == P.ErrorCode.BAD_CHARACTER


def test_commands_are_case_insensitive_and_closed() -> None:
    assert req("*idn?") == P.Request(P.Command.IDN, ())
    assert req("brig  50") == P.Request(P.Command.BRIGHTNESS, ("50",))
    with pytest.raises(P.RequestError) as err:
        req("HELLO world")
    assert err.value.code == P.ErrorCode.UNKNOWN_COMMAND


def test_brightness_range_and_rounding() -> None:
    assert P.parse_brightness(req("BRIG 50.04")) == 50.0
    assert P.parse_brightness(req("BRIG 0")) == 0.0
    assert P.parse_brightness(req("BRIG 100")) == 100.0
    for bad in ("BRIG", "BRIG 100.1", "BRIG -1", "BRIG nan", "BRIG inf", "BRIG x", "BRIG 1 2"):
        with pytest.raises(P.RequestError) as err:
            P.parse_brightness(req(bad))
        assert err.value.code == P.ErrorCode.BAD_ARGUMENT, bad
    assert P.format_brightness(42.25) in ("42.2", "42.3")
    assert P.brightness_matches(50.04, 50.0)
    assert not P.brightness_matches(50.1, 50.0)


@pytest.mark.parametrize("kind", PATTERN_KINDS)
@pytest.mark.parametrize("colour", [True, False])
def test_pattern_round_trips(kind: str, colour: bool) -> None:
    spec = PatternSpec(kind, 8, 10, colour)  # type: ignore[arg-type]
    line = P.format_pattern(spec)
    assert line == f"PAT {kind} 8 10 {'COLOUR' if colour else 'GREY'}"
    assert P.parse_pattern(req(line), 1920) == spec


def test_pattern_limits() -> None:
    assert P.parse_pattern(req("PAT reference 4 1 GREY"), 1920).levels == 1
    assert P.parse_pattern(req("pat LINEAR-X 1920 4096 colour"), 1920).kind == "linear-x"
    for bad in (
        "PAT linear-x 8 1 GREY",  # non-reference kinds need two levels
        "PAT linear-x 0 10 GREY",
        "PAT linear-x 1921 10 GREY",
        "PAT linear-x 8 4097 GREY",
        "PAT spiral 8 10 GREY",
        "PAT linear-x 8 10 SEPIA",
        "PAT linear-x 8 10",
        "PAT linear-x -8 10 GREY",
        "PAT linear-x 8 10 GREY 4",  # a shift needs both coordinates
        "PAT linear-x 8 10 GREY 8 0",  # a whole region is the same pattern
        "PAT linear-x 8 10 GREY 0 -1",
    ):
        with pytest.raises(P.RequestError) as err:
            P.parse_pattern(req(bad), 1920)
        assert err.value.code == P.ErrorCode.BAD_ARGUMENT, bad


def test_pattern_shift_round_trips_and_is_sent_only_when_set() -> None:
    spec = PatternSpec("interlaced-xy", 7, 20, True, (3, 4))
    line = P.format_pattern(spec)
    assert line == "PAT interlaced-xy 7 20 COLOUR 3 4"
    assert P.parse_pattern(req(line), 1920) == spec
    assert P.parse_pattern(req("PAT interlaced-xy 7 20 COLOUR 0 0"), 1920).shift_px == (0, 0)
    assert P.format_pattern(PatternSpec("interlaced-xy", 7, 20, True)).endswith("COLOUR")


# ------------------------------------------------------------------------------------- images


def test_image_header_of_an_image() -> None:
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    header, payload = P.ImageHeader.of(grey)
    assert payload == grey.tobytes()
    assert header == P.ImageHeader(4, 3, 1, 12, zlib.crc32(payload))
    assert header.line() == f"IMG 4 3 1 12 {zlib.crc32(payload):08x}"
    rgb = np.zeros((2, 5, 3), dtype=np.uint8)
    assert P.ImageHeader.of(rgb)[0].channels == 3
    for bad in (np.zeros((2, 2), np.uint16), np.zeros((2, 2, 4), np.uint8), np.zeros(4, np.uint8)):
        with pytest.raises(ValueError):
            P.ImageHeader.of(bad)


def test_image_header_round_trip_and_limits() -> None:
    header = P.ImageHeader(64, 48, 3, 64 * 48 * 3, 0xDEADBEEF)
    assert P.parse_image_header(req(header.line()), 1920, 1080) == header
    cases = {
        "IMG 1921 10 1 19210 00000000": P.ErrorCode.BAD_SIZE,
        "IMG 10 10 2 200 00000000": P.ErrorCode.BAD_SIZE,
        "IMG 10 10 1 99 00000000": P.ErrorCode.BAD_SIZE,
        "IMG 0 10 1 0 00000000": P.ErrorCode.BAD_SIZE,
        "IMG 10 10 1 100 xyz": P.ErrorCode.BAD_ARGUMENT,
        "IMG 10 10 1 100": P.ErrorCode.BAD_ARGUMENT,
        "IMG 10 ten 1 100 00000000": P.ErrorCode.BAD_ARGUMENT,
    }
    for line, code in cases.items():
        with pytest.raises(P.RequestError) as err:
            P.parse_image_header(req(line), 1920, 1080)
        assert err.value.code == code, line


def test_crc32_is_zlib() -> None:
    assert P.crc32(b"123456789") == 0xCBF43926
    assert P.format_crc(0x1A) == "0000001a"


# ------------------------------------------------------------------------------ display state

STATES = [
    DisplayState("blank", 100.0, 0.0, 1920, 1080),
    DisplayState(
        "pattern", 42.5, 12.345678, 1920, 1080, PatternSpec("interlaced-xy", 4, 120, True), None, 7
    ),
    DisplayState("pattern", 0.0, 1.0, 64, 48, PatternSpec("reference", 1, 1, False), None, 1),
    DisplayState(
        "pattern", 80.0, 2.0, 1920, 1080, PatternSpec("interlaced-xy", 7, 20, True, (3, 3)), None, 9
    ),
    DisplayState("image", 99.9, 3.5, 1920, 1080, None, 0xDEADBEEF, 3),
]


@pytest.mark.parametrize("state", STATES)
def test_display_state_round_trips(state: DisplayState) -> None:
    assert P.parse_display(P.format_display(state)) == state


def test_display_state_text_and_extras() -> None:
    header = P.ImageHeader(64, 48, 1, 3072, 0xDEADBEEF)
    text = P.format_display(STATES[-1], header)
    assert text == (
        "source=image bright=99.9 since=3.500000 w=1920 h=1080 seq=3 crc=deadbeef iw=64 ih=48 ch=1"
    )
    assert P.parse_display(text + " future=1") == STATES[-1]
    for bad in ("source=image bright=1", "source=tv bright=1 since=0 w=1 h=1 seq=0", "garbage"):
        with pytest.raises(P.AnswerError):
            P.parse_display(bad)


# ---------------------------------------------------------------------------- closed sets


def test_error_codes_are_closed_and_documented() -> None:
    assert set(P.ERROR_TEXT) == set(P.ErrorCode)
    doc = DOC.read_text(encoding="utf-8")
    for code in P.ErrorCode:
        assert re.search(rf"\|\s*{int(code)}\s*\|", doc), f"error {int(code)} not in the doc table"
    for command in P.Command:
        assert f"`{command.value}" in doc, f"command {command.value} not documented"


def test_only_safe_commands_are_repeated() -> None:
    assert P.Command.NEXT_ERROR not in P.IDEMPOTENT
    assert P.Command.RST not in P.IDEMPOTENT
    assert set(P.ErrorCode) >= P.TRANSIENT_CODES
    assert P.ErrorCode.BAD_ARGUMENT not in P.TRANSIENT_CODES
