"""The pattern screen's firmware as a pure byte-stream machine: bytes in, answer bytes out.

:class:`ScreenFirmware` holds what the device is (its resolution, brightness, framebuffer, display
state, error queue, injected faults); each link to it (the pty, every TCP client) is a
:class:`ScreenSession` with its own line parser, so two links never mix half lines. Nothing here
does I/O or sleeps: time comes from the injected clock, and :meth:`ScreenSession.poll` is how a
host lets a stalled image payload time out. The protocol itself lives in
:mod:`cell.protocols.pattern_screen`.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.hal import DisplayState, PatternSpec
from cell.patterns import render_pattern
from cell.protocols import pattern_screen as P

FIRMWARE_VERSION = "FW1.0"
Source = Literal["pattern", "image", "blank"]


@dataclass
class _Faults:
    garble: int = 0  # answers still to corrupt
    muted: bool = False
    drop: int = 0  # answers still to lose (the command runs, its answer never leaves)
    wrong: int = 0  # PATTERN commands still to show at the other phase (half a cell off)


class ScreenFirmware:
    """The device: ``width_px`` x ``height_px`` RGB panel, shared by all its sessions.

    The framebuffer is always (H, W, 3) uint8 (grey content has R = G = B) and holds the content
    only; what the panel emits is ``framebuffer / 255 * brightness_pct / 100``.
    Thread-safe: a host may feed sessions from worker threads while it inspects the state.
    """

    def __init__(
        self,
        width_px: int = 1920,
        height_px: int = 1080,
        clock: Clock | None = None,
        *,
        payload_timeout_s: float = P.PAYLOAD_TIMEOUT_S,
        serial_number: str = "SN0001",
    ) -> None:
        if width_px < 1 or height_px < 1:
            raise ValueError(f"resolution must be >= 1 x 1, got {width_px} x {height_px}")
        self.width_px = width_px
        self.height_px = height_px
        self.clock: Clock = clock or MonotonicClock()
        self.payload_timeout_s = payload_timeout_s
        self.identity = P.format_identity(
            "CELLSIM", f"PATTERN-SCREEN-{width_px}x{height_px}", serial_number, FIRMWARE_VERSION
        )
        self._lock = threading.RLock()
        self._faults = _Faults()
        self._generation = 0
        self._boot_until_s = float("-inf")
        self._errors: deque[tuple[int, str]] = deque()
        self._brightness_pct = P.DEFAULT_BRIGHTNESS_PCT
        self._sequence = 0
        self._framebuffer = self._blank_frame()
        self._image: P.ImageHeader | None = None
        self._state = self._make_state("blank")
        self._default = ScreenSession(self)

    # --------------------------------------------------------------------------- byte streams

    def session(self) -> ScreenSession:
        """A new link to the device (one per pty or TCP client)."""
        return ScreenSession(self)

    def feed(self, data: bytes) -> bytes:
        """Bytes from the default link in, answer bytes out."""
        return self._default.feed(data)

    def poll(self) -> bytes:
        """Let the default link's stalled payload time out (see :meth:`ScreenSession.poll`)."""
        return self._default.poll()

    # ------------------------------------------------------------------------------ inspection

    @property
    def display(self) -> DisplayState:
        with self._lock:
            return self._state

    @property
    def image(self) -> P.ImageHeader | None:
        """The header of the uploaded image on screen, or None when it shows no image."""
        with self._lock:
            return self._image

    @property
    def framebuffer(self) -> np.ndarray:
        """The content on screen now, (H, W, 3) uint8, read-only (replaced, never modified)."""
        with self._lock:
            return self._framebuffer

    @property
    def errors(self) -> tuple[tuple[int, str], ...]:
        """The error queue, oldest first, as ``SYST:ERR?`` would pop it."""
        with self._lock:
            return tuple(self._errors)

    @property
    def faults(self) -> dict[str, object]:
        with self._lock:
            booting = self.clock.now_s() < self._boot_until_s
            f = self._faults
            return {
                "garble": f.garble,
                "mute": f.muted,
                "drop": f.drop,
                "wrong_pattern": f.wrong,
                "booting": booting,
            }

    # ---------------------------------------------------------------------------------- faults

    def garble(self, count: int = 1) -> None:
        """Corrupt the next ``count`` answers (every byte but the terminator gets bit 7 set)."""
        if count < 0:
            raise ValueError(f"garble count must be >= 0, got {count}")
        with self._lock:
            self._faults.garble = count

    def drop_answers(self, count: int = 1) -> None:
        """Lose the next ``count`` answers: each command still runs, its answer line is never
        sent (a line lost on the wire)."""
        if count < 0:
            raise ValueError(f"drop count must be >= 0, got {count}")
        with self._lock:
            self._faults.drop = count

    def wrong_pattern(self, count: int = 1) -> None:
        """The next ``count`` PATTERN commands show the asked pattern at the other phase (shifted
        by half a cell in x and y) and answer OK; ``DISPLAY?`` reports what is shown."""
        if count < 0:
            raise ValueError(f"wrong_pattern count must be >= 0, got {count}")
        with self._lock:
            self._faults.wrong = count

    def mute(self, muted: bool = True) -> None:
        """Stop answering, like a hung firmware: input is discarded until unmuted."""
        with self._lock:
            self._faults.muted = muted

    def reboot(self, boot_s: float = 0.0) -> None:
        """Restart: blank display, default brightness, errors cleared, half-read lines and
        payloads dropped; input during the next ``boot_s`` seconds is discarded."""
        with self._lock:
            self._generation += 1
            self._errors.clear()
            self._brightness_pct = P.DEFAULT_BRIGHTNESS_PCT
            self._sequence = 0
            self._framebuffer = self._blank_frame()
            self._image = None
            self._state = self._make_state("blank")
            self._boot_until_s = self.clock.now_s() + max(0.0, boot_s)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults = _Faults()

    # ------------------------------------------------------------------------------- internals

    def _accepting(self) -> bool:
        return not self._faults.muted and self.clock.now_s() >= self._boot_until_s

    def _emit(self, line: bytes) -> bytes:
        if line and self._faults.drop > 0:
            self._faults.drop -= 1
            return b""
        if self._faults.garble > 0:
            self._faults.garble -= 1
            return bytes(b | 0x80 for b in line[:-1]) + P.TERMINATOR
        return line

    def _error(self, code: P.ErrorCode, detail: str) -> bytes:
        line = P.err_line(code, detail)
        if len(self._errors) >= P.ERROR_QUEUE_DEPTH:
            self._errors[-1] = (int(P.ErrorCode.QUEUE_OVERFLOW), "error queue overflow")
        else:
            self._errors.append((int(code), detail or P.ERROR_TEXT[code]))
        return line

    def _blank_frame(self) -> np.ndarray:
        frame = np.zeros((self.height_px, self.width_px, 3), dtype=np.uint8)
        frame.flags.writeable = False
        return frame

    def _make_state(self, source: Source, pattern: PatternSpec | None = None) -> DisplayState:
        return DisplayState(
            source=source,
            brightness_pct=self._brightness_pct,
            since_s=round(self.clock.now_s(), 6),  # the wire carries microseconds
            width_px=self.width_px,
            height_px=self.height_px,
            pattern=pattern,
            image_crc32=self._image.crc32 if self._image is not None else None,
            sequence=self._sequence,
        )

    def _show(self, frame: np.ndarray, source: Source, pattern: PatternSpec | None = None) -> None:
        frame.flags.writeable = False
        self._framebuffer = frame
        self._sequence += 1
        self._state = self._make_state(source, pattern)

    def _execute(self, req: P.Request) -> bytes:
        """Run one complete command line (not ``IMG``, which the session handles)."""
        C = P.Command
        cmd, args = req.command, req.args
        if cmd is C.SYNC:
            if len(args) != 1:
                raise P.RequestError(P.ErrorCode.BAD_ARGUMENT, "usage: SYNC <token>")
            return P.ok_line(f"SYNC {args[0]}")
        if cmd is C.BRIGHTNESS:
            self._brightness_pct = P.parse_brightness(req)
            self._sequence += 1
            self._state = self._make_state(self._state.source, self._state.pattern)
            return P.ok_line()
        if cmd is C.PATTERN:
            spec = P.parse_pattern(req, max(self.width_px, self.height_px))
            if self._faults.wrong > 0:
                self._faults.wrong -= 1
                half = max(1, spec.cell_px // 2)
                sx, sy = ((v + half) % spec.cell_px for v in spec.shift_px)
                spec = replace(spec, shift_px=(sx, sy))
            # cell.patterns needs two levels to build a sequence; the reference is uniform white
            # whatever the sequence, so one level renders as two.
            levels = max(spec.levels, 2)
            frame = render_pattern(
                spec.kind,
                levels,
                spec.cell_px,
                self.width_px,
                self.height_px,
                spec.colour,
                spec.shift_px,
            )
            if frame.ndim == 2:
                frame = np.repeat(frame[:, :, None], 3, axis=2)
            self._image = None
            self._show(frame, "pattern", spec)
            return P.ok_line()
        if args:
            raise P.RequestError(P.ErrorCode.BAD_ARGUMENT, f"{cmd.value} takes no arguments")
        if cmd is C.IDN:
            return P.ok_line(self.identity)
        if cmd is C.CLS:
            self._errors.clear()
            return P.ok_line()
        if cmd is C.RST:
            self._brightness_pct = P.DEFAULT_BRIGHTNESS_PCT
            self._image = None
            self._show(self._blank_frame(), "blank")
            return P.ok_line()
        if cmd is C.NEXT_ERROR:
            code, text = self._errors.popleft() if self._errors else (0, "no error")
            return P.ok_line(f"{code} {text}")
        if cmd is C.BRIGHTNESS_Q:
            return P.ok_line(P.format_brightness(self._brightness_pct))
        if cmd is C.BLANK:
            self._image = None
            self._show(self._blank_frame(), "blank")
            return P.ok_line()
        if cmd is C.DISPLAY_Q:
            return P.ok_line(P.format_display(self._state, self._image))
        raise P.RequestError(P.ErrorCode.UNKNOWN_COMMAND, f"unknown command {cmd.value}")

    def _finish_image(self, header: P.ImageHeader, payload: bytes) -> bytes:
        got = P.crc32(payload)
        if got != header.crc32:
            return self._error(
                P.ErrorCode.BAD_CRC,
                f"bad crc: header {P.format_crc(header.crc32)}, payload {P.format_crc(got)}",
            )
        pixels = np.frombuffer(payload, dtype=np.uint8).reshape(
            header.height_px, header.width_px, header.channels
        )
        frame = np.zeros((self.height_px, self.width_px, 3), dtype=np.uint8)
        frame[: header.height_px, : header.width_px] = pixels  # grey broadcasts to R = G = B
        self._image = header
        self._show(frame, "image")
        return P.ok_line(P.format_crc(got))


class ScreenSession:
    """One link's parser: line mode, or payload mode while an ``IMG`` upload is under way."""

    def __init__(self, firmware: ScreenFirmware) -> None:
        self._fw = firmware
        self._generation = firmware._generation
        self._line = bytearray()
        self._overlong = False
        self._header: P.ImageHeader | None = None
        self._payload = bytearray()
        self._last_byte_s = 0.0

    @property
    def receiving_payload(self) -> bool:
        return self._header is not None

    def feed(self, data: bytes) -> bytes:
        """Bytes in, the answers to every line (or payload) they complete out."""
        fw = self._fw
        with fw._lock:
            if self._generation != fw._generation:
                self._reset()
            if not fw._accepting():
                return b""
            out: list[bytes] = []
            view = memoryview(data)
            i = 0
            while i < len(view):
                if self._header is not None:
                    need = self._header.nbytes - len(self._payload)
                    chunk = view[i : i + need]
                    self._payload += chunk
                    i += len(chunk)
                    self._last_byte_s = fw.clock.now_s()
                    if len(self._payload) == self._header.nbytes:
                        header, payload = self._header, bytes(self._payload)
                        self._end_payload()
                        out.append(fw._finish_image(header, payload))
                    continue
                j = data.find(P.TERMINATOR, i)
                if j < 0:
                    self._append(view[i:])
                    break
                self._append(view[i:j])
                i = j + 1
                answer = self._end_line()
                if answer:
                    out.append(answer)
            return b"".join(fw._emit(line) for line in out)

    def poll(self) -> bytes:
        """The ``ERR 107`` answer once a payload has been silent for the payload timeout."""
        fw = self._fw
        with fw._lock:
            if self._generation != fw._generation:
                self._reset()
            if self._header is None:
                return b""
            if fw.clock.now_s() - self._last_byte_s < fw.payload_timeout_s:
                return b""
            got, want = len(self._payload), self._header.nbytes
            self._end_payload()
            detail = f"payload timeout: {got} of {want} bytes"
            line = fw._error(P.ErrorCode.PAYLOAD_TIMEOUT, detail)
            return fw._emit(line) if fw._accepting() else b""

    def _reset(self) -> None:
        self._generation = self._fw._generation
        self._line.clear()
        self._overlong = False
        self._end_payload()

    def _end_payload(self) -> None:
        self._header = None
        self._payload = bytearray()

    def _append(self, chunk: memoryview) -> None:
        if self._overlong:
            return
        # One byte of slack for a "\r" before the terminator.
        if len(self._line) + len(chunk) > P.MAX_LINE + 1:
            self._overlong = True
            self._line.clear()  # memory stays bounded however long the line gets
            return
        self._line += chunk

    def _end_line(self) -> bytes:
        raw = bytes(self._line)
        self._line.clear()
        fw = self._fw
        if self._overlong:
            self._overlong = False
            return fw._error(P.ErrorCode.LINE_TOO_LONG, f"line too long (max {P.MAX_LINE} bytes)")
        try:
            text = P.check_line(raw)
            if not text.strip():
                return b""  # empty lines get no answer: a driver ends partial lines with one
            req = P.parse_request(text)
            if req.command is P.Command.IMAGE:
                self._header = P.parse_image_header(req, fw.width_px, fw.height_px)
                self._payload = bytearray()
                self._last_byte_s = fw.clock.now_s()
                return P.ok_line("READY")
            return fw._execute(req)
        except P.RequestError as exc:
            return fw._error(exc.code, exc.detail)
