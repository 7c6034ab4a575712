"""Mitsuba 3 and the GL screen pass render the same screen-lit mesh scene to the same numbers:
a plate seen at 15 deg with a striped screen on the mirror side (the stripes blurred by the lobe),
compared away from the plate's edge (where the sub-samples quantise coverage)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera.mesh_renderer import MeshRenderer
from sim.camera.mesh_scene import Intrinsics, MeshScene, look_at, plate_part
from sim.screen_reflection import ScreenSource

pytest.importorskip("mitsuba")
mesh_mitsuba = pytest.importorskip("sim.camera.mesh_mitsuba")

SIZE = 32


def scene() -> MeshScene:
    a = math.radians(15)
    cam = look_at((300 * math.sin(a), 0.0, 300 * math.cos(a)), (0, 0, 0))
    yy, xx = np.mgrid[0:200, 0:300]
    img = np.stack([(xx // 60) % 2, (yy // 60) % 2, np.full_like(xx, 1)], -1).astype(np.float32)
    # an 80 x 60 mm screen 100 mm from the plate on the mirror side, facing it (bright field),
    # clear of the camera's rays (Mitsuba would count crossing its null surface as a bounce)
    at = look_at((-100 * math.sin(a), 0.0, 100 * math.cos(a)), (0, 0, 0))
    pose = at @ np.diag([-1.0, -1.0, 1.0, 1.0])
    scr = ScreenSource(pose, (80.0, 60.0), img, 1.0)
    intr = Intrinsics(SIZE, SIZE, SIZE / 10.0 * 300.0, SIZE / 2, SIZE / 2)  # 10 mm across
    return MeshScene(plate_part("metal"), intr, cam, None, g="smith", screen=scr)


@pytest.mark.slow
def test_gl_agrees_with_mitsuba_on_a_screen_lit_plate():
    s = scene()
    with MeshRenderer("standard") as r:
        gl = r.render(s)
    m = mesh_mitsuba.MeshScreenMitsuba(spp=2048).render(s)
    inner = np.zeros(gl.shape[:2], bool)
    inner[4:-4, 4:-4] = True
    assert gl[inner].mean() > 0.01
    assert gl[inner].mean() == pytest.approx(m[inner].mean(), rel=0.02)
    rel = np.sqrt(np.mean((gl[inner] - m[inner]) ** 2)) / m[inner].mean()
    assert rel < 0.03, rel


def tail_scene(offset_mm: float) -> MeshScene:
    """The plate of :func:`scene` with the screen moved ``offset_mm`` along its own y (clear of
    the camera's rays): the mirrored rays land beyond the screen's bottom edge, only the lobe's
    tail reaches the screen."""
    s = scene()
    assert s.screen is not None
    pose = s.screen.pose.copy()
    pose[:3, 3] += offset_mm * pose[:3, 1]
    scr = ScreenSource(pose, s.screen.size_mm, np.ones((60, 80, 3), np.float32), 1.0)
    return MeshScene(s.part, s.intrinsics, s.camera_pose, None, g="smith", screen=scr)


@pytest.mark.slow
@pytest.mark.parametrize("offset_mm", [45.0, 60.0])
def test_gl_agrees_with_mitsuba_where_only_the_lobes_tail_reaches_the_screen(offset_mm):
    """The mirror hits 15 and 30 mm beyond the screen's edge (a quarter and a half of its height;
    the lobe's sigma there ~14 mm): the light is the share of the lobe on the screen. Measured
    against Mitsuba at 4096 spp, in the mean: -0.7 % and -1.1 %; the taps' own mass before the
    share (sim.screen_prefilter's tail="taps") -2.7 % and -8.8 %."""
    s = tail_scene(offset_mm)
    with MeshRenderer("standard") as r:
        gl = r.render(s)
    m = mesh_mitsuba.MeshScreenMitsuba(spp=4096).render(s)
    inner = np.zeros(gl.shape[:2], bool)
    inner[4:-4, 4:-4] = True
    assert m[inner].mean() > 1e-3
    assert gl[inner].mean() == pytest.approx(m[inner].mean(), rel=0.04)
