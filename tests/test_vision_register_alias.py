"""Registration on a structured-light image must not lock onto an alias of the pattern.

The fixture is a real pair from a simulated shift (emblem, capture 0, grey channel mean): the
golden mean and a good part placed with 0.05 mm / 0.05 deg jitter (at most ~1.5 px here). The
coarse phase correlation on a 4x reduced image aliased on the pattern's fine period and the
refinement then settled 4 px away (dy = +4.08, ECC 0.991), which mis-registered the whole rim
and rejected a good part; ECC started from the identity finds 0.997 at under 1.5 px.
"""

from pathlib import Path

import cv2
import numpy as np

from cell.vision.register import register

DATA = Path(__file__).parent / "data" / "registration"


def _pair() -> tuple[np.ndarray, np.ndarray]:
    ref = cv2.imread(str(DATA / "emblem-c0-golden-mean.png"), cv2.IMREAD_GRAYSCALE)
    img = cv2.imread(str(DATA / "emblem-c0-part1011.png"), cv2.IMREAD_GRAYSCALE)
    assert ref is not None and img is not None
    return ref.astype(np.float32), img


def test_structured_light_pair_registers_within_the_fixture_tolerance():
    ref, img = _pair()
    reg = register(ref, img)
    assert reg.shift_px < 2.0, reg
    assert reg.quality > 0.995, reg


def test_a_true_large_shift_is_still_found():
    # The fix must not pin registration to the identity: a part 12 px off is found as such.
    ref, img = _pair()
    m = np.float32([[1, 0, 7.0], [0, 1, -9.5]])
    moved = cv2.warpAffine(img, m, img.shape[::-1], flags=cv2.INTER_LINEAR)
    base = register(ref, img)
    reg = register(ref, moved)
    assert abs(reg.dx_px - base.dx_px - 7.0) < 0.5, (base, reg)
    assert abs(reg.dy_px - base.dy_px + 9.5) < 0.5, (base, reg)
