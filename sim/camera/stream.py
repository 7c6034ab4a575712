"""The camera twin on a real transport: MJPEG over HTTP on 127.0.0.1, as a network camera serves it.

:class:`CameraStreamServer` wraps any in-process camera twin (a :class:`cell.hal.Camera` such as
:class:`sim.camera.twin.SimCamera`) and serves, on one HTTP port:

- ``GET /stream``: ``multipart/x-mixed-replace`` JPEG parts, free-running at ``fps``. Each frame
  carries its stamp (sequence, exposure start on the camera's clock, settings generation) in a
  strip below the picture and in its part headers (:mod:`cell.protocols.camera_stream`). A slow
  client gets the newest frame, never a queue of old ones (the one-slot mailbox drops the rest).
- ``GET /settings`` and ``PUT /settings`` (JSON): the read-back, or ``409`` naming the refused
  setting; ``GET /time``: the camera's clock, for the driver to map stamps onto its own.

Frames are rendered only while a stream client is connected (a camera nobody watches costs no
CPU). Faults (docs/protocols/camera-twin.md) come over the JSON-lines control port: the stream
stops, repeats an old frame, lags, or drops its connections; the sensor reads out black or
saturated. Construction does no I/O.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.hal import Camera, CameraSettings, DeviceError, Frame, SettingRefused
from cell.protocols import camera_stream as P
from cell.protocols.loopback import LoopbackServer
from sim.camera.http_wire import jsonable as _jsonable
from sim.camera.http_wire import read_request as _read_request
from sim.camera.http_wire import respond as _respond
from sim.control import ControlServer, Handler

log = logging.getLogger(__name__)

STREAM_FAULTS = ("no_frames", "black", "saturated", "stale", "late", "disconnect")
_SENSOR_FAULTS = ("black", "saturated")  # the twin's own read-out faults
_SAMPLING = {
    "444": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
    "420": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
}


@dataclass(frozen=True)
class EncodedFrame:
    """One JPEG part ready to send, and its stamp."""

    stamp: P.FrameStamp
    jpeg: bytes

    def part(self) -> bytes:
        s = self.stamp
        head = (
            f"--{P.BOUNDARY}\r\n"
            "Content-Type: image/jpeg\r\n"
            f"Content-Length: {len(self.jpeg)}\r\n"
            f"{P.HEADER_SEQUENCE}: {s.sequence}\r\n"
            f"{P.HEADER_EXPOSURE_START}: {s.exposure_start_s:.9f}\r\n"
            f"{P.HEADER_EXPOSURE_US}: {s.exposure_us}\r\n"
            f"{P.HEADER_GENERATION}: {s.generation}\r\n\r\n"
        )
        return head.encode("ascii") + self.jpeg + b"\r\n"


def encode_frame(
    frame: Frame, generation: int, jpeg_quality: int, chroma: str = "444"
) -> EncodedFrame:
    """The twin's frame as a stamped JPEG (RGB as colour, mono as a grey JPEG). ``chroma``
    "444" keeps full colour resolution (the default: the patterns' colour edges are the signal);
    "420" halves it both ways, as most network cameras do."""
    image = frame.image
    if image.dtype != np.uint8:  # 12-bit never reaches here (refused); keep the top 8 bits
        image = (image >> 4).astype(np.uint8)
    h, w = image.shape[:2]
    fmt: Any = "mono8" if image.ndim == 2 else "rgb8"
    stamp = P.FrameStamp(
        sequence=frame.sequence,
        exposure_start_ns=round(frame.exposure_start_s * 1e9),
        exposure_us=round(frame.settings.exposure_us),
        generation=generation,
        width_px=w,
        height_px=h,
        pixel_format=fmt,
    )
    stamped = P.stamp_image(image, stamp)
    if stamped.ndim == 3:
        stamped = cv2.cvtColor(stamped, cv2.COLOR_RGB2BGR)
    sampling = _SAMPLING[chroma]
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality), cv2.IMWRITE_JPEG_SAMPLING_FACTOR]
    ok, buf = cv2.imencode(".jpg", stamped, [*params, sampling])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return EncodedFrame(stamp, buf.tobytes())


class _Client:
    """One stream connection: a one-slot mailbox of the newest frame."""

    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        self.slot: EncodedFrame | None = None
        self.ready = asyncio.Event()

    def offer(self, frame: EncodedFrame) -> None:
        self.slot = frame  # an unsent older frame is dropped: newest wins
        self.ready.set()


class CameraStreamServer:
    """Serves ``camera`` as MJPEG over HTTP (see the module docstring).

    ``port=0`` picks a free port; ``control_port=None`` serves no control port (in-process use
    calls :meth:`fault` directly). ``clock`` must be the camera's clock (its stamps are on it).
    """

    def __init__(
        self,
        camera: Camera,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        control_port: int | None = 0,
        fps: float = 10.0,
        jpeg_quality: int = 90,
        chroma: str = "444",
        clock: Clock | None = None,
        extra_handlers: Mapping[str, Handler] | None = None,
    ) -> None:
        if not fps > 0 or not 1 <= jpeg_quality <= 100:
            raise ValueError(f"fps > 0 and jpeg_quality 1..100 expected: {fps}, {jpeg_quality}")
        self.camera = camera
        self.clock: Clock = clock or getattr(camera, "clock", None) or MonotonicClock()
        self.fps = fps
        if chroma not in _SAMPLING:
            raise ValueError(f"chroma must be one of {sorted(_SAMPLING)}, got {chroma!r}")
        self.jpeg_quality = jpeg_quality
        self.chroma = chroma
        self._host = host
        self._http = LoopbackServer(self._serve, host, port)
        self._control_port = control_port
        self._extra = dict(extra_handlers or {})
        self._control: ControlServer | None = None
        self._tasks: set[asyncio.Task[Any]] = set()
        self._clients: set[_Client] = set()
        self._watched = asyncio.Event()
        self._lock = asyncio.Lock()  # settings change between frames, never during one
        self.generation = 0
        self.faults: dict[str, Any] = {}
        self.last: EncodedFrame | None = None
        self.frames_sent = 0
        self.last_error: str | None = None
        self._down_until_s = 0.0

    # ------------------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        await self.camera.connect()
        await self._http.start()
        if self._control_port is not None:
            self._control = ControlServer(self.handlers(), self._host, self._control_port)
            await self._control.start()
        self._spawn(self._produce(), "camera-stream-produce")

    async def close(self) -> None:
        if self._control is not None:
            await self._control.close()
            self._control = None
        await self._http.close(abort=True)
        for t in list(self._tasks):
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        await self.camera.close()

    @property
    def url(self) -> str:
        return f"http://{self._host}:{self._http.port}{P.STREAM_PATH}"

    def addresses(self) -> dict[str, Any]:
        """The first line ``cell twin camera`` prints."""
        return {
            "twin": "camera",
            "url": self.url,
            "settings": f"http://{self._host}:{self._http.port}{P.SETTINGS_PATH}",
            "control": self._control.address if self._control is not None else None,
            "sensor_size_px": list(self.camera.sensor_size_px),
            "fps": self.fps,
        }

    def _spawn(self, coro: Any, name: str) -> None:
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    # ------------------------------------------------------------------------------- frames

    async def _produce(self) -> None:
        period = 1.0 / self.fps
        while True:
            await self._watched.wait()
            t0 = self.clock.now_s()
            if "no_frames" in self.faults:
                pass  # the sensor stopped: the link stays up, nothing comes
            elif "stale" in self.faults and self.last is not None:
                self._publish(self.last)  # the old frame again, with its old stamp
            else:
                try:
                    async with self._lock:
                        frame = await self.camera.capture(timeout_s=max(5.0, 10 * period))
                        generation = self.generation
                    encoded = await asyncio.to_thread(
                        encode_frame, frame, generation, self.jpeg_quality, self.chroma
                    )
                    self.last_error = None
                except (DeviceError, RuntimeError, ValueError, OSError) as exc:
                    self.last_error = f"{type(exc).__name__}: {exc}"
                    log.warning("camera twin capture failed: %s", exc)
                else:
                    if generation != self.generation:
                        continue  # settings changed while it was encoded: never send it
                    late_s = float(self.faults.get("late", 0.0))
                    if late_s > 0:
                        self._spawn(self._publish_later(encoded, late_s), "camera-stream-late")
                    else:
                        self._publish(encoded)
            await self.clock.sleep(max(0.0, t0 + period - self.clock.now_s()))

    def _publish(self, frame: EncodedFrame) -> None:
        self.last = frame  # what a new client gets first: the newest frame actually sent
        for c in list(self._clients):
            c.offer(frame)

    async def _publish_later(self, frame: EncodedFrame, delay_s: float) -> None:
        await self.clock.sleep(delay_s)
        self._publish(frame)

    # --------------------------------------------------------------------------------- HTTP

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            method, path, body = await asyncio.wait_for(_read_request(reader), 10.0)
            if path == P.STREAM_PATH and method == "GET":
                await self._stream(writer)
            else:
                status, answer = await self._route(method, path, body)
                _respond(writer, status, answer)
                await writer.drain()
        except (TimeoutError, ValueError):
            pass  # not HTTP, too slow to ask, or a bad request: the connection is closed

    async def _route(self, method: str, path: str, body: bytes) -> tuple[int, dict[str, Any]]:
        if path == P.TIME_PATH and method == "GET":
            return 200, {"now_s": self.clock.now_s()}
        if path == P.SETTINGS_PATH and method == "GET":
            return 200, self.settings_info()
        if path == P.SETTINGS_PATH and method in ("PUT", "POST"):
            try:
                req = json.loads(body or b"{}")
                if not isinstance(req, dict):
                    raise ValueError("a JSON object expected")
                merged = {**P.settings_to_json(self._settings()), **req}
                settings = P.settings_from_json(merged)
            except (ValueError, KeyError, TypeError) as exc:
                return 400, {"error": f"bad settings: {exc}"}
            try:
                await self.configure(settings)
            except SettingRefused as exc:
                return 409, {
                    "error": str(exc),
                    "setting": exc.setting,
                    "requested": _jsonable(exc.requested),
                    "read_back": _jsonable(exc.read_back),
                    **self.settings_info(),
                }
            return 200, self.settings_info()
        return 404, {"error": f"no such resource: {method} {path}"}

    def _settings(self) -> CameraSettings:
        return getattr(self.camera, "settings", None) or CameraSettings(exposure_us=10_000.0)

    def settings_info(self) -> dict[str, Any]:
        return {
            "settings": P.settings_to_json(self._settings()),
            "generation": self.generation,
            "sensor_size_px": list(self.camera.sensor_size_px),
            "pixel_formats": list(P.STREAM_FORMATS),
            "fps": self.fps,
            "jpeg_quality": self.jpeg_quality,
            "chroma": self.chroma,
        }

    async def configure(self, settings: CameraSettings) -> CameraSettings:
        """What ``PUT /settings`` does: the transport's own limits, then the camera's."""
        current = self._settings()
        if settings.pixel_format not in P.STREAM_FORMATS:
            raise SettingRefused(
                "camera-stream", "pixel_format", settings.pixel_format, current.pixel_format
            )
        width = settings.roi.width_px if settings.roi is not None else self.camera.sensor_size_px[0]
        if width < P.MIN_WIDTH_PX:
            raise SettingRefused("camera-stream", "roi", settings.roi, current.roi)
        async with self._lock:
            read_back = await self.camera.configure(settings)
            self.generation += 1  # frames of the old settings now carry an old generation
            if (read_back.roi, read_back.pixel_format) != (current.roi, current.pixel_format):
                # a decoder keeps the first frame's size and format for the whole stream, so a
                # new geometry ends the streams (clients reconnect), as network cameras do
                self.last = None
                for c in list(self._clients):
                    c.writer.transport.abort()
        return read_back

    async def _stream(self, writer: asyncio.StreamWriter) -> None:
        writer.write(
            (
                "HTTP/1.1 200 OK\r\n"
                f"Content-Type: {P.CONTENT_TYPE}\r\n"
                "Cache-Control: no-cache, no-store\r\nPragma: no-cache\r\n"
                "Connection: close\r\n\r\n"
            ).encode("ascii")
        )
        client = _Client(writer)
        self._clients.add(client)
        self._watched.set()
        if self.last is not None and "no_frames" not in self.faults:
            client.offer(self.last)  # lets the reader probe the format at once; it is old
        try:
            while True:
                await client.ready.wait()
                client.ready.clear()
                frame, client.slot = client.slot, None
                if frame is None:
                    continue
                writer.write(frame.part())
                await writer.drain()
                self.frames_sent += 1
        finally:
            self._clients.discard(client)
            if not self._clients:
                self._watched.clear()

    # ----------------------------------------------------------------------- fault injection

    async def fault(self, name: str, **args: Any) -> dict[str, Any]:
        """Inject one of :data:`STREAM_FAULTS` (docs/protocols/camera-twin.md)."""
        if name not in STREAM_FAULTS:
            raise ValueError(f"unknown camera fault {name!r}; known: {', '.join(STREAM_FAULTS)}")
        if name in _SENSOR_FAULTS:
            inject: Callable[..., None] | None = getattr(self.camera, "inject", None)
            if inject is None:
                raise ValueError(f"fault {name!r}: this camera has no sensor fault injection")
            inject(name)
            self.faults[name] = True
        elif name == "late":
            late_s = float(args.get("late_s", 1.0))
            if not 0.0 < late_s <= 60.0:
                raise ValueError(f"late_s must be in (0, 60], got {late_s}")
            self.faults["late"] = late_s
        elif name == "disconnect":
            down_s = float(args.get("down_s", 0.0))
            if not 0.0 <= down_s <= 60.0:
                raise ValueError(f"down_s must be in 0..60, got {down_s}")
            dropped = len(self._clients)
            await self._http.close(abort=True)
            if down_s > 0:
                self._down_until_s = self.clock.now_s() + down_s
                self._spawn(self._relisten_after(down_s), "camera-stream-down")
            else:
                await self._http.start()
            return {"dropped": dropped, "down_s": down_s}
        else:
            self.faults[name] = True
        return {"faults": dict(self.faults)}

    async def _relisten_after(self, down_s: float) -> None:
        await self.clock.sleep(down_s)
        await self._http.start()

    async def clear_faults(self) -> None:
        self.faults.clear()
        clear = getattr(self.camera, "clear_faults", None)
        if clear is not None:
            clear()

    def status(self) -> dict[str, Any]:
        return {
            "url": self.url,
            "listening": self._http.listening,
            "clients": len(self._clients),
            "frames_sent": self.frames_sent,
            "last_sequence": self.last.stamp.sequence if self.last is not None else None,
            "faults": dict(self.faults),
            "last_error": self.last_error,
            **self.settings_info(),
        }

    def handlers(self) -> Mapping[str, Handler]:
        """Control-port commands: the camera twin's own (``defects``, ``placement``, ...), with
        ``fault``/``clear_faults``/``status`` taken over by the stream's."""

        async def fault(req: dict[str, Any]) -> dict[str, Any]:
            name = req.pop("name", None)
            if not isinstance(name, str):
                raise ValueError(f'fault needs "name", one of {", ".join(STREAM_FAULTS)}')
            return await self.fault(name, **req)

        async def clear(_: dict[str, Any]) -> dict[str, Any]:
            await self.clear_faults()
            return {"faults": {}}

        own = getattr(self.camera, "handlers", None)
        camera_handlers: dict[str, Handler] = dict(own()) if own is not None else {}
        camera_status = camera_handlers.pop("status", None)

        async def status(req: dict[str, Any]) -> dict[str, Any]:
            out = self.status()
            if camera_status is not None:
                got = camera_status(req)
                out["camera"] = await got if asyncio.iscoroutine(got) else got
            return out

        return {
            **camera_handlers,
            **self._extra,
            "fault": fault,
            "clear_faults": clear,
            "status": status,
        }
