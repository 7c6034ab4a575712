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
