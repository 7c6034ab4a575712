"""The fast method's share of the specular lobe on the screen (sim.screen_prefilter.lobe_share,
the default ``tail="share"``) against the reference integral, where the mirrored ray passes
beyond the screen's edge and only the lobe's tail lights the point (issue 16: the taps' own
mass put +6 to +19 % too much of the tail back on the screen there)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from sim import screen_prefilter as sp
from sim import screen_reflection as sr
from sim.camera.scene import METAL

POSE = np.eye(4)
POSE[:3, 3] = [0.0, 0.0, 300.0]
POSE[:3, :3] = np.diag([1.0, -1.0, -1.0])  # 300 mm above the part, emitting down
SIZE = (294.0, 165.0)  # the 13.3 inch tool screen
DARK = dataclasses.replace(METAL, albedo=0.0)  # the specular term alone
WHITE = sr.ScreenSource(POSE, SIZE, np.ones((165, 294, 3)))


def tilted(count: int, max_deg: float, seed: int = 5):
    rng = np.random.default_rng(seed)
    th = np.radians(max_deg) * np.sqrt(rng.random(count))
    ph = rng.random(count) * 2 * np.pi
    n = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    p = np.c_[rng.uniform(-40, 40, (count, 2)), np.zeros(count)]
    v = sr._unit(np.array([0.0, 0.0, 300.0]) - p)
    return p, n, v


def test_the_share_follows_the_reference_where_only_the_tail_reaches_the_screen():
    """Normals tilted up to 28 deg under the tool screen (a white screen): where the mirrored
    ray misses the screen the share is within 3 % of the reference in the mean (measured -0.3 %
    on 400 points, rms 0.06 % of a white mirror); the taps' own mass is over by more than 3 %
    (measured +6.4 %, rms 0.8 %)."""
    p, n, v = tilted(240, 28.0)
    ref = sr.reflected_radiance(p, n, v, WHITE, DARK, samples=16384, diffuse_samples=1)[:, 0]
    white = sp.table_lookup(sp.brdf_table(DARK), np.clip(np.sum(n * v, 1), 0, 1))
    _, _, hit = sr.mirror_hit(p, n, v, WHITE)
    tail = ~hit & (ref > 1e-4)
    assert tail.sum() > 60
    got = {}
    for kind in ("share", "taps"):
        spec, _ = sp.prefiltered_radiance(p, n, v, WHITE, DARK, parts=True, tail=kind)
        got[kind] = spec[:, 0]
    share_bias = got["share"][tail].mean() / ref[tail].mean() - 1
    taps_bias = got["taps"][tail].mean() / ref[tail].mean() - 1
    assert abs(share_bias) < 0.03, share_bias
    assert taps_bias > 0.03, taps_bias
    assert np.sqrt(np.mean(((got["share"] - ref) / white) ** 2)) < 0.003
    assert np.abs(got["share"] - ref).max() < 0.01 * white.max()


def test_a_face_whose_taps_miss_the_screen_still_gets_its_tail():
    """A face tilted 20-25 deg about y, viewed head-on: the mirrored ray lands 110-250 mm past
    the screen's right edge. The reference has 0.06-1.7 % of a white mirror there; the share
    gives it to 10 % (measured 2-7 %); the taps gave +66 % at 20 deg and nothing from 22.5 deg
    (they reach +-2 sigma)."""
    th = np.radians([20.0, 22.5, 25.0])
    n = np.stack([np.sin(th), np.zeros(3), np.cos(th)], -1)
    p = np.zeros((3, 3))
    v = np.tile([0.0, 0.0, 1.0], (3, 1))
    ref = sr.reflected_radiance(p, n, v, WHITE, DARK, samples=32768, diffuse_samples=1)[:, 0]
    spec, _ = sp.prefiltered_radiance(p, n, v, WHITE, DARK, parts=True)
    taps, _ = sp.prefiltered_radiance(p, n, v, WHITE, DARK, parts=True, tail="taps")
    assert np.all(ref > 4e-4)
    np.testing.assert_allclose(spec[:, 0], ref, rtol=0.1)
    assert np.all(taps[1:, 0] == 0)


def test_a_lobe_pointing_away_from_the_screen_gets_nothing():
    """Mirrored rays away from the screen's plane (a sphere's rim, the part's side walls): the
    linearised edges there lie on their planes' far branches; the share is 0, as the
    reference (regression: 1 - 4 + 4 gave a full share)."""
    a = np.radians([60.0, 75.0, 85.0])
    n = np.stack([np.sin(a), np.zeros(3), np.cos(a)], -1)
    p = np.zeros((3, 3))
    v = np.tile([0.0, 0.0, 1.0], (3, 1))
    share, _ = sp.lobe_share(p, n, v, WHITE, METAL.m)
    ref = sr.reflected_radiance(p, n, v, WHITE, DARK, samples=4096, diffuse_samples=1)[:, 0]
    assert np.all(share < 1e-9) and np.all(ref < 1e-6)


def test_the_share_is_the_lobes_mass_on_the_screen_head_on():
    """Head-on under the tool screen the lobe (sigma 4 deg in slope, 8 deg in the mirrored ray)
    is not all on the screen: the half-height subtends 15.4 deg, 1.9 sigma of slope, so about
    6 % falls past the top and bottom edges; on a screen 40 times as large all of it is on it.
    The share matches the reference's (the specular term over a white mirror's)."""
    n = np.tile([0.0, 0.0, 1.0], (2, 1))
    p = np.array([[0.0, 0.0, 0.0], [10.0, -5.0, 0.0]])
    v = sr._unit(np.array([0.0, 0.0, 300.0]) - p)
    share, mid = sp.lobe_share(p, n, v, WHITE, METAL.m)
    ref = sr.reflected_radiance(p, n, v, WHITE, DARK, samples=32768, diffuse_samples=1)[:, 0]
    white = sp.table_lookup(sp.brdf_table(DARK), np.sum(n * v, 1))
    np.testing.assert_allclose(share, ref / white, atol=0.003)
    assert 0.9 < share.min() < 0.96
    big = sr.ScreenSource(POSE, (40 * SIZE[0], 40 * SIZE[1]), np.ones((4, 4, 3)))
    full, mid = sp.lobe_share(p, n, v, big, METAL.m)
    assert full == pytest.approx([1.0, 1.0], abs=1e-6)
    assert np.abs(mid).max() < 1e-6


@pytest.mark.parametrize("a,b,rho", [(0.3, -1.2, 0.4), (-2.0, -2.5, -0.6), (1.5, 0.2, 0.9)])
def test_bivariate_normal_matches_scipy(a, b, rho):
    want = multivariate_normal([0, 0], [[1, rho], [rho, 1]]).cdf([a, b])
    got = sp.bivariate_below(np.array([a]), np.array([b]), np.array([rho]))[0]
    assert got == pytest.approx(want, abs=2e-5)


def test_the_normal_cdf_is_accurate_in_its_tail():
    from scipy.special import ndtr

    x = np.linspace(-8.0, 8.0, 321)
    np.testing.assert_allclose(sp._ndtr(x), ndtr(x), rtol=2e-7)
    assert math.isclose(float(sp._ndtr(np.array(0.0))), 0.5, abs_tol=1e-7)
