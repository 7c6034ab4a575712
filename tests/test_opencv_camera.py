"""OpenCvCamera at unit level: the frame stamp through JPEG, V4L2 read-back and refusal and the
drain rule against a scripted Fake capture, and error messages and refusals against a local
stream server (in-process, loopback)."""

from __future__ import annotations

import re
import socket
import time

import cv2
import numpy as np
import pytest

from cell.clock import MonotonicClock
from cell.hal import (
    CameraSettings,
    DeviceDisconnected,
    DeviceTimeout,
    Roi,
    SettingRefused,
)
from cell.protocols import camera_stream as P
from drivers.opencv_camera import OpenCvCamera
from sim.camera.mesh_scene import Intrinsics, plate_part
from sim.camera.stream import CameraStreamServer
from sim.camera.stream_sources import fixed_pose, uniform_light
from sim.camera.twin import SimCamera

# ------------------------------------------------------------------------------ the stamp


@pytest.mark.parametrize("quality", [30, 75, 95])
@pytest.mark.parametrize(("w", "h"), [(64, 48), (161, 121), (640, 480)])
def test_stamp_survives_jpeg_on_a_noisy_picture(quality, w, h):
    rng = np.random.default_rng(w * h)
    image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    stamp = P.FrameStamp(2**31 + 5, 123_456_789_012_345, 10_000, 7, w, h, "rgb8")
    frame = P.stamp_image(image, stamp)
    assert frame.shape == (P.frame_height(w, h), w, 3)
    ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    assert P.read_stamp(decoded) == stamp
    assert P.picture(decoded, stamp).shape == (h, w, 3)


def test_a_damaged_or_missing_stamp_is_refused():
    stamp = P.FrameStamp(1, 2, 3, 4, 96, 64, "mono8")
    frame = P.stamp_image(np.zeros((64, 96), np.uint8), stamp)
    assert P.read_stamp(frame) == stamp
    frame[-P.strip_height(96) + 2, 2:6] = 255  # one digit changed
    with pytest.raises(P.StampError, match="CRC"):
        P.read_stamp(frame)
    with pytest.raises(P.StampError):
        P.read_stamp(np.full((120, 160, 3), 128, np.uint8))
    with pytest.raises(ValueError, match="at least"):
        P.strip_height(32)


# ------------------------------------------------------------------ V4L2 over a Fake capture


class FakeV4l2:
    """A scripted V4L2 capture: clamps exposure to its range in 100 us steps, has no gain
    control (reads 0 whatever is set), and serves frames with kernel buffer timestamps."""

    def __init__(self, source, api, params, frames=()):
        self.source, self.api, self.params = source, api, params
        self.props = {cv2.CAP_PROP_FRAME_WIDTH: 80.0, cv2.CAP_PROP_FRAME_HEIGHT: 60.0}
        self.props |= {cv2.CAP_PROP_EXPOSURE: 100.0, cv2.CAP_PROP_FPS: 30.0}
        self.frames = list(frames)  # (timestamp_s on time.monotonic, image)
        self.pos_msec = 0.0
        self.released = False

    def isOpened(self):
        return True

    def release(self):
        self.released = True

    def set(self, prop, value):
        if prop == cv2.CAP_PROP_EXPOSURE:
            value = min(max(value, 1.0), 500.0)
        elif prop == cv2.CAP_PROP_GAIN:
            return False
        self.props[prop] = float(value)
        return True

    def get(self, prop):
        if prop == cv2.CAP_PROP_POS_MSEC:
            return self.pos_msec
        return self.props.get(prop, 0.0)

    def read(self):
        if not self.frames:  # a silent device: the read waits out its timeout
            time.sleep(self.params[self.params.index(cv2.CAP_PROP_READ_TIMEOUT_MSEC) + 1] / 1000)
            return False, None
        ts, image = self.frames.pop(0)
        self.pos_msec = ts * 1000.0
        return True, image


def v4l2_camera(frames=(), **kw) -> tuple[OpenCvCamera, list[FakeV4l2]]:
    made: list[FakeV4l2] = []

    def factory(source, api, params):
        made.append(FakeV4l2(source, api, params, frames))
        return made[-1]

    return OpenCvCamera("/dev/video7", capture_factory=factory, **kw), made


async def test_v4l2_opens_with_timeouts_and_reads_the_sensor_size():
    cam, made = v4l2_camera()
    async with cam:
        assert cam.sensor_size_px == (80, 60)
        assert made[0].api == cv2.CAP_V4L2
        assert cv2.CAP_PROP_OPEN_TIMEOUT_MSEC in made[0].params
        got = await cam.configure(CameraSettings(exposure_us=2_030.0, roi=Roi(10, 5, 40, 30)))
        assert got.exposure_us == 2000.0 and got.roi == Roi(10, 5, 40, 30)  # one step rounding
        assert made[0].props[cv2.CAP_PROP_AUTO_EXPOSURE] == 1  # manual exposure
    assert made[0].released


@pytest.mark.parametrize(
    ("settings", "setting", "read_back"),
    [
        (CameraSettings(exposure_us=90_000.0), "exposure_us", 50_000.0),  # clamped by the device
        (CameraSettings(exposure_us=1000.0, gain_db=6.0), "gain_db", "unknown (no gain_unit_db)"),
        (CameraSettings(exposure_us=1000.0, pixel_format="rgb12"), "pixel_format", "rgb8"),
        (CameraSettings(exposure_us=1000.0, roi=Roi(60, 0, 40, 10)), "roi", None),
    ],
)
async def test_v4l2_read_back_refusal_names_device_setting_and_values(settings, setting, read_back):
    cam, _ = v4l2_camera()
    async with cam:
        with pytest.raises(SettingRefused) as err:
            await cam.configure(settings)
    e = err.value
    assert e.setting == setting and e.read_back == read_back
    assert e.requested == getattr(settings, setting)
    assert str(e).startswith("camera /dev/video7: setting") and setting in str(e)


async def test_v4l2_gain_with_a_known_unit_is_read_back():
    cam, made = v4l2_camera(gain_unit_db=0.5)
    made_props = None
    async with cam:
        made[0].set = lambda prop, value: made[0].props.__setitem__(prop, float(value)) or True
        got = await cam.configure(CameraSettings(exposure_us=1000.0, gain_db=6.0))
        made_props = made[0].props
    assert got.gain_db == 6.0 and made_props[cv2.CAP_PROP_GAIN] == 12.0


async def test_v4l2_drains_buffered_frames_and_crops_in_software():
    now = time.monotonic()
    old = np.full((60, 80, 3), 50, np.uint8)
    new = np.zeros((60, 80, 3), np.uint8)
    new[:, :, 2] = np.arange(80, dtype=np.uint8)[None, :]  # a red ramp, BGR order
    # four frames buffered before the trigger, then fresh ones well after it
    frames = [(now - 0.2 + 0.03 * i, old) for i in range(4)]
    frames += [(now + 5.0, np.zeros_like(new)), (now + 5.1, new)]
    cam, _ = v4l2_camera(frames, clock=MonotonicClock())
    async with cam:
        await cam.configure(CameraSettings(exposure_us=1000.0, roi=Roi(10, 0, 40, 30)))
        frame = await cam.capture(timeout_s=2.0)
    assert frame.image.shape == (30, 40, 3)
    np.testing.assert_array_equal(frame.image[0, :, 0], np.arange(10, 50))  # RGB order
    assert frame.metadata["refused"] == {"before_trigger": 4, "black": 1}
    assert frame.exposure_start_s > now


async def test_v4l2_only_old_frames_end_in_a_clear_timeout():
    now = time.monotonic()
    frames = [(now - 1.0 + 0.01 * i, np.full((60, 80, 3), 9, np.uint8)) for i in range(3)]
    cam, _ = v4l2_camera(frames, timeout_s=0.5)
    async with cam:
        with pytest.raises(DeviceTimeout) as err:
            await cam.capture()
    text = str(err.value)
    assert text.startswith("camera /dev/video7: no frame within 0.5 s of the trigger")
    assert re.search(r"refused \d+ exposed before the trigger \(newest 1\.\d{3} s before\)", text)


# ------------------------------------------------------------------- a local stream server


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def test_no_camera_at_the_address_names_it():
    url = f"http://127.0.0.1:{free_port()}/stream"
    cam = OpenCvCamera(url, timeout_s=0.5)
    with pytest.raises(DeviceDisconnected) as err:
        await cam.connect()
    assert str(err.value).startswith(f"camera {url}: cannot reach")
    await cam.close()


def small_twin() -> SimCamera:
    intr = Intrinsics(64, 48, 64 / 16.0 * 300.0, 32, 24)
    return SimCamera(
        plate_part("metal"),
        intr,
        fixed_pose(),
        uniform_light(),
        clock=MonotonicClock(),
        engine="numpy",
        quality="draft",
    )


async def test_stream_faults_end_in_refusals_or_clear_errors():
    server = CameraStreamServer(small_twin(), control_port=None, fps=25.0)
    await server.start()
    try:
        async with OpenCvCamera(server.url, timeout_s=1.0) as cam:
            first = await cam.capture()
            assert first.metadata["transport"] == "mjpeg-http"
            with pytest.raises(SettingRefused) as err:  # the transport's own limit
                await cam.configure(CameraSettings(exposure_us=1000.0, pixel_format="mono12"))
            assert err.value.read_back == "rgb8"
            await server.fault("stale")
            with pytest.raises(DeviceTimeout, match="exposed before the trigger"):
                await cam.capture()
            await server.clear_faults()
            await server.fault("saturated")
            with pytest.raises(DeviceTimeout, match=r"saturated \(every pixel full scale\)"):
                await cam.capture()
            await server.clear_faults()
            await server.fault("disconnect")
            again = await cam.capture()  # reopened within the same capture
            assert again.sequence > first.sequence and cam.reconnects == 1
    finally:
        await server.close()


async def test_frames_of_old_settings_are_never_returned():
    server = CameraStreamServer(small_twin(), control_port=None, fps=25.0)
    await server.start()
    try:
        async with OpenCvCamera(server.url, timeout_s=2.0) as cam:
            for exposure in (2000.0, 20_000.0, 2000.0):
                trigger = time.monotonic()
                await cam.configure(CameraSettings(exposure_us=exposure))
                frame = await cam.capture()
                assert frame.settings.exposure_us == exposure
                assert frame.metadata["generation"] == server.generation
                assert frame.exposure_start_s > trigger
    finally:
        await server.close()
