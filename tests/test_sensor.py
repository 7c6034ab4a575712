"""sim.camera.sensor: quantisation, saturation, noise and its seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera.sensor import STUDY_EXPOSURE, Sensor


def test_ideal_8_and_12_bit_quantisation_and_saturation():
    x = np.array([-0.1, 0.0, 0.5 / 255, 0.51 / 255, 0.5, 1.0, 7.0])
    s8 = Sensor(bits=8).expose(x)
    assert s8.dtype == np.uint8
    assert s8.tolist() == [0, 0, 0, 1, 128, 255, 255]
    s12 = Sensor(bits=12).expose(x)
    assert s12.dtype == np.uint16
    assert s12.tolist()[-3:] == [2048, 4095, 4095]
    rgb = Sensor().expose(np.full((4, 5, 3), 0.25, np.float32))
    assert rgb.shape == (4, 5, 3) and np.all(rgb == 64)


def test_bad_configuration_and_input():
    with pytest.raises(ValueError):
        Sensor(bits=10)
    with pytest.raises(ValueError):
        Sensor().expose(np.array([np.nan]))


def test_noise_is_seeded_and_has_the_expected_spread():
    x = np.full(200_000, 0.25)
    a = Sensor(bits=12, ideal=False, seed=4).expose(x)
    b = Sensor(bits=12, ideal=False, seed=4).expose(x)
    c = Sensor(bits=12, ideal=False, seed=5).expose(x)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # shot noise sqrt(2500) = 50 e- plus 5 e- read noise, in DN of 10000 e- / 4095
    sigma_dn = math.sqrt(2500 + 25) / 10_000 * 4095
    assert a.astype(float).std() == pytest.approx(sigma_dn, rel=0.03)
    assert a.astype(float).mean() == pytest.approx(0.25 * 4095, abs=0.5)


def test_study_exposure_puts_lambertian_white_at_80_percent():
    white_radiance = 1.0 / math.pi  # albedo 1, irradiance 1, normal incidence
    assert Sensor().expose(np.array([white_radiance * STUDY_EXPOSURE]))[0] == round(0.8 * 255)
