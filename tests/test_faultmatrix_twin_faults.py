"""The twins' faults the fault matrix added (sim/screen: a lost answer line, a pattern shown
other than the one asked for), on the firmware's byte stream with a manual clock."""

from __future__ import annotations

import pytest

from cell.clock import ManualClock
from cell.hal import PatternSpec
from cell.protocols import pattern_screen as P
from sim.screen.firmware import ScreenFirmware

W, H = 64, 48


@pytest.fixture
def fw() -> ScreenFirmware:
    return ScreenFirmware(W, H, ManualClock(start_s=100.0), payload_timeout_s=2.0)


def test_drop_answers_runs_the_command_but_loses_exactly_n_answers(fw: ScreenFirmware) -> None:
    fw.drop_answers(2)
    assert fw.faults["drop"] == 2
    assert fw.feed(b"BRIG 30\n") == b""  # taken, answer lost
    assert fw.feed(b"BRIG?\n") == b""
    assert fw.feed(b"BRIG?\n") == b"OK 30.0\n"
    assert fw.faults["drop"] == 0


def test_wrong_pattern_shows_the_other_phase_and_reports_it(fw: ScreenFirmware) -> None:
    asked = PatternSpec("interlaced-xy", cell_px=8, levels=4, colour=True, shift_px=(0, 0))
    fw.wrong_pattern(1)
    assert fw.feed(P.format_pattern(asked).encode() + b"\n") == b"OK\n"
    shown = fw.display.pattern
    assert shown is not None and shown.shift_px == (4, 4) and shown.kind == asked.kind
    wrong_fb = fw.framebuffer.copy()
    assert fw.feed(P.format_pattern(asked).encode() + b"\n") == b"OK\n"  # once only
    assert fw.display.pattern == asked
    assert (fw.framebuffer != wrong_fb).any()


def test_clear_faults_ends_both(fw: ScreenFirmware) -> None:
    fw.drop_answers(3)
    fw.wrong_pattern(3)
    fw.clear_faults()
    assert fw.faults["drop"] == 0 and fw.faults["wrong_pattern"] == 0
    assert fw.feed(b"BRIG?\n") == b"OK 100.0\n"
    with pytest.raises(ValueError, match="count"):
        fw.drop_answers(-1)


async def test_a_slow_render_is_not_a_camera_timeout() -> None:
    """The camera twin's render is the simulation's cost, not the camera's latency: a busy host
    (here: a renderer slower than the capture's deadline) still gets its frame (issue 19 s2;
    the fault matrix's camera rows were INCOMPLETE for 'render exceeded 5.0 s' under load)."""
    import math
    import time

    import numpy as np

    from cell.clock import ManualClock
    from sim.camera.mesh_scene import Intrinsics, look_at, plate_part
    from sim.camera.twin import ProjectorView, SimCamera
    from sim.camera.twin_wiring import make_renderer

    class SlowRenderer:
        def __init__(self) -> None:
            self.inner = make_renderer("numpy", "draft")

        def render(self, scene: object) -> np.ndarray:
            time.sleep(0.3)  # longer than the capture's 0.05 s deadline below
            return self.inner.render(scene)  # type: ignore[arg-type]

    async def pose() -> np.ndarray:
        return look_at((0.0, 0.0, 300.0), (0.0, 0.0, 0.0))

    async def view() -> ProjectorView:
        return ProjectorView(np.ones((64, 64, 3), np.float32), 1.0, 1)

    a = math.radians(30)
    cam = SimCamera(
        plate_part("dielectric"),
        Intrinsics(40, 40, 40 / 16.0 * 300.0, 20, 20),
        pose,
        view,
        engine=SlowRenderer(),
        clock=ManualClock(100.0),
        projector_pose=look_at((300 * math.sin(a), 0.0, 300 * math.cos(a)), (0.0, 0.0, 0.0)),
        projector_throw=12.0,
    )
    await cam.connect()
    try:
        frame = await cam.capture(timeout_s=0.05)
        assert frame.image.shape[:2] == (40, 40)
    finally:
        await cam.close()
