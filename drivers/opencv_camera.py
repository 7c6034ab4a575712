"""The camera driver on OpenCV's ``cv2.VideoCapture``: V4L2/UVC devices and network streams.

Sources:
- ``/dev/videoN`` or an index: V4L2. Exposure and gain through ``CAP_PROP_EXPOSURE``/``GAIN``
  (V4L2 units: ``exposure_unit_us`` per step, ``gain_unit_db`` per step if known), region of
  interest and mono8 in software; every value read back. Frame times from the kernel's buffer
  timestamp (``CAP_PROP_POS_MSEC``, CLOCK_MONOTONIC), taken conservatively as the *end* of the
  frame, so an exposure is assumed to start one exposure and one frame period earlier.
- ``http://host:port/stream``: an MJPEG network camera through FFmpeg that speaks the camera-twin
  transport (:mod:`cell.protocols.camera_stream`): settings over ``/settings``, its clock over
  ``/time``, and a stamp in every frame. Frames without a valid stamp are refused: nothing else
  proves when an MJPEG frame was exposed (``CAP_PROP_POS_MSEC`` is a guess there).

The trigger rule: :meth:`OpenCvCamera.capture` notes the trigger time, then reads (drains)
frames until one was exposed after it, with the settings read back by the last
:meth:`~OpenCvCamera.configure`; older frames, frames of old settings and stuck read-outs (every
pixel 0 or full scale) are refused and counted, and the timeout error says what was refused. A
lost link is reopened (and the settings re-applied) within the same deadline. Every OpenCV call
runs in one worker thread of this driver, one at a time.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.hal import (
    CameraSettings,
    DeviceBase,
    DeviceDisconnected,
    DeviceProtocolError,
    DeviceTimeout,
    Frame,
    SettingRefused,
)
from cell.protocols import camera_stream as P
from drivers.camera_http import ClockSync, HttpCameraControl, base_url

_APIS = {"auto": None, "ffmpeg": cv2.CAP_FFMPEG, "v4l2": cv2.CAP_V4L2, "any": cv2.CAP_ANY}
V4L2_MANUAL_EXPOSURE = 1  # V4L2_EXPOSURE_MANUAL in the exposure_auto menu
RETRY_PAUSE_S = 0.2
_WHY = {
    "before_trigger": "exposed before the trigger",
    "old_settings": "taken with other settings than those read back",
    "black": "black (every pixel 0)",
    "saturated": "saturated (every pixel full scale)",
    "uniform": "uniform (every pixel equal)",
    "unstamped": "without a readable stamp",
    "wrong_size": "of the wrong size",
}


@dataclass(frozen=True)
class _Read:
    ok: bool
    image: np.ndarray | None
    pos_msec: float
    arrival_s: float  # time.monotonic() when the read returned


class OpenCvCamera(DeviceBase):
    """:class:`cell.hal.Camera` on ``cv2.VideoCapture`` (see the module docstring).

    ``timeout_s`` bounds opening, each read and each HTTP call, and is the default capture
    timeout. ``api``: "auto" (FFmpeg for URLs, V4L2 for devices), "ffmpeg", "v4l2" or "any".
    ``refuse_uniform`` refuses frames whose pixels are all equal (a stuck read-out).
    ``capture_factory`` replaces ``cv2.VideoCapture`` (tests).
    """

    def __init__(
        self,
        source: str | int,
        *,
        timeout_s: float = 2.0,
        api: str = "auto",
        name: str = "camera",
        clock: Clock | None = None,
        settings_url: str | None = None,
        refuse_uniform: bool = True,
        exposure_unit_us: float = 100.0,
        gain_unit_db: float | None = None,
        capture_factory: Callable[..., Any] | None = None,
    ) -> None:
        if api not in _APIS:
            raise ValueError(f"api must be one of {sorted(_APIS)}, got {api!r}")
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.source = source
        self.name = name
        self.timeout_s = timeout_s
        self.clock: Clock = clock or MonotonicClock()
        self.refuse_uniform = refuse_uniform
        self.exposure_unit_us = exposure_unit_us
        self.gain_unit_db = gain_unit_db
        self.is_stream = isinstance(source, str) and "://" in source
        self.who = f"{name} {source}"
        chosen = _APIS[api]
        if chosen is None:
            chosen = cv2.CAP_FFMPEG if self.is_stream else cv2.CAP_V4L2
        self._api: int = chosen
        self._factory = capture_factory or cv2.VideoCapture
        self._http: HttpCameraControl | None = None
        if self.is_stream:
            base = base_url(str(source)) if settings_url is None else settings_url
            self._http = HttpCameraControl(base.removesuffix(P.SETTINGS_PATH), self.who, timeout_s)
        self._cap: Any = None
        self._executor: ThreadPoolExecutor | None = None
        self._lock = asyncio.Lock()
        self._connected = False
        self._sensor: tuple[int, int] | None = None
        self._settings: CameraSettings | None = None
        self._wanted: CameraSettings | None = None  # re-applied after a reconnect
        self._generation = 0
        self._sync = ClockSync(0.0, 0.0)
        self._last_sequence = -1
        self.reconnects = 0

    # ------------------------------------------------------------------------------ lifecycle

    @property
    def sensor_size_px(self) -> tuple[int, int]:
        if self._sensor is None:
            raise DeviceDisconnected(self.who, "not connected (call connect)")
        return self._sensor

    @property
    def settings(self) -> CameraSettings | None:
        """The settings as last read back (None before :meth:`connect`)."""
        return self._settings

    async def _run(self, fn: Callable[[], Any]) -> Any:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix=f"{self.name}-opencv")
        return await asyncio.get_running_loop().run_in_executor(self._executor, fn)

    async def connect(self) -> None:
        async with self._lock:
            if self._connected:
                return
            if self._http is not None:
                await self._sync_stream()
            await self._open()
            if self._http is None:
                self._read_device_state()
            self._connected = True

    async def close(self) -> None:
        async with self._lock:
            self._connected = False
            executor, self._executor = self._executor, None
            if executor is None:
                return
            cap, self._cap = self._cap, None
            if cap is not None:
                with contextlib.suppress(Exception):
                    await asyncio.get_running_loop().run_in_executor(executor, cap.release)
            await asyncio.to_thread(executor.shutdown, True)

    async def _sync_stream(self) -> None:
        """Settings, sensor size and clock offset from the camera's HTTP endpoints."""
        http = self._http
        assert http is not None
        info = await asyncio.to_thread(http.info)
        self._settings, self._generation = http.parse(info)
        try:
            w, h = (int(v) for v in info["sensor_size_px"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DeviceProtocolError(self.who, f"no sensor size in {info}") from exc
        self._sensor = (w, h)
        self._sync = await asyncio.to_thread(http.sync, self.clock.now_s)

    async def _open(self) -> None:
        def open_capture() -> Any:
            ms = int(self.timeout_s * 1000)
            params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]
            cap = self._factory(self.source, self._api, params)
            if not cap.isOpened():
                cap.release()
                return None
            return cap

        cap = await self._run(open_capture)
        if cap is None:
            raise DeviceDisconnected(
                self.who, f"cannot open (no device or stream answered in {self.timeout_s} s)"
            )
        self._cap = cap

    async def _drop_capture(self) -> None:
        cap, self._cap = self._cap, None
        if cap is not None:
            with contextlib.suppress(Exception):
                await self._run(cap.release)

    async def _reconnect(self) -> None:
        """Reopen the link; a camera that came back gets the wanted settings again."""
        await self._drop_capture()
        if self._http is not None:
            await self._sync_stream()
            if self._wanted is not None and self._wanted != self._settings:
                await self._apply(self._wanted)
        await self._open()
        if self._http is None:
            self._read_device_state()
            if self._wanted is not None:
                await self._apply(self._wanted)
        self.reconnects += 1

    def _check_link(self) -> None:
        if not self._connected:
            raise DeviceDisconnected(self.who, "not connected (call connect)")

    # ------------------------------------------------------------------------------- settings

    async def configure(self, settings: CameraSettings) -> CameraSettings:
        """Apply and read back every value; raises :class:`SettingRefused` naming the device,
        the setting, what was asked and what was read back (no silent ignore)."""
        async with self._lock:
            self._check_link()
            read_back = await self._apply(settings)
            self._wanted = settings
            return read_back

    async def _apply(self, settings: CameraSettings) -> CameraSettings:
        if self._http is not None:
            http, before = self._http, self._settings
            read_back, generation = await asyncio.to_thread(http.put, settings)
            self._settings, self._generation = read_back, generation
            if before is None or (before.roi, before.pixel_format) != (
                read_back.roi,
                read_back.pixel_format,
            ):
                # FFmpeg keeps the first frame's size and format for the whole stream: a new
                # geometry needs a fresh stream
                await self._drop_capture()
                await self._open()
        else:
            read_back = await self._run(lambda: self._apply_device(settings))
            self._settings = read_back
        _check_read_back(self.who, settings, read_back, self._tolerances())
        return read_back

    def _tolerances(self) -> tuple[float, float]:
        """Half a device step for exposure [us] and gain [dB]: a rounded value is taken."""
        if self._http is not None:
            return 0.5 + 1e-6, 0.05 + 1e-6
        return self.exposure_unit_us / 2 + 1e-6, (self.gain_unit_db or 0.0) / 2 + 1e-6

    def _read_device_state(self) -> None:
        cap = self._cap
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        if w <= 0 or h <= 0:
            raise DeviceProtocolError(self.who, f"reports a frame size of {w}x{h}")
        self._sensor = (w, h)
        if self._settings is None:
            exposure = cap.get(cv2.CAP_PROP_EXPOSURE) * self.exposure_unit_us
            self._settings = CameraSettings(exposure_us=max(0.0, float(exposure)))

    def _apply_device(self, s: CameraSettings) -> CameraSettings:
        """V4L2: exposure and gain on the device, ROI and mono8 in software (worker thread)."""
        cap, cur = self._cap, self._settings
        assert cap is not None and cur is not None and self._sensor is not None
        if s.pixel_format not in ("rgb8", "mono8"):
            raise SettingRefused(self.who, "pixel_format", s.pixel_format, cur.pixel_format)
        if s.roi is not None and not s.roi.fits(*self._sensor):
            raise SettingRefused(self.who, "roi", s.roi, cur.roi)
        if s.gain_db != 0.0 and self.gain_unit_db is None:
            raise SettingRefused(self.who, "gain_db", s.gain_db, "unknown (no gain_unit_db)")
        cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_MANUAL_EXPOSURE)
        cap.set(cv2.CAP_PROP_EXPOSURE, round(s.exposure_us / self.exposure_unit_us))
        exposure = float(cap.get(cv2.CAP_PROP_EXPOSURE)) * self.exposure_unit_us
        gain = 0.0
        if self.gain_unit_db is not None:
            cap.set(cv2.CAP_PROP_GAIN, round(s.gain_db / self.gain_unit_db))
            gain = float(cap.get(cv2.CAP_PROP_GAIN)) * self.gain_unit_db
        return CameraSettings(exposure, gain, s.roi, s.pixel_format)

    # -------------------------------------------------------------------------------- capture

    async def capture(self, timeout_s: float | None = None) -> Frame:
        """Trigger now and return the first frame exposed after this call (see the module
        docstring). Raises :class:`DeviceTimeout` (saying what was refused meanwhile) or
        :class:`DeviceDisconnected` (the link did not come back in time)."""
        timeout = self.timeout_s if timeout_s is None else float(timeout_s)
        async with self._lock:
            self._check_link()
            trigger_s = self.clock.now_s()
            deadline = trigger_s + timeout
            refused: Counter[str] = Counter()
            newest_before_s: float | None = None
            link_error: str | None = None  # why the link is down, while it is
            silent = False  # a read waited out its timeout on an open link
            while (left := deadline - self.clock.now_s()) > 0:
                if self._cap is None:
                    try:
                        await asyncio.wait_for(self._reconnect(), left)
                        link_error = None
                    except (DeviceDisconnected, DeviceProtocolError) as exc:
                        link_error = str(exc).removeprefix(f"{self.who}: ")
                        await self.clock.sleep(min(RETRY_PAUSE_S, max(0.0, left)))
                        continue
                    except TimeoutError:
                        if not silent:  # else the camera was silent, and that is the news
                            link_error = link_error or "reopening took the rest of the timeout"
                        break
                began_s = time.monotonic()
                try:
                    got = await asyncio.wait_for(self._run(self._read), left)
                except TimeoutError:
                    silent = True
                    break
                if not got.ok or got.image is None:
                    # a read that fails at once is a closed link; one that waited out the read
                    # timeout is a silent camera. Either way the capture object is spent.
                    if got.arrival_s - began_s < self.timeout_s / 2:
                        link_error = "the stream ended (connection dropped)"
                    else:
                        silent = True
                    await self._drop_capture()
                    continue
                verdict = self._judge(got, trigger_s)
                if isinstance(verdict, Frame):
                    self._last_sequence = verdict.sequence
                    md = dict(verdict.metadata, trigger_s=trigger_s, refused=dict(refused))
                    return replace(verdict, metadata=md)
                reason, start_s = verdict
                refused[reason] += 1
                if reason == "before_trigger" and start_s is not None:
                    newest_before_s = start_s
            summary = _summary(refused, newest_before_s, trigger_s)
            if link_error is not None and self._cap is None:
                raise DeviceDisconnected(
                    self.who, f"link lost and not back within {timeout} s: {link_error}{summary}"
                )
            if refused and set(refused) == {"unstamped"}:
                raise DeviceProtocolError(
                    self.who,
                    f"no stamped frame within {timeout} s{summary}: not a camera-twin stream "
                    "(docs/protocols/camera-twin.md)",
                )
            note = " (the link is open but silent)" if silent and not refused else ""
            raise DeviceTimeout(
                self.who, f"no frame within {timeout} s of the trigger{note}{summary}"
            )

    def _read(self) -> _Read:
        cap = self._cap
        if cap is None:
            return _Read(False, None, 0.0, time.monotonic())
        ok, image = cap.read()
        pos = float(cap.get(cv2.CAP_PROP_POS_MSEC)) if ok else 0.0
        return _Read(bool(ok), image if ok else None, pos, time.monotonic())

    def _judge(self, got: _Read, trigger_s: float) -> Frame | tuple[str, float | None]:
        """The frame, or (why it is refused, its exposure start if known)."""
        assert got.image is not None and self._settings is not None
        settings = self._settings
        if self._http is not None:
            try:
                stamp = P.read_stamp(got.image)
            except P.StampError:
                return "unstamped", None
            start_s = stamp.exposure_start_s - self._sync.offset_s
            if start_s - self._sync.uncertainty_s <= trigger_s:
                return "before_trigger", start_s
            if stamp.generation != self._generation:
                return "old_settings", start_s
            bgr = P.picture(got.image, stamp)
            meta: dict[str, Any] = {
                "transport": "mjpeg-http",
                "lossy": True,
                "generation": stamp.generation,
                "clock_uncertainty_s": self._sync.uncertainty_s,
            }
            sequence = stamp.sequence
        else:
            # the buffer timestamp, taken as the frame's end: the exposure began no later than
            # one exposure and one frame period before it
            period = 1.0 / max(1.0, float(self._cap.get(cv2.CAP_PROP_FPS) or 30.0))
            mono_now = got.arrival_s if got.pos_msec <= 0 else got.pos_msec / 1000.0
            on_ours = mono_now + (self.clock.now_s() - time.monotonic())
            start_s = on_ours - settings.exposure_us * 1e-6 - period
            if start_s <= trigger_s:
                return "before_trigger", start_s
            bgr = got.image
            if settings.roi is not None:
                r = settings.roi
                bgr = bgr[r.y_px : r.y_px + r.height_px, r.x_px : r.x_px + r.width_px]
            meta = {"transport": "v4l2", "lossy": False, "timestamp": "buffer, end of frame"}
            self._last_sequence += 1
            sequence = self._last_sequence
        want = (
            (settings.roi.width_px, settings.roi.height_px)
            if settings.roi is not None
            else self.sensor_size_px
        )
        if (bgr.shape[1], bgr.shape[0]) != want:
            return "wrong_size", start_s
        if settings.pixel_format == "mono8":
            image = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr
        else:
            image = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        if self.refuse_uniform:
            lo, hi = int(image.min()), int(image.max())
            if lo == hi:
                return ("black" if hi == 0 else "saturated" if lo == 255 else "uniform"), start_s
        meta.update(source=str(self.source), arrival_s=got.arrival_s, reconnects=self.reconnects)
        return Frame(np.ascontiguousarray(image), start_s, settings, sequence, meta)


def _summary(refused: Counter[str], newest_before_s: float | None, trigger_s: float) -> str:
    if not refused:
        return ""
    parts = []
    for reason, n in refused.most_common():
        text = f"{n} {_WHY.get(reason, reason)}"
        if reason == "before_trigger" and newest_before_s is not None:
            text += f" (newest {trigger_s - newest_before_s:.3f} s before)"
        parts.append(text)
    return "; refused " + ", ".join(parts)


def _check_read_back(
    who: str, asked: CameraSettings, got: CameraSettings, tol: tuple[float, float]
) -> None:
    exposure_tol, gain_tol = tol
    if not (
        math.isfinite(got.exposure_us) and abs(got.exposure_us - asked.exposure_us) <= exposure_tol
    ):
        raise SettingRefused(who, "exposure_us", asked.exposure_us, got.exposure_us)
    if not (math.isfinite(got.gain_db) and abs(got.gain_db - asked.gain_db) <= gain_tol):
        raise SettingRefused(who, "gain_db", asked.gain_db, got.gain_db)
    if got.roi != asked.roi:
        raise SettingRefused(who, "roi", asked.roi, got.roi)
    if got.pixel_format != asked.pixel_format:
        raise SettingRefused(who, "pixel_format", asked.pixel_format, got.pixel_format)
