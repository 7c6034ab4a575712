"""The pattern screen over a serial line: pyserial via ``serial_for_url``, so ``/dev/ttyUSB0``,
``/dev/pts/N``, ``socket://host:port`` and ``loop://`` all work.

pyserial is blocking, so it stays inside this module: every exchange runs in a worker thread
(``asyncio.to_thread``) behind one ``asyncio.Lock``, one exchange at a time. The protocol is
:mod:`cell.protocols.pattern_screen` (docs/protocols/pattern-screen.md).

How the link is kept honest:
- before every command the input buffer is flushed, so a stale answer is not taken for this one;
  answers are checked for the shape their command expects;
- after a timeout, a garbled or unexpected answer, a transient ``ERR`` (the line corrupted the
  command) or a dropped link, the driver resynchronises: it completes an interrupted image
  payload with zeros, ends any partial line with ``\\n``, flushes, sends ``SYNC <n>`` and discards
  lines until ``OK SYNC <n>``; then it repeats the command if it is idempotent (``retries`` times);
- settings are read back, and :class:`cell.hal.SettingRefused` is raised when they differ.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from typing import Protocol, TypeVar

import numpy as np
import serial

from cell.hal import (
    DeviceBase,
    DeviceDisconnected,
    DeviceError,
    DeviceProtocolError,
    DeviceTimeout,
    DisplayState,
    PatternSpec,
    SettingRefused,
)
from cell.protocols import pattern_screen as P

T = TypeVar("T")

READ_SLICE_S = 0.05
"""pyserial read timeout: the longest a read blocks before the driver checks its deadline."""
WRITE_CHUNK = 1 << 16
"""Payloads go out in chunks, each with the write timeout, so a slow link that still moves is not
mistaken for a dead one."""
C = P.Command
REFUSAL_CODES = frozenset({P.ErrorCode.BAD_ARGUMENT, P.ErrorCode.BAD_SIZE})


class ScreenReplyError(DeviceError):
    """The screen answered ``ERR <code> <text>``; ``code`` is a :class:`ErrorCode` value."""

    def __init__(self, device: str, command: str, code: int, text: str) -> None:
        super().__init__(device, f"{command}: ERR {code} {text}")
        self.command = command
        self.code = code
        self.text = text


class SerialPort(Protocol):
    """The part of ``serial.Serial`` this driver uses (a scripted Fake in tests has the same)."""

    is_open: bool

    def open(self) -> None: ...

    def close(self) -> None: ...

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...

    def reset_input_buffer(self) -> None: ...

    @property
    def in_waiting(self) -> int: ...


class SerialPatternScreen(DeviceBase):
    """A :class:`cell.hal.PatternScreen` on a serial line.

    ``timeout_s`` bounds each answer, ``busy_timeout_s`` the answers that wait for the device to
    render (``PAT``, the end of an ``IMG`` upload). ``opener`` replaces ``serial_for_url`` (tests
    hand in a scripted port); it returns a port, open or not.
    """

    def __init__(
        self,
        url: str,
        *,
        timeout_s: float = 1.0,
        retries: int = 2,
        baudrate: int = 115200,
        name: str = "screen",
        busy_timeout_s: float = 10.0,
        opener: Callable[[], SerialPort] | None = None,
    ) -> None:
        if timeout_s <= 0 or busy_timeout_s <= 0 or retries < 0:
            raise ValueError("timeouts must be > 0 and retries >= 0")
        self.url = url
        self.name = name
        self.timeout_s = timeout_s
        self.busy_timeout_s = busy_timeout_s
        self.retries = retries
        self.baudrate = baudrate
        self._opener = opener
        self._port: SerialPort | None = None
        self._lock = asyncio.Lock()
        self._rx = bytearray()
        self._needs_sync = True
        self._pending_payload = 0  # bytes of an interrupted upload the device may still expect
        self._syncs = 0
        self._connected = False  # between connect() and close(): a lost link is reopened

    def __repr__(self) -> str:
        return f"SerialPatternScreen({self.url!r}, name={self.name!r})"

    # ------------------------------------------------------------------------------ lifecycle

    async def connect(self) -> None:
        """Open the port and synchronise with the device (raises if it does not answer)."""
        await self._locked(self._connect_blocking)

    async def close(self) -> None:
        await self._locked(self._disconnect_blocking)

    # --------------------------------------------------------------------------- PatternScreen

    async def identify(self) -> str:
        return await self._locked(self._run, self._identify_once, C.IDN)

    async def set_brightness(self, brightness_pct: float) -> None:
        if not (math.isfinite(brightness_pct) and 0.0 <= brightness_pct <= 100.0):
            raise SettingRefused(self.name, "brightness_pct", brightness_pct, "not sent: 0..100")
        await self._locked(self._set_brightness_blocking, brightness_pct)

    async def brightness(self) -> float:
        """The brightness the screen reports, percent."""
        return await self._locked(self._run, self._brightness_once, C.BRIGHTNESS_Q)

    async def show_pattern(self, spec: PatternSpec) -> DisplayState:
        return await self._locked(self._show_pattern_blocking, spec)

    async def upload_image(self, image: np.ndarray) -> DisplayState:
        header, payload = P.ImageHeader.of(image)
        return await self._locked(self._upload_blocking, header, payload)

    async def blank(self) -> DisplayState:
        return await self._locked(self._blank_blocking)

    async def display(self) -> DisplayState:
        return await self._locked(self._run, self._display_once, C.DISPLAY_Q)

    # ---------------------------------------------------------------------------------- extras

    async def next_error(self) -> tuple[int, str]:
        """Pop the oldest entry of the screen's error queue (``SYST:ERR?``; never repeated)."""
        return await self._locked(self._run, self._next_error_once, C.NEXT_ERROR)

    async def clear_errors(self) -> None:
        await self._locked(self._run, lambda: self._expect_empty(C.CLS.value), C.CLS)

    async def reset(self) -> None:
        """``*RST``: blank screen, default brightness (not repeated after a lost answer)."""
        await self._locked(self._run, lambda: self._expect_empty(C.RST.value), C.RST)

    # --------------------------------------------------------------------- blocking sequences

    async def _locked(self, fn: Callable[..., T], *args: object) -> T:
        async with self._lock:
            return await asyncio.to_thread(fn, *args)

    def _connect_blocking(self) -> None:
        if self._port is not None:
            return
        self._open_port()
        try:
            self._resync()
        except DeviceError:
            self._close_port()
            raise
        self._connected = True

    def _disconnect_blocking(self) -> None:
        self._connected = False
        self._close_port()

    def _set_brightness_blocking(self, pct: float) -> None:
        line = f"{P.Command.BRIGHTNESS.value} {P.format_brightness(pct)}"
        self._refusal_as(
            lambda: self._run(lambda: self._expect_empty(line), C.BRIGHTNESS), "brightness_pct", pct
        )
        read_back = self._run(self._brightness_once, C.BRIGHTNESS_Q)
        if not P.brightness_matches(pct, read_back):
            raise SettingRefused(self.name, "brightness_pct", pct, read_back)

    def _show_pattern_blocking(self, spec: PatternSpec) -> DisplayState:
        line = P.format_pattern(spec)
        self._refusal_as(
            lambda: self._run(lambda: self._expect_empty(line, self.busy_timeout_s), C.PATTERN),
            "pattern",
            spec,
        )
        state = self._run(self._display_once, C.DISPLAY_Q)
        if state.source != "pattern" or state.pattern != spec:
            raise SettingRefused(self.name, "pattern", spec, state.pattern or state.source)
        return state

    def _upload_blocking(self, header: P.ImageHeader, payload: bytes) -> DisplayState:
        shape = f"{header.width_px}x{header.height_px}x{header.channels}"
        self._refusal_as(
            lambda: self._run(lambda: self._upload_once(header, payload), C.IMAGE), "image", shape
        )
        state = self._run(self._display_once, C.DISPLAY_Q)
        if state.source != "image" or state.image_crc32 != header.crc32:
            raise SettingRefused(self.name, "image_crc32", header.crc32, state.image_crc32)
        return state

    def _blank_blocking(self) -> DisplayState:
        self._run(lambda: self._expect_empty(C.BLANK.value), C.BLANK)
        state = self._run(self._display_once, C.DISPLAY_Q)
        if state.source != "blank":
            raise SettingRefused(self.name, "source", "blank", state.source)
        return state

    def _refusal_as(self, fn: Callable[[], object], setting: str, requested: object) -> None:
        """Run ``fn``; an ``ERR`` that rejects the value itself becomes :class:`SettingRefused`."""
        try:
            fn()
        except ScreenReplyError as exc:
            if exc.code in REFUSAL_CODES:
                raise SettingRefused(
                    self.name, setting, requested, f"ERR {exc.code} {exc.text}"
                ) from exc
            raise

    # ---------------------------------------------------------------------- one attempt each

    def _identify_once(self) -> str:
        text = self._command(P.Command.IDN.value).text
        if text.count(",") != 3:
            raise DeviceProtocolError(
                self.name, f"*IDN? answer is not maker,model,serial,fw: {text!r}"
            )
        return text

    def _brightness_once(self) -> float:
        text = self._command(P.Command.BRIGHTNESS_Q.value).text
        try:
            value = float(text)
        except ValueError:
            raise DeviceProtocolError(
                self.name, f"BRIG? answer is not a number: {text!r}"
            ) from None
        if not (math.isfinite(value) and 0.0 <= value <= 100.0):
            raise DeviceProtocolError(self.name, f"BRIG? answer is not in 0..100: {text!r}")
        return value

    def _display_once(self) -> DisplayState:
        text = self._command(P.Command.DISPLAY_Q.value).text
        try:
            return P.parse_display(text)
        except P.AnswerError as exc:
            raise DeviceProtocolError(self.name, f"DISP?: {exc}") from None

    def _next_error_once(self) -> tuple[int, str]:
        text = self._command(P.Command.NEXT_ERROR.value).text
        code, _, detail = text.partition(" ")
        if not code.isdigit():
            raise DeviceProtocolError(self.name, f"SYST:ERR? answer has no code: {text!r}")
        return int(code), detail

    def _expect_empty(self, line: str, timeout_s: float | None = None) -> None:
        text = self._command(line, timeout_s).text
        if text:
            raise DeviceProtocolError(self.name, f"{line}: expected a bare OK, got 'OK {text}'")

    def _upload_once(self, header: P.ImageHeader, payload: bytes) -> None:
        self._reset_input()
        self._write(header.line().encode(P.ENCODING) + P.TERMINATOR)
        self._pending_payload = header.nbytes  # from here the device may be counting bytes
        try:
            ready = self._answer("IMG", self.timeout_s)
        except ScreenReplyError:
            self._pending_payload = 0  # the header was refused: the device is in line mode
            raise
        if ready.text != "READY":
            raise DeviceProtocolError(self.name, f"IMG: expected OK READY, got 'OK {ready.text}'")
        for start in range(0, len(payload), WRITE_CHUNK):
            chunk = payload[start : start + WRITE_CHUNK]
            self._write(chunk)
            self._pending_payload -= len(chunk)
        done = self._answer("IMG", self.busy_timeout_s)
        if done.text != P.format_crc(header.crc32):
            raise DeviceProtocolError(
                self.name, f"IMG: expected OK {P.format_crc(header.crc32)}, got 'OK {done.text}'"
            )

    # -------------------------------------------------------------------------------- the link

    def _run(self, attempt: Callable[[], T], command: P.Command) -> T:
        """One command with resynchronisation and, when it is idempotent, repeats."""
        tries = 1 + (self.retries if command in P.IDEMPOTENT else 0)
        failures: list[DeviceError] = []
        for _ in range(tries):
            if not self._connected:
                raise DeviceDisconnected(self.name, f"not connected to {self.url} (call connect)")
            try:
                if self._port is None:
                    self._open_port()
                if self._needs_sync:
                    self._resync()
                return attempt()
            except DeviceDisconnected as exc:
                self._close_port()
                failures.append(exc)
            except (DeviceTimeout, DeviceProtocolError) as exc:
                self._needs_sync = True
                failures.append(exc)
            except ScreenReplyError as exc:
                if exc.code not in P.TRANSIENT_CODES:
                    raise
                self._needs_sync = True
                failures.append(exc)
        last = failures[-1]
        if len(failures) == 1 or isinstance(last, ScreenReplyError):
            raise last
        first, final = (str(e).removeprefix(f"{self.name}: ") for e in (failures[0], last))
        raise type(last)(
            self.name, f"{tries} tries failed; first: {first}; last: {final}"
        ) from last

    def _command(self, line: str, timeout_s: float | None = None) -> P.Answer:
        self._reset_input()
        self._write(line.encode(P.ENCODING) + P.TERMINATOR)
        return self._answer(line.split()[0], timeout_s or self.timeout_s)

    def _answer(self, command: str, timeout_s: float) -> P.Answer:
        raw = self._read_line(timeout_s, command)
        try:
            answer = P.parse_answer(raw)
        except P.AnswerError as exc:
            raise DeviceProtocolError(self.name, f"{command}: {exc}") from None
        if not answer.ok:
            raise ScreenReplyError(self.name, command, answer.code, answer.text)
        return answer

    def _resync(self) -> None:
        """Bring the link back to a known state (see the module docstring)."""
        while self._pending_payload > 0:
            n = min(self._pending_payload, WRITE_CHUNK)
            self._write(bytes(n))
            self._pending_payload -= n
        self._write(P.TERMINATOR)
        self._reset_input()
        self._syncs += 1
        want = f"OK SYNC {self._syncs}".encode(P.ENCODING)
        self._write(f"SYNC {self._syncs}\n".encode(P.ENCODING))
        deadline = time.monotonic() + self.timeout_s
        others = 0
        while True:
            try:
                line = self._read_line(deadline - time.monotonic(), "SYNC")
            except DeviceTimeout:
                if others:
                    raise DeviceProtocolError(
                        self.name, f"resync: {others} line(s) came back, none was 'OK SYNC'"
                    ) from None
                raise
            # A partial line left in the device's answer stream may be glued in front of it.
            if line.rstrip(b"\r").endswith(want):
                self._needs_sync = False
                return
            others += 1

    def _read_line(self, timeout_s: float, command: str) -> bytes:
        deadline = time.monotonic() + max(0.0, timeout_s)
        port = self._require_port()
        while True:
            end = self._rx.find(P.TERMINATOR)
            if end >= 0:
                line = bytes(self._rx[:end])
                del self._rx[: end + 1]
                return line
            if len(self._rx) > P.MAX_ANSWER:
                self._rx.clear()
                raise DeviceProtocolError(self.name, f"{command}: answer over {P.MAX_ANSWER} bytes")
            if time.monotonic() >= deadline:
                raise DeviceTimeout(self.name, f"{command}: no answer within {timeout_s:.3g} s")
            try:
                self._rx += port.read(max(1, min(port.in_waiting, 4096)))
            except (serial.SerialException, OSError) as exc:
                raise DeviceDisconnected(self.name, f"{command}: link lost: {exc}") from exc

    def _write(self, data: bytes) -> None:
        port = self._require_port()
        try:
            port.write(data)
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeout(self.name, f"write timed out: {exc}") from exc
        except (serial.SerialException, OSError) as exc:
            raise DeviceDisconnected(self.name, f"link lost while writing: {exc}") from exc

    def _reset_input(self) -> None:
        port = self._require_port()
        try:
            port.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise DeviceDisconnected(self.name, f"link lost: {exc}") from exc
        self._rx.clear()

    def _require_port(self) -> SerialPort:
        if self._port is None:
            raise DeviceDisconnected(self.name, "not connected (call connect first)")
        return self._port

    def _open_port(self) -> None:
        try:
            if self._opener is not None:
                port = self._opener()
            else:
                port = serial.serial_for_url(
                    self.url,
                    baudrate=self.baudrate,
                    timeout=READ_SLICE_S,
                    write_timeout=self.timeout_s,
                    do_not_open=True,
                )
            if not port.is_open:
                port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceDisconnected(self.name, f"cannot open {self.url}: {exc}") from exc
        self._port = port
        self._rx.clear()
        self._needs_sync = True
        # A new link carries no half-sent payload (a TCP reconnect is a new device session;
        # on a serial line the zero fill would still be needed, so keep it for those).
        if self.url.startswith("socket://"):
            self._pending_payload = 0

    def _close_port(self) -> None:
        port, self._port = self._port, None
        self._needs_sync = True
        if port is not None:
            # pyserial's socket:// close() skips closing its socket when shutdown() fails (the
            # peer reset the connection), which leaks it: close that socket ourselves.
            sock = getattr(port, "_socket", None)
            # Closing a link that is already gone must not hide why it went.
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()
            if sock is not None:
                sock.close()
