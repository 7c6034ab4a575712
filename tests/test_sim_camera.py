"""SimCamera: settings read back and refused, triggered capture timing, pose and pattern sources
in the image, seeded noise, faults and the control port. Small images, numpy engine (the GL
renderer is tested against it in test_mesh_renderer.py; one test here runs the twin on GL)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell import patterns
from cell.clock import ManualClock, MonotonicClock
from cell.hal import (
    Camera,
    CameraSettings,
    DeviceDisconnected,
    DeviceTimeout,
    Roi,
    SettingRefused,
)
from sim.camera.mesh_scene import Intrinsics, look_at, plate_defect, plate_part
from sim.camera.twin import ProjectorView, SimCamera, tcp_in_part_mm, view_from_framebuffer
from sim.control import ControlServer, request

SIZE = 40
INTR = Intrinsics(SIZE, SIZE, SIZE / 16.0 * 300.0, SIZE / 2, SIZE / 2)


class Sources:
    """A robot and a screen as the camera sees them: the pose and the view can be changed."""

    def __init__(self) -> None:
        self.pose = look_at((0.0, 0.0, 300.0), (0.0, 0.0, 0.0))
        rgb = patterns.rgb_grid("interlaced-xy", 30, 32, 32).astype(np.float32)
        self.patterned = ProjectorView(np.repeat(np.repeat(rgb, 4, 0), 4, 1), 1.0, 7)
        self.view = ProjectorView(np.ones((64, 64, 3), np.float32), 1.0, 1)
        self.pose_reads = 0

    async def pose_source(self) -> np.ndarray:
        self.pose_reads += 1
        return self.pose

    async def pattern_source(self) -> ProjectorView:
        return self.view


def make_camera(src: Sources, **kw) -> SimCamera:
    part = plate_part("dielectric", defects=(plate_defect("crater", 2.0, 2.0, 1.0),))
    kw.setdefault("engine", "numpy")
    kw.setdefault("quality", "draft")
    kw.setdefault("clock", ManualClock(100.0))
    # a fixed projector 30 deg off the normal on +x, throw so its image spans ~25 mm
    a = math.radians(30)
    kw.setdefault(
        "projector_pose",
        look_at((300 * math.sin(a), 0.0, 300 * math.cos(a)), (0.0, 0.0, 0.0)),
    )
    kw.setdefault("projector_throw", 12.0)
    return SimCamera(part, INTR, src.pose_source, src.pattern_source, **kw)


@pytest.fixture
async def cam():
    src = Sources()
    camera = make_camera(src, seed=3)
    await camera.connect()
    camera.src = src  # type: ignore[attr-defined]
    yield camera
    await camera.close()


async def test_is_a_camera_and_reads_back_settings(cam):
    assert isinstance(cam, Camera)
    got = await cam.configure(
        CameraSettings(
            exposure_us=1234.4, gain_db=3.04, roi=Roi(4, 6, 20, 10), pixel_format="mono12"
        )
    )
    assert got == CameraSettings(1234.0, 3.0, Roi(4, 6, 20, 10), "mono12")
    assert cam.settings == got


@pytest.mark.parametrize(
    ("settings", "name"),
    [
        (CameraSettings(exposure_us=0.0), "exposure_us"),
        (CameraSettings(exposure_us=5e6), "exposure_us"),
        (CameraSettings(exposure_us=float("nan")), "exposure_us"),
        (CameraSettings(exposure_us=1000.0, gain_db=-1.0), "gain_db"),
        (CameraSettings(exposure_us=1000.0, gain_db=40.0), "gain_db"),
        (CameraSettings(exposure_us=1000.0, roi=Roi(30, 0, 20, 10)), "roi"),
        (CameraSettings(exposure_us=1000.0, roi=Roi(0, 0, 0, 10)), "roi"),
        (CameraSettings(exposure_us=1000.0, pixel_format="bayer8"), "pixel_format"),  # type: ignore[arg-type]
    ],
)
async def test_refused_settings_name_device_setting_and_read_back(cam, settings, name):
    before = await cam.configure(CameraSettings(exposure_us=2000.0))
    with pytest.raises(SettingRefused) as err:
        await cam.configure(settings)
    assert err.value.setting == name
    assert err.value.device == cam.name and cam.name in str(err.value) and name in str(err.value)
    assert err.value.read_back == getattr(before, name)
    assert cam.settings == before  # nothing half-applied


async def test_capture_exposure_starts_after_the_trigger_and_after_the_call():
    src = Sources()
    async with make_camera(src, clock=MonotonicClock()) as camera:
        for _ in range(2):
            called = MonotonicClock().now_s()
            frame = await camera.capture()
            assert frame.exposure_start_s > called
            assert frame.metadata["trigger_s"] >= called
    clock = ManualClock(50.0)
    async with make_camera(src, clock=clock) as camera:
        await camera.configure(CameraSettings(exposure_us=8000.0))
        frame = await camera.capture()
        assert frame.exposure_start_s > 50.0
        assert clock.now_s() >= frame.exposure_start_s + 8000e-6 - 1e-9  # exposure on the clock
        again = await camera.capture()
        assert again.exposure_start_s > frame.exposure_start_s and again.sequence > frame.sequence


async def test_frame_shape_dtype_and_metadata(cam):
    frame = await cam.capture()
    assert frame.image.shape == (SIZE, SIZE, 3) and frame.image.dtype == np.uint8
    md = frame.metadata
    assert md["display_sequence"] == 1 and len(md["scene_hash"]) == 16
    np.testing.assert_allclose(md["camera_pose_part_mm"], cam.src.pose)
    await cam.configure(CameraSettings(exposure_us=10_000.0, pixel_format="mono12"))
    mono = await cam.capture()
    assert mono.image.shape == (SIZE, SIZE) and mono.image.dtype == np.uint16
    assert mono.image.max() <= 4095


async def test_roi_is_the_same_pixels_as_the_full_frame():
    src = Sources()
    async with make_camera(src, ideal=True) as camera:
        full = (await camera.capture()).image
        await camera.configure(CameraSettings(exposure_us=10_000.0, roi=Roi(5, 8, 16, 12)))
        part = (await camera.capture()).image
    assert part.shape == (12, 16, 3)
    np.testing.assert_array_equal(part, full[8:20, 5:21])


async def test_pose_source_moves_the_image(cam):
    cam.ideal = True
    a = await cam.capture()
    cam.src.pose = look_at((1.5, 0.0, 300.0), (1.5, 0.0, 0.0))  # the robot stands 1.5 mm off
    b = await cam.capture()
    assert not np.array_equal(a.image, b.image)
    assert b.metadata["camera_pose_part_mm"][0][3] == pytest.approx(1.5)
    assert cam.src.pose_reads == 2  # read once per capture, after the trigger


async def test_pattern_source_changes_the_image(cam):
    cam.ideal = True
    a = await cam.capture()
    cam.src.view = cam.src.patterned
    b = await cam.capture()
    assert not np.array_equal(a.image, b.image)
    assert b.metadata["display_sequence"] == 7
    cam.src.view = ProjectorView(cam.src.view.image, 0.25, 8)  # brightness dims it
    c = await cam.capture()
    assert c.image.astype(int).sum() < 0.5 * b.image.astype(int).sum()


async def test_noise_is_seeded_and_reproducible():
    frames = {}
    for seed in (7, 7, 8):
        src = Sources()
        async with make_camera(src, seed=seed) as camera:
            frames.setdefault(seed, []).append([(await camera.capture()).image for _ in range(2)])
    (a1, a2), (b1, b2) = frames[7]
    np.testing.assert_array_equal(a1, b1)
    np.testing.assert_array_equal(a2, b2)
    assert not np.array_equal(a1, a2)  # noise differs frame to frame
    assert not np.array_equal(frames[8][0][0], a1)


async def test_ideal_mode_repeats_exactly_and_has_no_nan():
    src = Sources()
    src.pose = look_at((-299.9, 0.0, 2.0), (0.0, 0.0, 0.0))  # grazing, nearly edge-on
    async with make_camera(src, ideal=True) as camera:
        a = await camera.capture()  # the sensor raises on NaN/Inf: none reached it
        b = await camera.capture()
    np.testing.assert_array_equal(a.image, b.image)


async def test_placement_jitter_is_seeded_and_moves_the_part():
    src = Sources()
    placements = []
    for _ in range(2):
        async with make_camera(src, ideal=True, placement_jitter_mm=0.3, seed=5) as camera:
            nominal = (await camera.capture()).image
            placements.append(camera.new_placement())
            moved = (await camera.capture()).image
            assert not np.array_equal(nominal, moved)
    np.testing.assert_array_equal(placements[0], placements[1])
    assert 0 < np.hypot(*placements[0][:2, 3]) < 2.0


async def test_exposure_and_gain_scale_the_signal(cam):
    cam.ideal = True
    await cam.configure(CameraSettings(exposure_us=2000.0))
    low = (await cam.capture()).image.astype(float).mean()
    await cam.configure(CameraSettings(exposure_us=4000.0))
    high = (await cam.capture()).image.astype(float).mean()
    await cam.configure(CameraSettings(exposure_us=2000.0, gain_db=6.0))
    gained = (await cam.capture()).image.astype(float).mean()
    assert high == pytest.approx(2 * low, rel=0.05)
    assert gained == pytest.approx(2 * low, rel=0.05)


async def test_faults_black_saturated_stale_no_frames_disconnect(cam):
    cam.inject("black")
    assert (await cam.capture()).image.max() == 0
    cam.clear_faults()
    cam.inject("saturated")
    assert (await cam.capture()).image.min() == 255
    cam.clear_faults()
    good = await cam.capture()
    cam.inject("stale")
    trigger = cam.clock.now_s()
    stale = await cam.capture()
    assert stale.exposure_start_s < trigger and stale.sequence == good.sequence
    cam.clear_faults()
    cam.inject("no_frames")
    with pytest.raises(DeviceTimeout, match=cam.name):
        await cam.capture(timeout_s=0.5)
    cam.clear_faults()
    cam.inject("disconnect")
    with pytest.raises(DeviceDisconnected):
        await cam.capture()
    await cam.connect()  # a reconnect brings it back
    assert (await cam.capture()).sequence > good.sequence
    with pytest.raises(ValueError, match="unknown camera fault"):
        cam.inject("melted")


async def test_control_port_injects_faults_and_places_defects(cam):
    server = ControlServer(cam.handlers())
    await server.start()
    try:
        addr = server.address
        assert addr.startswith("127.0.0.1:")
        answer = await request(addr, "fault", name="late", late_s=2.0)
        assert answer["ok"] and answer["faults"] == {"late": 2.0}
        t0 = cam.clock.now_s()
        await cam.capture()
        assert cam.clock.now_s() - t0 >= 2.0
        assert (await request(addr, "clear_faults"))["ok"]
        defect = {"kind": "colour", "centre_mm": [-2.0, -2.0, 0.0], "face": 1, "size_mm": 1.0}
        answer = await request(addr, "defects", defects=[defect], new_placement=True)
        assert answer["ok"] and answer["defects"] == 1
        assert cam.part.defects[0].kind == "colour"
        status = await request(addr, "status")
        assert status["ok"] and status["defects"] == 1 and status["connected"]
        bad = await request(addr, "fault", name="melted")
        assert not bad["ok"] and "unknown camera fault" in bad["error"]
    finally:
        await server.close()


def test_view_from_framebuffer_is_linear_and_scaled():
    fb = np.full((4, 6, 3), 255, np.uint8)
    fb[0, 0] = (0, 51, 102)
    view = view_from_framebuffer(fb, 50.0, sequence=3)
    assert view.image.shape == (4, 6, 3) and view.brightness == 0.5 and view.sequence == 3
    np.testing.assert_allclose(view.image[0, 0], (0.0, 0.2, 0.4), atol=1e-6)
    grey = view_from_framebuffer(np.zeros((2, 2), np.uint8), 100.0)
    assert grey.image.shape == (2, 2, 3)


async def test_gl_engine_twin_matches_the_numpy_twin():
    src = Sources()
    src.view = src.patterned
    images = []
    for engine in ("gl", "numpy"):
        async with make_camera(src, engine=engine, ideal=True, quality="standard") as camera:
            images.append((await camera.capture()).image.astype(int))
    diff = np.abs(images[0] - images[1])
    assert diff.max() <= 2 and (diff > 0).mean() < 0.02


def test_tcp_pose_in_the_part_frame():
    # TCP 0.3 m above a part at (0, -0.45, 0.06) m, looking straight down (180 deg about x)
    pose = tcp_in_part_mm((0.0, -0.45, 0.36, math.pi, 0.0, 0.0), (0.0, -0.45, 0.06))
    np.testing.assert_allclose(pose[:3, 3], (0.0, 0.0, 300.0), atol=1e-9)
    np.testing.assert_allclose(pose[:3, 2], (0.0, 0.0, -1.0), atol=1e-9)  # optical axis down
    yawed = tcp_in_part_mm((0.1, -0.45, 0.36, math.pi, 0.0, 0.0), (0.0, -0.45, 0.06), math.pi / 2)
    np.testing.assert_allclose(yawed[:3, 3], (0.0, -100.0, 300.0), atol=1e-9)


async def test_screen_firmware_framebuffer_drives_the_image():
    """The pattern source wired as the composition root does: the screen twin's framebuffer."""
    from cell.hal import PatternSpec
    from cell.protocols.pattern_screen import format_pattern
    from sim.screen.firmware import ScreenFirmware

    screen = ScreenFirmware(128, 128, clock=ManualClock())

    async def from_screen() -> ProjectorView:
        state = screen.display
        return view_from_framebuffer(screen.framebuffer, state.brightness_pct, state.sequence)

    src = Sources()
    camera = make_camera(src, ideal=True)
    camera._pattern_source = from_screen
    async with camera:
        line = format_pattern(PatternSpec("interlaced-xy", 8, 30, True)) + "\n"
        assert screen.feed(line.encode()).startswith(b"OK")
        lit = await camera.capture()
        assert screen.feed(b"BLANK\n").startswith(b"OK")
        dark = await camera.capture()
    assert lit.image.max() > 10 and dark.image.max() == 0
    assert dark.metadata["display_sequence"] > lit.metadata["display_sequence"]
