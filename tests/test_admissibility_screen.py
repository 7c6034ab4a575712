"""sim/admissibility_screen.py against sim/screen_reflection.py's fast method on the same
fringes, and the colour-spot finding it rests on."""

import math

import numpy as np

from sim import admissibility as adm
from sim import admissibility_screen as ads
from sim import screen_reflection as sr
from sim.camera.scene import METAL

POSE = np.eye(4)
POSE[:3, 3] = [0.0, 0.0, 300.0]
POSE[:3, :3] = np.diag([1.0, -1.0, -1.0])  # 300 mm above the part, emitting down
SIZE = (294.0, 165.0)


def _points(n=8, seed=1):
    rng = np.random.default_rng(seed)
    p = np.zeros((n, 3))
    p[:, :2] = rng.normal(size=(n, 2)) * 10
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    nrm[:, :2] = rng.normal(size=(n, 2)) * 0.12
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    v = np.array([0.0, 0.0, 300.0]) - p
    return p, nrm, v / np.linalg.norm(v, axis=1, keepdims=True)


def test_closed_form_fringes_agree_with_the_screens_fast_method():
    scr = ads.Screen(POSE, SIZE)
    p, nrm, v = _points()
    ph = adm.Physics(METAL, 1.0, adm.PatternStats(np.ones((1, 3))))
    _, _, cov, _, _ = sr.lobe_footprint(p, nrm, v, scr.source, METAL.m)
    got = ads._radiance(ph, scr, p, nrm[:, None], v, cov, METAL.albedo)[:, 0]
    white = float(sr.table_lookup(sr.brdf_table(METAL), np.array([1.0]))[0])
    gain = scr.mirror_fs / white
    x = ((np.arange(588) + 0.5) / 588 - 0.5) * SIZE[0]
    for j in range(scr.phases):  # the fringes along x: the first `phases` exposures
        fringe = 0.5 + 0.5 * np.cos(2 * math.pi * x / scr.period + 2 * math.pi * j / scr.phases)
        img = np.tile(fringe[None, :, None], (330, 1, 3))
        ref = sr.prefiltered_radiance(p, nrm, v, sr.ScreenSource(POSE, SIZE, img), METAL)[:, 0]
        # typically within 2 % of a white screen's mirror reflection (the fast method's own
        # error); up to ~8 % where the lobe straddles the screen's edge (share x fringe there
        # is not the fringe truncated by the edge)
        err = np.abs(got[:, j] / gain - ref)
        assert np.median(err) < 0.02 * white and err.max() < 0.08 * white


def test_the_vector_irradiance_is_lamberts_form_factor_for_every_normal():
    scr = ads.Screen(POSE, SIZE)
    p, nrm, _ = _points(50)
    ref = sr._form_factor_cells(p, nrm, scr.source, 1)[:, 0, 0]
    got = np.maximum(np.sum(nrm * ads._vector_irradiance(p, scr.source), -1), 0.0)
    assert np.allclose(got, ref, atol=1e-12)


def test_a_colour_spot_under_the_screen_needs_the_bright_bracket():
    """At the exposure that holds the mirror reflection the diffuse term is a few DN, so an
    albedo change moves it by less than the band; the x8 bracket shows it where the face does
    not mirror the screen."""
    cam = np.eye(4)
    cam[:3, :3] = np.diag([1.0, -1.0, -1.0])
    cam[:3, 3] = [0.0, 0.0, 300.0]
    c = np.zeros((1, 3))
    tilt = np.array([[math.sin(0.5), 0.0, math.cos(0.5)]])  # 29 deg: the mirror misses it
    ph = adm.physics_for("metal", 41700, "interlaced-xy", 20, True, 80, prune=False)
    one = ads.evaluate(ph, ads.Screen(cam, SIZE, brackets=(1.0,)), c, tilt, cam[None], 4500.0)
    two = ads.evaluate(ph, ads.Screen(cam, SIZE), c, tilt, cam[None], 4500.0)
    assert one.success["colour"][0] == 0.0
    assert two.success["colour"][0] > 0.5
