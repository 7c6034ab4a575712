"""The pattern screen's line protocol: the contract between the pyserial driver and the firmware.

One source of truth for both sides (docs/protocols/pattern-screen.md is the human-readable copy,
with example exchanges that the byte-level tests replay). ASCII lines ending in ``\\n`` (a ``\\r``
before it is tolerated); every non-empty line gets exactly one answer line, ``OK [text]`` or
``ERR <code> <text>``. An empty line gets no answer, so a driver can always end a partial line.

Raw images travel as a header line ``IMG <w> <h> <channels> <nbytes> <crc32hex>``, answered
``OK READY``, then exactly ``nbytes`` raw bytes (row-major, channels interleaved), then the final
answer ``OK <crc32hex>`` or ``ERR ...``. A payload that stops short ends after
:data:`PAYLOAD_TIMEOUT_S` of silence with ``ERR 107``.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Final, Literal, cast

import numpy as np

from cell.hal import PATTERN_KINDS, DisplayState, PatternSpec

ENCODING: Final = "ascii"
TERMINATOR: Final = b"\n"
MAX_LINE: Final = 256
"""Longest accepted line in bytes, without its terminator; longer lines get ``ERR 102``."""
MAX_ANSWER: Final = 1024
"""Longest answer a driver accepts; a longer one means the link is out of step."""
PAYLOAD_TIMEOUT_S: Final = 2.0
"""Silence during an image payload after which the device gives up on it (its own clock)."""
ERROR_QUEUE_DEPTH: Final = 16
DEFAULT_BRIGHTNESS_PCT: Final = 100.0
BRIGHTNESS_STEP_PCT: Final = 0.1
"""The device stores brightness in steps of 0.1 %; a read-back within half a step is a match."""
MAX_LEVELS: Final = 4096
IMAGE_CHANNELS: Final = (1, 3)


class Command(StrEnum):
    """Every command the firmware knows (the first word of a line, case-insensitive)."""

    IDN = "*IDN?"
    CLS = "*CLS"
    RST = "*RST"
    NEXT_ERROR = "SYST:ERR?"
    SYNC = "SYNC"
    BRIGHTNESS = "BRIG"
    BRIGHTNESS_Q = "BRIG?"
    PATTERN = "PAT"
    IMAGE = "IMG"
    BLANK = "BLANK"
    DISPLAY_Q = "DISP?"


IDEMPOTENT: Final = frozenset(
    {
        Command.IDN,
        Command.CLS,
        Command.SYNC,
        Command.BRIGHTNESS,
        Command.BRIGHTNESS_Q,
        Command.PATTERN,
        Command.IMAGE,
        Command.BLANK,
        Command.DISPLAY_Q,
    }
)
"""Commands a driver may repeat after a lost or garbled answer. Not ``SYST:ERR?`` (it pops the
queue) nor ``*RST`` (it would undo what came in between). ``IMG`` repeats as a whole upload."""


class ErrorCode(IntEnum):
    """The closed set of error codes (``ERR <code> <text>`` and ``SYST:ERR?``)."""

    NO_ERROR = 0
    BAD_CHARACTER = 101  # a byte outside printable ASCII in the line
    LINE_TOO_LONG = 102  # more than MAX_LINE bytes before the terminator
    UNKNOWN_COMMAND = 103
    BAD_ARGUMENT = 104  # wrong number of arguments, not a number, out of range
    BAD_SIZE = 105  # image larger than the screen, or nbytes != w * h * channels
    BAD_CRC = 106  # payload does not match the header's CRC32
    PAYLOAD_TIMEOUT = 107  # payload stopped short for PAYLOAD_TIMEOUT_S
    QUEUE_OVERFLOW = 108  # errors were lost because the queue was full


ERROR_TEXT: Final = {
    ErrorCode.NO_ERROR: "no error",
    ErrorCode.BAD_CHARACTER: "bad character",
    ErrorCode.LINE_TOO_LONG: "line too long",
    ErrorCode.UNKNOWN_COMMAND: "unknown command",
    ErrorCode.BAD_ARGUMENT: "bad argument",
    ErrorCode.BAD_SIZE: "bad size",
    ErrorCode.BAD_CRC: "bad crc",
    ErrorCode.PAYLOAD_TIMEOUT: "payload timeout",
    ErrorCode.QUEUE_OVERFLOW: "error queue overflow",
}

TRANSIENT_CODES: Final = frozenset(
    {
        ErrorCode.BAD_CHARACTER,
        ErrorCode.LINE_TOO_LONG,
        ErrorCode.BAD_CRC,
        ErrorCode.PAYLOAD_TIMEOUT,
    }
)
"""Errors that a driver's well-formed command can only get when the line corrupted it (or an
answer to earlier garbage arrived late): resynchronise and repeat an idempotent command."""


class RequestError(ValueError):
    """A line the firmware rejects; carries the code and text of its ``ERR`` answer."""

    def __init__(self, code: ErrorCode, detail: str) -> None:
        super().__init__(detail)
        self.code = code
        self.detail = detail


class AnswerError(ValueError):
    """An answer line that is not ``OK ...`` or ``ERR <code> <text>`` (a driver-side check)."""


# -------------------------------------------------------------------------------------- answers


@dataclass(frozen=True)
class Answer:
    """One parsed answer line: ``ok`` with its text, or an error code with its text."""

    ok: bool
    text: str = ""
    code: int = 0


def ok_line(text: str = "") -> bytes:
    return (f"OK {text}" if text else "OK").encode(ENCODING) + TERMINATOR


def err_line(code: ErrorCode, detail: str = "") -> bytes:
    text = detail or ERROR_TEXT[code]
    return f"ERR {int(code)} {text}".encode(ENCODING, "replace") + TERMINATOR


def parse_answer(line: bytes) -> Answer:
    """Parse one answer line (with or without its terminator). Raises :class:`AnswerError`."""
    raw = line.rstrip(b"\n").rstrip(b"\r")
    if len(raw) > MAX_ANSWER:
        raise AnswerError(f"answer longer than {MAX_ANSWER} bytes")
    if any(b < 0x20 or b > 0x7E for b in raw):
        raise AnswerError(f"answer has non-printable bytes: {raw[:40]!r}")
    text = raw.decode(ENCODING)
    if text == "OK" or text.startswith("OK "):
        return Answer(True, text[3:])
    if text.startswith("ERR "):
        code, _, detail = text[4:].partition(" ")
        if code.isdigit():
            return Answer(False, detail, int(code))
    raise AnswerError(f"answer is neither OK nor ERR: {text[:40]!r}")


# ------------------------------------------------------------------------------------- requests


@dataclass(frozen=True)
class Request:
    command: Command
    args: tuple[str, ...]


def check_line(raw: bytes) -> str:
    """The text of one received line (terminator already removed), or :class:`RequestError`."""
    raw = raw.removesuffix(b"\r")
    if len(raw) > MAX_LINE:
        raise RequestError(ErrorCode.LINE_TOO_LONG, f"line too long (max {MAX_LINE} bytes)")
    if any(b < 0x20 or b > 0x7E for b in raw):
        raise RequestError(ErrorCode.BAD_CHARACTER, "bad character (printable ASCII only)")
    return raw.decode(ENCODING)


def parse_request(text: str) -> Request:
    words = text.split()
    name = words[0].upper()
    try:
        command = Command(name)
    except ValueError:
        raise RequestError(ErrorCode.UNKNOWN_COMMAND, f"unknown command {name[:32]}") from None
    return Request(command, tuple(words[1:]))


def _arity(req: Request, n: int, usage: str) -> None:
    if len(req.args) != n:
        raise RequestError(ErrorCode.BAD_ARGUMENT, f"usage: {usage}")


def _int(word: str, what: str, lo: int, hi: int) -> int:
    if not word.isdigit():
        raise RequestError(ErrorCode.BAD_ARGUMENT, f"{what} must be an integer")
    value = int(word)
    if not lo <= value <= hi:
        raise RequestError(ErrorCode.BAD_ARGUMENT, f"{what} out of range {lo}..{hi}")
    return value


def format_brightness(brightness_pct: float) -> str:
    return f"{brightness_pct:.1f}"


def brightness_matches(requested_pct: float, read_back_pct: float) -> bool:
    return abs(requested_pct - read_back_pct) <= BRIGHTNESS_STEP_PCT / 2 + 1e-9


def parse_brightness(req: Request) -> float:
    """``BRIG <pct>``: 0..100, stored rounded to 0.1 %."""
    _arity(req, 1, "BRIG <0..100>")
    try:
        value = float(req.args[0])
    except ValueError:
        raise RequestError(ErrorCode.BAD_ARGUMENT, "brightness must be a number") from None
    if not (math.isfinite(value) and 0.0 <= value <= 100.0):
        raise RequestError(ErrorCode.BAD_ARGUMENT, "brightness out of range 0..100")
    return round(value, 1)


def format_pattern(spec: PatternSpec) -> str:
    """``PAT <kind> <cell_px> <levels> <GREY|COLOUR> [<shift_x_px> <shift_y_px>]``; the shift
    is sent only when it is not (0, 0), so an unshifted pattern is the line older firmware
    knows."""
    line = f"PAT {spec.kind} {spec.cell_px} {spec.levels} {'COLOUR' if spec.colour else 'GREY'}"
    if spec.shift_px != (0, 0):
        line += f" {spec.shift_px[0]} {spec.shift_px[1]}"
    return line


def parse_pattern(req: Request, max_cell_px: int) -> PatternSpec:
    usage = f"PAT <{'|'.join(PATTERN_KINDS)}> <cell_px> <levels> <GREY|COLOUR> [<sx> <sy>]"
    if len(req.args) not in (4, 6):
        raise RequestError(ErrorCode.BAD_ARGUMENT, f"usage: {usage}")
    kind = req.args[0].lower()
    if kind not in PATTERN_KINDS:
        raise RequestError(ErrorCode.BAD_ARGUMENT, f"unknown pattern kind {kind[:24]}")
    cell_px = _int(req.args[1], "cell_px", 1, max_cell_px)
    # The reference pattern is one element (white); the other kinds need two levels or more.
    levels = _int(req.args[2], "levels", 1 if kind == "reference" else 2, MAX_LEVELS)
    tone = req.args[3].upper()
    if tone not in ("GREY", "COLOUR"):
        raise RequestError(ErrorCode.BAD_ARGUMENT, "tone must be GREY or COLOUR")
    shift = (0, 0)
    if len(req.args) == 6:  # a shift of a whole region or more is the same pattern: refused
        shift = (
            _int(req.args[4], "shift_x_px", 0, cell_px - 1),
            _int(req.args[5], "shift_y_px", 0, cell_px - 1),
        )
    return PatternSpec(kind, cell_px, levels, tone == "COLOUR", shift)


# --------------------------------------------------------------------------------------- images


def crc32(data: bytes | bytearray | memoryview) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


def format_crc(value: int) -> str:
    return f"{value:08x}"


@dataclass(frozen=True)
class ImageHeader:
    """What an ``IMG`` line announces: size, channels (1 grey, 3 RGB), length and CRC32."""

    width_px: int
    height_px: int
    channels: int
    nbytes: int
    crc32: int

    @classmethod
    def of(cls, image: np.ndarray) -> tuple[ImageHeader, bytes]:
        """Header and payload for an (H, W) or (H, W, 3) uint8 image."""
        if image.dtype != np.uint8:
            raise ValueError(f"screen images are uint8, got {image.dtype}")
        if image.ndim == 2:
            channels = 1
        elif image.ndim == 3 and image.shape[2] == 3:
            channels = 3
        else:
            raise ValueError(f"screen images are (H, W) or (H, W, 3), got shape {image.shape}")
        payload = np.ascontiguousarray(image).tobytes()
        h, w = image.shape[:2]
        return cls(w, h, channels, len(payload), crc32(payload)), payload

    def line(self) -> str:
        return (
            f"IMG {self.width_px} {self.height_px} {self.channels} {self.nbytes} "
            f"{format_crc(self.crc32)}"
        )


def parse_image_header(req: Request, max_w: int, max_h: int) -> ImageHeader:
    _arity(req, 5, "IMG <w> <h> <channels> <nbytes> <crc32hex>")
    w, h, c, n = (_int(a, name, 0, 1 << 31) for a, name in zip(req.args[:4], "whcn", strict=True))
    crc_word = req.args[4].lower()
    if len(crc_word) != 8 or any(ch not in "0123456789abcdef" for ch in crc_word):
        raise RequestError(ErrorCode.BAD_ARGUMENT, "crc32 must be 8 hex digits")
    if not (1 <= w <= max_w and 1 <= h <= max_h) or c not in IMAGE_CHANNELS:
        raise RequestError(
            ErrorCode.BAD_SIZE, f"image must be 1..{max_w} x 1..{max_h} with 1 or 3 channels"
        )
    if n != w * h * c:
        raise RequestError(ErrorCode.BAD_SIZE, f"nbytes must be w*h*channels = {w * h * c}")
    return ImageHeader(w, h, c, n, int(crc_word, 16))


# -------------------------------------------------------------------------------- display state


def format_display(state: DisplayState, image: ImageHeader | None = None) -> str:
    """The ``DISP?`` answer text: space-separated ``key=value`` words, always in this order."""
    words = [
        f"source={state.source}",
        f"bright={format_brightness(state.brightness_pct)}",
        f"since={state.since_s:.6f}",
        f"w={state.width_px}",
        f"h={state.height_px}",
        f"seq={state.sequence}",
    ]
    if state.pattern is not None:
        p = state.pattern
        words += [f"kind={p.kind}", f"cell={p.cell_px}", f"levels={p.levels}"]
        words.append(f"colour={int(p.colour)}")
        if p.shift_px != (0, 0):
            words += [f"sx={p.shift_px[0]}", f"sy={p.shift_px[1]}"]
    if state.image_crc32 is not None:
        words.append(f"crc={format_crc(state.image_crc32)}")
    if image is not None:
        words += [f"iw={image.width_px}", f"ih={image.height_px}", f"ch={image.channels}"]
    return " ".join(words)


def _uint(fields: dict[str, str], key: str, lo: int = 0, hi: int | None = None) -> int:
    word = fields[key]
    if not (word.isascii() and word.isdigit()):
        raise AnswerError(f"display state: {key}={word[:24]!r} is not an unsigned integer")
    value = int(word)
    if value < lo or (hi is not None and value > hi):
        raise AnswerError(f"display state: {key}={value} is out of range {lo}..{hi or ''}")
    return value


def _real(fields: dict[str, str], key: str, lo: float, hi: float) -> float:
    word = fields[key]
    try:
        value = float(word)
    except ValueError:
        raise AnswerError(f"display state: {key}={word[:24]!r} is not a number") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise AnswerError(f"display state: {key}={word[:24]} is out of range {lo}..{hi}")
    return value


def parse_display(text: str) -> DisplayState:
    """A ``DISP?`` answer text as a :class:`DisplayState`. Unknown keys are ignored (a newer
    firmware may add some); a missing or malformed key, or a value the firmware cannot report
    (a negative size, a brightness over 100, a shift of a whole region), raises
    :class:`AnswerError` naming the key."""
    try:
        fields = dict(word.split("=", 1) for word in text.split())
        source = fields["source"]
        if source not in ("pattern", "image", "blank"):
            raise AnswerError(f"unknown display source {source!r}")
        pattern = None
        if source == "pattern":
            kind = fields["kind"]
            if kind not in PATTERN_KINDS:
                raise AnswerError(f"unknown pattern kind {kind!r}")
            if fields["colour"] not in ("0", "1"):
                raise AnswerError(f"display state: colour={fields['colour'][:8]!r} is not 0 or 1")
            cell_px = _uint(fields, "cell", 1)
            shift = (0, 0)
            if "sx" in fields or "sy" in fields:
                shift = (_uint(fields, "sx", 0, cell_px - 1), _uint(fields, "sy", 0, cell_px - 1))
            pattern = PatternSpec(
                kind,
                cell_px,
                _uint(fields, "levels", 1, MAX_LEVELS),
                fields["colour"] == "1",
                shift,
            )
        crc = None
        if "crc" in fields:
            word = fields["crc"].lower()
            if len(word) != 8 or any(ch not in "0123456789abcdef" for ch in word):
                raise AnswerError(f"display state: crc={word[:12]!r} is not 8 hex digits")
            crc = int(word, 16)
        return DisplayState(
            source=cast(Literal["pattern", "image", "blank"], source),
            brightness_pct=_real(fields, "bright", 0.0, 100.0),
            since_s=_real(fields, "since", 0.0, math.inf),
            width_px=_uint(fields, "w", 1),
            height_px=_uint(fields, "h", 1),
            pattern=pattern,
            image_crc32=crc,
            sequence=_uint(fields, "seq"),
        )
    except (KeyError, ValueError) as exc:
        if isinstance(exc, AnswerError):
            raise
        raise AnswerError(f"malformed display state {text[:60]!r}: {exc!r}") from None


def format_identity(maker: str, model: str, serial: str, firmware: str) -> str:
    return f"{maker},{model},{serial},{firmware}"
