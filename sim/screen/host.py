"""Serves one :class:`ScreenFirmware` on a pty and on a TCP socket at the same time, plus the
JSON-lines control port (fault injection and inspection, docs/protocols/pattern-screen.md).

The pty is what a USB-serial screen looks like to the driver (``/dev/pts/N``); the TCP socket is
pyserial's ``socket://127.0.0.1:P``. Every link gets its own firmware session (its own line
parser) over the one shared device state. Firmware work runs in a worker thread, so a pattern
being rendered never stalls the other link or the control port.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import logging
import os
import tty
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.protocols.loopback import LoopbackServer
from sim.control import ControlServer, Handler
from sim.screen.firmware import ScreenFirmware, ScreenSession

log = logging.getLogger(__name__)

PTY_OUT_LIMIT = 1 << 16
"""Answer bytes held for a pty nobody reads; beyond this they are dropped, as a UART overruns."""
FAULTS = ("garble", "drop_link", "mute", "slow", "reboot", "drop_answers", "wrong_pattern")


class ScreenHost:
    """The firmware on its wires. ``port=0`` picks a free TCP port; ``pty=False`` serves TCP only.

    The Python API (:meth:`display_info`, :meth:`write_frame`, :meth:`fault`,
    :meth:`clear_faults`) is what the control port serves, for in-process use.
    """

    def __init__(
        self,
        firmware: ScreenFirmware,
        *,
        host: str = "127.0.0.1",
        port: int = 15021,
        pty: bool = True,
        control_port: int | None = 0,
        clock: Clock | None = None,
        poll_interval_s: float = 0.05,
    ) -> None:
        self.firmware = firmware
        self._host = host
        self._want_pty = pty
        self._control_port = control_port
        self._clock = clock or MonotonicClock()
        self._poll_interval_s = poll_interval_s
        self._slow_s = 0.0
        self._tcp = LoopbackServer(self._serve_tcp, host, port)
        self._control: ControlServer | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._links: dict[ScreenSession, Callable[[bytes], None]] = {}
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self._pty_path: str | None = None
        self._pty_in: asyncio.Queue[bytes] = asyncio.Queue()
        self._pty_out = bytearray()

    # ------------------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        await self._tcp.start()
        if self._want_pty:
            self._open_pty()
        if self._control_port is not None:
            self._control = ControlServer(self.handlers(), self._host, self._control_port)
            await self._control.start()
        self._spawn(self._poll_payloads(), "screen-poll")

    async def close(self) -> None:
        if self._control is not None:
            await self._control.close()
            self._control = None
        await self._tcp.close(abort=True)
        for t in list(self._tasks):
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._close_pty()

    @property
    def url(self) -> str:
        """The pyserial URL of the TCP link, ``socket://host:port``."""
        if not self._tcp.listening:
            raise RuntimeError("screen host not started")
        return f"socket://{self._tcp.address}"

    @property
    def pty_path(self) -> str | None:
        return self._pty_path

    @property
    def control_address(self) -> str | None:
        return self._control.address if self._control is not None else None

    def addresses(self) -> dict[str, Any]:
        """The first line ``cell twin screen`` prints."""
        return {
            "twin": "screen",
            "url": self.url,
            "pty": self.pty_path,
            "control": self.control_address,
            "resolution": [self.firmware.width_px, self.firmware.height_px],
        }

    # ----------------------------------------------------------------------------- Python API

    def display_info(self) -> dict[str, Any]:
        fw = self.firmware
        image = fw.image
        return {
            "display": asdict(fw.display),
            "image": asdict(image) if image is not None else None,
            "errors": [list(e) for e in fw.errors],
            "faults": {**fw.faults, "slow_s": self._slow_s},
            "tcp_clients": self._tcp.clients,
        }

    def write_frame(self, path: str | None = None) -> dict[str, Any]:
        """The framebuffer, (H, W, 3) uint8: written to ``path`` (``.npy``, else PNG) or, with no
        path, returned inline as base64 PNG (large: prefer a path for full-size frames)."""
        fw = self.firmware
        state, frame = fw.display, fw.framebuffer
        info: dict[str, Any] = {"shape": list(frame.shape), "sequence": state.sequence}
        if path is not None and path.endswith(".npy"):
            np.save(path, frame)
            return {**info, "path": str(Path(path).resolve()), "format": "npy"}
        from PIL import Image  # only the frame command needs pillow

        buf = io.BytesIO()
        Image.fromarray(frame, "RGB").save(buf, format="PNG")
        if path is not None:
            Path(path).write_bytes(buf.getvalue())
            return {**info, "path": str(Path(path).resolve()), "format": "png"}
        return {**info, "format": "png", "png_b64": base64.b64encode(buf.getvalue()).decode()}

    async def fault(self, name: str, **args: Any) -> dict[str, Any]:
        """Inject one fault; see ``FAULTS`` and docs/protocols/pattern-screen.md."""
        fw = self.firmware
        if name == "garble":
            await asyncio.to_thread(fw.garble, int(args.get("count", 1)))
        elif name == "mute":
            await asyncio.to_thread(fw.mute, bool(args.get("on", True)))
        elif name == "slow":
            delay_s = float(args.get("delay_s", 0.5))
            if not 0.0 <= delay_s <= 60.0:
                raise ValueError(f"delay_s must be in 0..60, got {delay_s}")
            self._slow_s = delay_s
        elif name == "reboot":
            await asyncio.to_thread(fw.reboot, float(args.get("boot_s", 0.0)))
        elif name == "drop_link":
            return {"dropped": await self.drop_link()}
        elif name == "drop_answers":
            await asyncio.to_thread(fw.drop_answers, int(args.get("count", 1)))
        elif name == "wrong_pattern":
            await asyncio.to_thread(fw.wrong_pattern, int(args.get("count", 1)))
        else:
            raise ValueError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
        return {}

    async def drop_link(self) -> int:
        """Cut every TCP client connection (the pty cannot be unplugged); returns how many."""
        return await self._tcp.drop_connections(abort=True)

    async def clear_faults(self) -> None:
        self._slow_s = 0.0
        await asyncio.to_thread(self.firmware.clear_faults)

    def handlers(self) -> Mapping[str, Handler]:
        async def display(_: dict[str, Any]) -> dict[str, Any]:
            return await asyncio.to_thread(self.display_info)

        async def frame(req: dict[str, Any]) -> dict[str, Any]:
            return await asyncio.to_thread(self.write_frame, req.get("path"))

        async def fault(req: dict[str, Any]) -> dict[str, Any]:
            name = req.pop("name", None)
            if not isinstance(name, str):
                raise ValueError(f'fault needs "name", one of {", ".join(FAULTS)}')
            return await self.fault(name, **req)

        async def clear_faults(_: dict[str, Any]) -> dict[str, Any]:
            await self.clear_faults()
            return {}

        return {"display": display, "frame": frame, "fault": fault, "clear_faults": clear_faults}

    # ---------------------------------------------------------------------------------- links

    def _spawn(self, coro: Any, name: str) -> None:
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _process(self, session: ScreenSession, data: bytes) -> bytes:
        out = await asyncio.to_thread(session.feed, data)
        if out and self._slow_s > 0:
            await self._clock.sleep(self._slow_s)
        return out

    async def _poll_payloads(self) -> None:
        while True:
            await self._clock.sleep(self._poll_interval_s)
            for session, write in list(self._links.items()):
                if session.receiving_payload:
                    out = await asyncio.to_thread(session.poll)
                    if out:
                        write(out)

    async def _serve_tcp(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        session = self.firmware.session()
        self._links[session] = writer.write
        try:
            while data := await reader.read(1 << 16):
                out = await self._process(session, data)
                if out and not writer.is_closing():
                    writer.write(out)
                    await writer.drain()
        finally:
            self._links.pop(session, None)

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # Raw: no echo, no line editing, no CR/LF translation, no XON/XOFF, so every byte
        # (garbage included) reaches the firmware as sent. Holding the slave open keeps the
        # master readable while no client has the port open.
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master_fd, self._slave_fd = master, slave
        self._pty_path = os.ttyname(slave)
        loop = asyncio.get_running_loop()
        loop.add_reader(master, self._on_pty_readable)
        session = self.firmware.session()
        self._links[session] = self._pty_write
        self._spawn(self._serve_pty(session), "screen-pty")

    def _close_pty(self) -> None:
        if self._master_fd is None:
            return
        loop = asyncio.get_running_loop()
        loop.remove_reader(self._master_fd)
        loop.remove_writer(self._master_fd)
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master_fd = self._slave_fd = None

    def _on_pty_readable(self) -> None:
        assert self._master_fd is not None
        try:
            data = os.read(self._master_fd, 1 << 16)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EIO would mean no slave is open; we hold one, so log it
            log.warning("pty read failed: %s", exc)
            return
        if data:
            self._pty_in.put_nowait(data)

    async def _serve_pty(self, session: ScreenSession) -> None:
        while True:
            data = await self._pty_in.get()
            out = await self._process(session, data)
            if out:
                self._pty_write(out)

    def _pty_write(self, data: bytes) -> None:
        if self._master_fd is None:
            return
        if len(self._pty_out) + len(data) > PTY_OUT_LIMIT:
            log.warning("pty output overrun: %d answer bytes dropped", len(data))
            return
        self._pty_out += data
        self._flush_pty()

    def _flush_pty(self) -> None:
        fd = self._master_fd
        if fd is None:
            return
        loop = asyncio.get_running_loop()
        try:
            while self._pty_out:
                n = os.write(fd, self._pty_out)
                del self._pty_out[:n]
        except (BlockingIOError, InterruptedError):
            loop.add_writer(fd, self._flush_pty)  # the client is not reading; try again later
            return
        except OSError as exc:
            log.warning("pty write failed: %s", exc)
            self._pty_out.clear()
        loop.remove_writer(fd)
