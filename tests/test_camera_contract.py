"""One contract for the camera protocol, over the in-process twin (SimCamera: exact, lossless)
and over the transport (OpenCvCamera reading the same twin as MJPEG over HTTP on 127.0.0.1):
frame shape and dtype, settings read back, an error on a bad value, timestamps after the
trigger."""

from __future__ import annotations

from collections.abc import AsyncIterator

import numpy as np
import pytest

from cell.clock import MonotonicClock
from cell.hal import Camera, CameraSettings, Roi, SettingRefused
from drivers.opencv_camera import OpenCvCamera
from sim.camera.mesh_scene import Intrinsics, plate_defect, plate_part
from sim.camera.stream import CameraStreamServer
from sim.camera.stream_sources import fixed_pose, uniform_light
from sim.camera.twin import SimCamera

W, H = 96, 64


def sim_camera() -> SimCamera:
    part = plate_part("dielectric", defects=(plate_defect("crater", 1.0, 1.0, 1.0),))
    intr = Intrinsics(W, H, W / 16.0 * 300.0, W / 2, H / 2)
    return SimCamera(
        part,
        intr,
        fixed_pose(),
        uniform_light(),
        clock=MonotonicClock(),
        engine="numpy",
        quality="draft",
        name="sim-camera",
    )


@pytest.fixture(params=["in-process", "mjpeg-http"])
async def camera(request: pytest.FixtureRequest) -> AsyncIterator[Camera]:
    if request.param == "in-process":
        cam = sim_camera()
        async with cam:
            yield cam
        return
    server = CameraStreamServer(sim_camera(), control_port=None, fps=20.0)
    await server.start()
    try:
        async with OpenCvCamera(server.url, timeout_s=3.0) as driver:
            yield driver
    finally:
        await server.close()


async def test_is_a_camera_with_the_sensor_size(camera: Camera) -> None:
    assert isinstance(camera, Camera)
    assert camera.sensor_size_px == (W, H)


async def test_settings_are_read_back(camera: Camera) -> None:
    asked = CameraSettings(exposure_us=2000.4, gain_db=3.0, roi=Roi(8, 4, 64, 48))
    got = await camera.configure(asked)
    assert got.exposure_us == pytest.approx(2000.0, abs=0.5)
    assert got.gain_db == pytest.approx(3.0) and got.roi == asked.roi
    mono = await camera.configure(CameraSettings(exposure_us=5000.0, pixel_format="mono8"))
    assert mono.pixel_format == "mono8" and mono.roi is None


@pytest.mark.parametrize(
    ("bad", "setting"),
    [
        (CameraSettings(exposure_us=0.0), "exposure_us"),
        (CameraSettings(exposure_us=1000.0, gain_db=-3.0), "gain_db"),
        (CameraSettings(exposure_us=1000.0, roi=Roi(50, 0, 64, 10)), "roi"),
    ],
)
async def test_a_bad_value_is_refused_by_name(camera: Camera, bad, setting) -> None:
    before = await camera.configure(CameraSettings(exposure_us=3000.0))
    with pytest.raises(SettingRefused) as err:
        await camera.configure(bad)
    assert err.value.setting == setting and setting in str(err.value)
    assert err.value.read_back == getattr(before, setting)


async def test_frames_have_shape_dtype_and_settings(camera: Camera) -> None:
    settings = await camera.configure(CameraSettings(exposure_us=10_000.0))
    frame = await camera.capture(timeout_s=5.0)
    assert frame.image.shape == (H, W, 3) and frame.image.dtype == np.uint8
    assert frame.settings == settings
    assert frame.image.max() > 0  # the part is lit
    await camera.configure(CameraSettings(exposure_us=10_000.0, roi=Roi(16, 8, 64, 32)))
    assert (await camera.capture(timeout_s=5.0)).image.shape == (32, 64, 3)
    await camera.configure(CameraSettings(exposure_us=10_000.0, pixel_format="mono8"))
    mono = await camera.capture(timeout_s=5.0)
    assert mono.image.shape == (H, W) and mono.image.dtype == np.uint8


async def test_every_frame_is_exposed_after_its_trigger(camera: Camera) -> None:
    await camera.configure(CameraSettings(exposure_us=1000.0))
    clock = MonotonicClock()
    last = -1
    for _ in range(3):
        called = clock.now_s()
        frame = await camera.capture(timeout_s=5.0)
        assert frame.exposure_start_s > called
        assert frame.sequence > last
        last = frame.sequence
