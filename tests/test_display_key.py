"""The shift's projector views are keyed by what the screen shows, not by when it changed."""

from dataclasses import asdict

from cell.compose.sim_camera import display_key
from cell.hal import DisplayState, PatternSpec


def state(spec, seq, brightness=80.0):
    return asdict(DisplayState("pattern", brightness, 0.0, 1920, 1080, spec, None, seq))


def test_the_same_pattern_shown_again_has_the_same_key_and_a_phase_another():
    plain = PatternSpec("interlaced-xy", 7, 20, True)
    moved = PatternSpec("interlaced-xy", 7, 20, True, (4, 4))
    assert display_key(state(plain, 3)) == display_key(state(plain, 9, brightness=50.0))
    assert display_key(state(plain, 3)) != display_key(state(moved, 4))
    image = asdict(DisplayState("image", 80.0, 0.0, 1920, 1080, None, 0xDEADBEEF, 5))
    assert display_key(image) == f"image:{0xDEADBEEF}"
    blank = asdict(DisplayState("blank", 80.0, 0.0, 1920, 1080, None, None, 6))
    assert display_key(blank) != display_key(
        asdict(DisplayState("blank", 80.0, 0.0, 1, 1, None, None, 7))
    )
