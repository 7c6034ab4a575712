"""The OpenCV camera driver against ``cell twin camera`` as a separate process, over MJPEG/HTTP
on 127.0.0.1: settings read back, the trigger rule against the screen twin's actual display,
every fault ending in a refused frame or a clear error, and reconnecting after the twin died."""

from __future__ import annotations

import json
import time
import urllib.request
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

import numpy as np
import pytest
from twins import TwinProcess, twin_factory_fixture  # noqa: F401  (the fixture)

from cell.hal import (
    CameraSettings,
    DeviceDisconnected,
    DeviceTimeout,
    PatternSpec,
    Roi,
    SettingRefused,
)
from drivers.opencv_camera import OpenCvCamera
from drivers.screen_serial import SerialPatternScreen
from sim.control import request

CAMERA_ARGS = ("--engine", "numpy", "--width", "128", "--height", "96", "--fps", "15")
CAMERA_ARGS += ("--material", "dielectric")  # no mirror highlight filling the frame


@asynccontextmanager
async def driver(twin: TwinProcess, timeout_s: float = 1.0) -> AsyncIterator[OpenCvCamera]:
    cam = OpenCvCamera(str(twin.info["url"]), timeout_s=timeout_s)
    await cam.connect()
    try:
        yield cam
    finally:
        await cam.close()


def twin_settings(twin: TwinProcess) -> dict:
    with urllib.request.urlopen(str(twin.info["settings"]), timeout=5) as resp:
        return dict(json.loads(resp.read()))


async def test_first_line_and_settings_read_back(twin_factory: Callable[..., TwinProcess]):
    twin = twin_factory("camera", "--port", "0", *CAMERA_ARGS)
    assert twin.info["twin"] == "camera" and twin.info["url"].startswith("http://127.0.0.1:")
    assert twin.info["control"].startswith("127.0.0.1:")
    async with driver(twin) as cam:
        assert cam.sensor_size_px == (128, 96)
        asked = CameraSettings(exposure_us=4321.2, gain_db=1.5, roi=Roi(16, 8, 96, 64))
        got = await cam.configure(asked)
        assert (got.exposure_us, got.gain_db, got.roi) == (4321.0, 1.5, asked.roi)
        assert twin_settings(twin)["settings"]["exposure_us"] == 4321.0  # the twin has it
        frame = await cam.capture()
        assert frame.image.shape == (64, 96, 3) and frame.settings == got
        for bad, setting in [
            (CameraSettings(exposure_us=0.0), "exposure_us"),
            (CameraSettings(exposure_us=1000.0, pixel_format="mono12"), "pixel_format"),
            (CameraSettings(exposure_us=1000.0, roi=Roi(0, 0, 32, 32)), "roi"),
        ]:
            with pytest.raises(SettingRefused) as err:
                await cam.configure(bad)
            assert err.value.setting == setting
            assert str(err.value).startswith(f"camera {twin.info['url']}: setting {setting!r}")
            assert err.value.read_back == getattr(got, setting)


async def test_every_frame_shows_the_screen_as_it_was_after_the_trigger(
    twin_factory: Callable[..., TwinProcess],
):
    screen_twin = twin_factory(
        "screen", "--port", "0", "--no-pty", "--width", "160", "--height", "90"
    )
    camera_twin = twin_factory(
        "camera", "--port", "0", *CAMERA_ARGS, "--screen-control", str(screen_twin.control)
    )
    screen = SerialPatternScreen(str(screen_twin.info["url"]), timeout_s=1.0)
    async with screen, driver(camera_twin, timeout_s=3.0) as cam:
        await screen.show_pattern(PatternSpec("reference", 16, 1))
        await cam.configure(CameraSettings(exposure_us=5000.0, pixel_format="mono8"))
        means = {}
        for brightness in (100.0, 10.0, 100.0, 10.0, 100.0):
            await screen.set_brightness(brightness)
            called = time.monotonic()
            frame = await cam.capture()  # at once: frames of the old brightness are in flight
            assert frame.exposure_start_s > called
            means.setdefault(brightness, []).append(float(frame.image.mean()))
    assert max(means[10.0]) < 0.5 * min(means[100.0]), means


async def test_each_fault_ends_in_a_refused_frame_or_a_clear_error(
    twin_factory: Callable[..., TwinProcess],
):
    twin = twin_factory("camera", "--port", "0", *CAMERA_ARGS)
    control = str(twin.control)
    url = str(twin.info["url"])

    async def fault(name: str, **args: float) -> None:
        assert (await request(control, "clear_faults"))["ok"]
        assert (await request(control, "fault", name=name, **args))["ok"]

    async with driver(twin) as cam:
        good = await cam.capture()
        await fault("stale")
        with pytest.raises(DeviceTimeout, match=r"refused \d+ exposed before the trigger"):
            await cam.capture()
        await fault("no_frames")
        with pytest.raises(DeviceTimeout) as err:
            await cam.capture()
        assert str(err.value).startswith(f"camera {url}: no frame within 1.0 s")
        for name, why in [("black", "every pixel 0"), ("saturated", "every pixel full scale")]:
            await fault(name)
            with pytest.raises(DeviceTimeout, match=why):
                await cam.capture()
        await fault("late", late_s=0.4)  # a lagging stream: the fresh frame comes, late
        called = time.monotonic()
        late = await cam.capture()
        assert late.exposure_start_s > called and late.sequence > good.sequence
        await fault("late", late_s=3.0)  # later than the timeout: an error, not an old frame
        with pytest.raises(DeviceTimeout):
            await cam.capture()
        await fault("disconnect")  # a dropped connection is reopened within the capture
        called = time.monotonic()
        back = await cam.capture()
        assert back.exposure_start_s > called and cam.reconnects >= 1
        await fault("disconnect", down_s=2.5)  # gone for longer than the timeout
        with pytest.raises(DeviceDisconnected, match=r"link lost and not back within 1\.0 s"):
            await cam.capture()
        await request(control, "clear_faults")
        time.sleep(2.0)  # noqa: ASYNC251  (wall time for the twin to listen again)
        called = time.monotonic()
        assert (await cam.capture(timeout_s=3.0)).exposure_start_s > called


async def test_reconnects_to_a_restarted_twin_and_reapplies_settings(
    twin_factory: Callable[..., TwinProcess],
):
    twin = twin_factory("camera", "--port", "0", *CAMERA_ARGS)
    port = str(twin.info["url"]).rsplit(":", 1)[1].split("/")[0]
    async with driver(twin, timeout_s=2.0) as cam:
        wanted = await cam.configure(CameraSettings(exposure_us=7000.0, gain_db=2.0))
        before = await cam.capture()
        twin.kill()  # the camera loses power
        with pytest.raises(DeviceDisconnected):
            await cam.capture(timeout_s=0.5)
        reborn = twin_factory("camera", "--port", port, *CAMERA_ARGS)
        assert reborn.info["url"] == twin.info["url"]
        called = time.monotonic()
        frame = await cam.capture(timeout_s=10.0)
        assert frame.exposure_start_s > called and frame.settings == wanted
        assert twin_settings(reborn)["settings"]["exposure_us"] == 7000.0  # re-applied
        assert frame.sequence < before.sequence + 1000  # a new twin counts afresh
        assert np.asarray(frame.image).shape == (96, 128, 3)
