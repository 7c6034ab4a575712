import numpy as np
import pytest

from cell import patterns


def test_linear_sequence_is_eq25():
    seq = patterns.sequence("linear-x", 10)
    assert seq[0] == 380.0 and seq[-1] == 780.0
    assert np.allclose(np.diff(seq), 400.0 / 9)


def test_interlaced_sequence_is_eq28_even_n():
    lin = patterns.linear_sequence(6)
    seq = patterns.sequence("interlaced-x", 6)
    assert np.allclose(seq, [lin[0], lin[3], lin[1], lin[4], lin[2], lin[5]])


def test_interlaced_sequence_odd_n_keeps_every_wavelength_once():
    seq = patterns.sequence("interlaced-xy", 7)
    assert sorted(seq) == pytest.approx(sorted(patterns.linear_sequence(7)))
    lin = patterns.linear_sequence(7)
    assert np.allclose(seq[0::2], lin[:4]) and np.allclose(seq[1::2], lin[4:])


@pytest.mark.parametrize("kind", ["linear-x", "interlaced-x", "linear-xy", "interlaced-xy"])
def test_n_below_two_is_refused(kind):
    with pytest.raises(ValueError, match="n >= 2"):
        patterns.sequence(kind, 1)


def test_grid_x_is_eq26_and_xy_is_eq29():
    seq = patterns.sequence("interlaced-x", 4)
    gx = patterns.grid("interlaced-x", 4, cols=9, rows=3)
    assert gx.shape == (3, 9)
    assert np.allclose(gx[2], seq[np.arange(9) % 4])
    gxy = patterns.grid("interlaced-xy", 4, cols=5, rows=6)
    assert gxy.shape == (6, 5)
    assert gxy[5, 2] == pytest.approx((seq[2] + seq[5 % 4]) / 2)


def test_interlaced_neighbours_differ_more_than_linear():
    lin = patterns.grid("linear-x", 20, 40, 1)[0]
    inter = patterns.grid("interlaced-x", 20, 40, 1)[0]
    assert np.abs(np.diff(inter)).mean() > 5 * np.abs(np.diff(lin)).mean()


def test_reference_is_uniform_white():
    g = patterns.grid("reference", 2, 4, 3)
    assert np.all(g == g[0, 0])
    assert np.all(patterns.rgb_grid("reference", 2, 4, 3) == 1.0)


def test_study_levels_match_table3():
    assert [patterns.study_levels("interlaced-xy", s) for s in patterns.STUDY_ROG_MM] == [
        120,
        60,
        40,
        20,
    ]
    assert patterns.study_levels("linear-x", 0.1) == 10


def test_wavelength_to_rgb_hues():
    blue, green, red = patterns.wavelength_to_rgb(np.array([450.0, 540.0, 640.0]))
    assert blue.argmax() == 2 and green.argmax() == 1 and red.argmax() == 0
    assert patterns.wavelength_to_rgb(np.linspace(380, 780, 101)).max() <= 1.0


def test_render_pattern_cells_and_grey_variant():
    img = patterns.render_pattern(
        "interlaced-x", 4, cell_px=3, width_px=10, height_px=2, colour=False
    )
    assert img.shape == (2, 10) and img.dtype == np.uint8
    assert np.all(img[:, 0:3] == img[0, 0]) and img[0, 0] != img[0, 3]
    assert img[0, 0] == 0  # rank 0 of Delta^L is black


def test_reference_renders_with_its_single_level():
    """Regression: study_levels('reference') is 1 and render_pattern refused it."""
    n = patterns.study_levels("reference", 0.1)
    for colour in (True, False):
        img = patterns.render_pattern(
            "reference", n, cell_px=4, width_px=8, height_px=4, colour=colour
        )
        assert (img == 255).all()


@pytest.mark.parametrize("kind", ["linear-x", "interlaced-xy"])
def test_a_shifted_pattern_is_the_same_pattern_moved(kind):
    """shift_px translates the grid right and down; indices wrap modulo the sequence, so the
    columns uncovered on the left are the regions before region 0 (eqs 26, 29 with x < 0)."""
    plain = patterns.render_pattern(kind, 6, 5, 80, 60, True)
    moved = patterns.render_pattern(kind, 6, 5, 80, 60, True, shift_px=(2, 3))
    np.testing.assert_array_equal(moved[3:, 2:], plain[:-3, :-2])
    period = 6 * 5  # the pattern repeats every n regions
    wide = patterns.render_pattern(kind, 6, 5, 80 + period, 60 + period, True)
    np.testing.assert_array_equal(
        moved, wide[period - 3 : period - 3 + 60, period - 2 : period - 2 + 80]
    )
    with pytest.raises(ValueError, match="shift"):
        patterns.render_pattern(kind, 6, 5, 80, 60, True, shift_px=(5, 0))
