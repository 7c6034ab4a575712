"""Registration of an inspected image to its golden mean: a sub-pixel translation and a quality.

Coarse to fine: phase correlation (OpenCV) on a 4x reduced grey image finds the shift anywhere
in the search range cheaply; phase correlation on a full-resolution central window refines it;
ECC (``findTransformECC``, translation only) then removes the sub-pixel bias that phase
correlation's peak centroid leaves (about 0.2 px on structured-light images). The quality is
ECC's correlation coefficient (1 = identical up to the shift, near 0 = unrelated); where ECC does
not converge (it raises instead of returning a status), the phase-correlation response is used.
The caller gates on the quality: an image below the gate is "unalignable", not defective.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Registration:
    dx_px: float
    dy_px: float
    quality: float

    @property
    def shift_px(self) -> float:
        return float(np.hypot(self.dx_px, self.dy_px))


def to_grey(image: np.ndarray) -> np.ndarray:
    """Channel mean as float32 (the registration template uses the same weights)."""
    if image.ndim == 3 and image.shape[2] > 1:
        return cv2.transform(image, np.full((1, image.shape[2]), 1.0 / image.shape[2])).astype(
            np.float32
        )
    return np.asarray(image if image.ndim == 2 else image[..., 0], dtype=np.float32)


def _phase(ref: np.ndarray, img: np.ndarray) -> tuple[float, float, float]:
    window = cv2.createHanningWindow(ref.shape[::-1], cv2.CV_32F)
    (dx, dy), response = cv2.phaseCorrelate(ref, img, window)
    return float(dx), float(dy), float(response)


WINDOW_PX = 256
COARSE = 4  # the coarse search's reduction factor


def _textured_window(grey: np.ndarray, win: int) -> tuple[int, int]:
    """Top-left corner of the ``win`` x ``win`` block with the most gradient energy.

    A specular part seen under a projector is mostly dark, with its structure where glints and
    the pattern's reflection fall; a fixed central window may see nothing to register on.
    """
    h, w = grey.shape
    if win >= h and win >= w:
        return 0, 0
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    energy = cv2.integral(np.asarray(gx * gx + gy * gy, dtype=np.float32), sdepth=cv2.CV_64F)
    step = max(8, win // 8)
    best, corner = -1.0, ((w - win) // 2, (h - win) // 2)
    for y in range(0, h - win + 1, step):
        for x in range(0, w - win + 1, step):
            e = energy[y + win, x + win] - energy[y, x + win] - energy[y + win, x] + energy[y, x]
            if e > best:
                best, corner = float(e), (x, y)
    return corner


def _reduce(image: np.ndarray) -> np.ndarray:
    """A COARSE-times reduction by box averaging. The image is cut to a multiple of COARSE
    first: an exact integer factor takes OpenCV's fast area path (1.5 ms instead of 9 ms on a
    1455 x 1455 RGB image) and keeps the coarse shift's scale exact."""
    h, w = (image.shape[0] // COARSE) * COARSE, (image.shape[1] // COARSE) * COARSE
    return cv2.resize(image[:h, :w], (w // COARSE, h // COARSE), interpolation=cv2.INTER_AREA)


@dataclass(frozen=True)
class Template:
    """A reference prepared once for many registrations: its grey image, a 4x reduction for
    the coarse search and the most textured window for the fine one."""

    grey: np.ndarray
    small: np.ndarray | None
    window: tuple[int, int, int] = (0, 0, WINDOW_PX)  # x0, y0, side

    @staticmethod
    def of(reference: np.ndarray, window_px: int = WINDOW_PX) -> Template:
        grey = to_grey(reference)
        h, w = grey.shape
        small = _reduce(grey) if min(h, w) >= 128 else None
        win = min(window_px, h, w)
        x0, y0 = _textured_window(grey, win)
        return Template(grey, small, (x0, y0, win))


def register(reference: np.ndarray | Template, image: np.ndarray) -> Registration:
    """Shift of ``image`` relative to ``reference`` (both (H, W) or (H, W, C), same size).

    ``reference`` may be the float mean of a variation model, or a prepared :class:`Template`.
    A positive dx means the image's content sits to the right of the reference's.
    """
    tpl = reference if isinstance(reference, Template) else Template.of(reference)
    ref = tpl.grey
    if ref.shape != image.shape[:2]:
        raise ValueError(f"sizes differ: reference {ref.shape}, image {image.shape[:2]}")
    h, w = ref.shape
    if tpl.small is not None:
        # Reduce before converting to grey: resizing 8-bit RGB is cheaper than float grey.
        small = to_grey(_reduce(image))
        cdx, cdy, _ = _phase(tpl.small, small)
        cdx, cdy = COARSE * cdx, COARSE * cdy
    else:
        cdx = cdy = 0.0
    # Fine: the template's most textured window against the image window moved by the coarse
    # shift.
    x0, y0, win = tpl.window
    sx, sy = round(cdx), round(cdy)
    ix0 = int(np.clip(x0 + sx, 0, w - win))
    iy0 = int(np.clip(y0 + sy, 0, h - win))
    img_win = to_grey(image[iy0 : iy0 + win, ix0 : ix0 + win])
    ref_win = ref[y0 : y0 + win, x0 : x0 + win]
    fdx, fdy, response = _phase(ref_win, img_win)
    dx, dy = ix0 - x0 + fdx, iy0 - y0 + fdy
    # A structured-light pattern is periodic: on the 4x reduced image it aliases, the coarse
    # shift can be a whole coarse pixel off, and the fine peak then sits on an alias of the
    # pattern one coarse pixel (4 px) away. So ECC refines several starts -- the estimate, its
    # neighbours one coarse pixel away, and the identity (a fixtured part barely moves) -- and
    # the best correlation wins (tests/test_vision_register_alias.py holds the real case).
    # ECC costs ~4 ms a start (mostly set-up), so a cheap correlation of the window at each
    # start ranks them and ECC refines the best two: an alias is a different basin, and a
    # start in the right one already correlates better (by 0.01-0.03 on the real case).
    starts = sorted(
        _starts(dx, dy, COARSE), key=lambda c: -_ncc_at(ref_win, image, (x0, y0, win), *c)
    )
    best: tuple[float, float, float] | None = None
    for sx0, sy0 in starts[:2]:
        refined = _ecc(ref, image, (x0, y0, win), sx0, sy0)
        if refined is not None and (best is None or refined[2] > best[2]):
            best = refined
    if best is None:
        return Registration(dx_px=dx, dy_px=dy, quality=min(1.0, response))
    return Registration(*best)


def _ncc_at(
    ref_win: np.ndarray, img: np.ndarray, window: tuple[int, int, int], dx: float, dy: float
) -> float:
    """Correlation coefficient of the reference window and the image sampled at the shift."""
    x0, y0, win = window
    h, w = img.shape[:2]
    ox = int(np.clip(x0 + np.floor(dx) - 1, 0, max(0, w - win - 3)))
    oy = int(np.clip(y0 + np.floor(dy) - 1, 0, max(0, h - win - 3)))
    crop = to_grey(img[oy : oy + win + 3, ox : ox + win + 3])
    m = np.array([[1, 0, x0 + dx - ox], [0, 1, y0 + dy - oy]], dtype=np.float32)
    moved = cv2.warpAffine(
        crop,
        m,
        (win, win),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    a = ref_win - float(ref_win.mean())
    b = moved - float(moved.mean())
    denom = float(np.sqrt(float(np.vdot(a, a)) * float(np.vdot(b, b))))
    return float(np.vdot(a, b)) / denom if denom > 0 else -1.0


def _starts(dx: float, dy: float, step: int) -> list[tuple[float, float]]:
    """ECC starts: the estimate, one coarse pixel either way per axis, and the identity;
    starts closer than a pixel to one already listed are dropped (ECC would merge them)."""
    cands = [
        (dx, dy),
        (dx, dy - step),
        (dx, dy + step),
        (dx - step, dy),
        (dx + step, dy),
        (0.0, 0.0),
    ]
    out: list[tuple[float, float]] = []
    for c in cands:
        if all(np.hypot(c[0] - o[0], c[1] - o[1]) >= 1.0 for o in out):
            out.append(c)
    return out


def _ecc(
    ref: np.ndarray,
    img: np.ndarray,
    window: tuple[int, int, int],
    dx: float,
    dy: float,
) -> tuple[float, float, float] | None:
    """ECC refinement on the window; None where it does not converge."""
    x0, y0, win = window
    h, w = img.shape[:2]
    # Cut the image window with an integer offset so the warp stays small and inside the image.
    ox = int(np.clip(x0 + round(dx), 0, w - win))
    oy = int(np.clip(y0 + round(dy), 0, h - win))
    init = np.array([[1, 0, dx - (ox - x0)], [0, 1, dy - (oy - y0)]], dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-4)
    try:
        cc, warp = cv2.findTransformECC(
            ref[y0 : y0 + win, x0 : x0 + win],
            to_grey(img[oy : oy + win, ox : ox + win]),
            init,
            cv2.MOTION_TRANSLATION,
            criteria,
        )
    except cv2.error:
        return None
    tx, ty = float(np.asarray(warp)[0, 2]), float(np.asarray(warp)[1, 2])
    if not np.isfinite(cc) or abs(tx) > win / 4 or abs(ty) > win / 4:
        return None
    return ox - x0 + tx, oy - y0 + ty, float(cc)


def align(image: np.ndarray, reg: Registration) -> np.ndarray:
    """Move ``image`` back onto the reference grid (bilinear); uncovered borders copy the edge."""
    m = np.array([[1, 0, -reg.dx_px], [0, 1, -reg.dy_px]], dtype=np.float32)
    h, w = image.shape[:2]
    return cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
