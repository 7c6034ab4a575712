"""The success metric on hand-made images."""

from __future__ import annotations

import numpy as np
import pytest

from sim.study import metric


def _pair(shape: tuple[int, ...] = (20, 30, 3)) -> tuple[np.ndarray, np.ndarray]:
    g = np.full(shape, 100, dtype=np.uint8)
    return g, g.copy()


def test_identical_images_score_zero() -> None:
    g, d = _pair()
    s = metric.success(g, d, area_mm2=0.36, px_per_mm=1.0)
    assert s.diff_pixels == 0 and s.success_rate == 0.0 and s.raw_ratio == 0.0


def test_counts_pixels_not_channels() -> None:
    g, d = _pair()
    d[0, 0, :] += 5  # all three channels of one pixel: one pixel
    d[1, 1, 2] += 1  # one channel by exactly chi: counts
    assert metric.different_pixels(g, d) == 2


def test_chi_threshold() -> None:
    g, d = _pair()
    d[2, 3, 0] += 2
    d[4, 5, 1] += 1
    assert metric.different_pixels(g, d, chi=1) == 2
    assert metric.different_pixels(g, d, chi=2) == 1
    assert metric.different_pixels(g, d, chi=3) == 0


def test_darker_and_brighter_both_count_without_wrapping() -> None:
    g, d = _pair()
    g[0, 0] = 0
    d[0, 0] = 255
    g[0, 1] = 255
    d[0, 1] = 0
    assert metric.different_pixels(g, d) == 2


def test_expected_pixels_and_ratio() -> None:
    # 25 colour patches of 0.6 x 0.6 mm at 10 px/mm cover 25 * 36 = 900 px.
    assert metric.expected_defect_pixels(0.36, 10.0) == pytest.approx(900.0)
    g, d = (np.zeros((60, 60, 3), np.uint8) for _ in range(2))
    d[:30, :15] = 7  # 450 px
    s = metric.success(g, d, area_mm2=0.36, px_per_mm=10.0)
    assert s.diff_pixels == 450
    assert s.expected_pixels == pytest.approx(900.0)
    assert s.success_rate == pytest.approx(0.5) and s.raw_ratio == pytest.approx(0.5)


def test_partial_pixels_count_whole_and_the_rate_is_clipped() -> None:
    # At 1 px/mm, 25 craters of 0.6 mm cover 25 * 0.283 = 7.07 px; if each straddles a pixel
    # corner and changes 4 whole pixels, 100 pixels differ: raw ratio > 1, success clipped to 1.
    area = np.pi * 0.3**2
    g, d = (np.zeros((12, 12, 3), np.uint8) for _ in range(2))
    d[:10, :10, 1] = 1
    s = metric.success(g, d, area_mm2=area, px_per_mm=1.0)
    assert s.diff_pixels == 100
    assert s.raw_ratio == pytest.approx(100 / (25 * area))
    assert s.raw_ratio > 1 and s.success_rate == 1.0


def test_grey_and_12_bit_images() -> None:
    g = np.full((8, 8), 4000, dtype=np.uint16)
    d = g.copy()
    d[3, 3] = 4001
    assert metric.different_pixels(g, d) == 1


def test_refuses_mismatched_or_float_images() -> None:
    g, d = _pair()
    with pytest.raises(ValueError):
        metric.different_pixels(g, d[:, :-1])
    with pytest.raises(TypeError):
        metric.different_pixels(g.astype(np.float32), d.astype(np.float32))
    with pytest.raises(ValueError):
        metric.different_pixels(g, d, chi=0)
    with pytest.raises(ValueError):
        metric.expected_defect_pixels(0.0, 1.0)


def test_matches_a_per_pixel_loop() -> None:
    rng = np.random.default_rng(3)
    g = rng.integers(0, 256, (17, 23, 3), dtype=np.uint8)
    d = np.clip(g.astype(int) + rng.integers(-2, 3, g.shape), 0, 255).astype(np.uint8)
    loop = sum(
        any(abs(int(g[i, j, c]) - int(d[i, j, c])) >= 2 for c in range(3))
        for i in range(g.shape[0])
        for j in range(g.shape[1])
    )
    assert metric.different_pixels(g, d, chi=2) == loop
