"""Compare one capture with its golden reference: register, gate, difference, blobs.

The result says one of three things, never a guess:
- ``unalignable``: registration quality is below the gate or the shift exceeds the limit — the
  part cannot be judged from this image (the verdict becomes INCOMPLETE, not NOK);
- defects: connected regions above the bright threshold or below the dark one, each with area,
  contrast and centroid, that are at least ``min_area_px`` large *or* exceed the band somewhere
  by ``strong_dn`` or more: on a specular part a defect may show as a glint of a few pixels far
  beyond any noise, while a faint excursion needs area to be believed;
- clean: no such region.

A specular part's glints move with the part's placement by a pixel or two, independently of
the projected pattern that registration aligns (the projector rides with the camera). Such a
moved glint leaves a small blob far beyond the band. With ``local_shift_px`` > 0 a blob that
one integer shift of the golden bands (up to that many pixels, the same for the blob's whole
neighbourhood) brings back inside the bands is placement, not a defect: a new glint or a dent
has no counterpart in the golden part within that distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from cell.vision.register import Registration, align, register
from cell.vision.variation import VariationModel


@dataclass(frozen=True)
class CompareSettings:
    min_quality: float = 0.3
    max_shift_px: float = 40.0
    min_area_px: int = 3
    strong_dn: float = 20.0
    border_px: int = 4
    # Largest local motion [px] a blob may be explained by (see _explained); 0 = off.
    local_shift_px: int = 0


@dataclass(frozen=True)
class Blob:
    polarity: str  # "bright" or "dark"
    area_px: int
    contrast_dn: float  # mean excess beyond the threshold band
    centroid_px: tuple[float, float]  # (x, y) in the reference image's grid
    bbox_px: tuple[int, int, int, int]  # x, y, w, h


@dataclass(frozen=True)
class CompareResult:
    registration: Registration
    unalignable: bool
    reason: str
    blobs: tuple[Blob, ...] = ()
    masks: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def defective(self) -> bool:
        return not self.unalignable and bool(self.blobs)


def _blobs(
    mask: np.ndarray, excess: np.ndarray, polarity: str, min_area: int, strong_dn: float
) -> list[Blob]:
    if cv2.countNonZero(mask) == 0:  # the common case on a good part
        return []
    # Label only the rectangle holding the flagged pixels: full-frame labelling costs ~8 ms.
    ox, oy, rw, rh = cv2.boundingRect(mask)
    mask = mask[oy : oy + rh, ox : ox + rw]
    excess = excess[oy : oy + rh, ox : ox + rw]
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out: list[Blob] = []
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        x, y, w, h = (int(stats[i, k]) for k in (0, 1, 2, 3))
        region = labels[y : y + h, x : x + w] == i
        values = excess[y : y + h, x : x + w][region]
        if area < min_area and float(values.max()) < strong_dn:
            continue
        contrast = float(values.mean())
        centroid = (float(centroids[i, 0]) + ox, float(centroids[i, 1]) + oy)
        out.append(Blob(polarity, area, contrast, centroid, (x + ox, y + oy, w, h)))
    return out


def _channel_max(image: np.ndarray) -> np.ndarray:
    planes = cv2.split(np.atleast_3d(image))
    out = planes[0]
    for p in planes[1:]:
        out = cv2.max(out, p)
    return out


def compare(
    model: VariationModel, image: np.ndarray, settings: CompareSettings | None = None
) -> CompareResult:
    """Judge ``image`` (uint8/uint16, the model's shape) against ``model``."""
    s = settings or CompareSettings()
    img = np.atleast_3d(image)
    if img.shape != model.shape:
        raise ValueError(f"image shape {img.shape} differs from the reference's {model.shape}")
    reg = register(model.template, img)
    if reg.quality < s.min_quality:
        return CompareResult(reg, True, f"registration quality {reg.quality:.2f} < {s.min_quality}")
    if reg.shift_px > s.max_shift_px:
        return CompareResult(reg, True, f"shift {reg.shift_px:.1f} px > {s.max_shift_px} px")
    if img.dtype != model.upper.dtype:
        raise ValueError(
            f"image dtype {img.dtype} differs from the reference's {model.upper.dtype}"
        )
    aligned = np.atleast_3d(align(img, reg))
    # Saturating subtractions (OpenCV): the excess beyond each band, 0 inside it. Any channel
    # counts, so the excess of a pixel is its largest over the channels.
    over_max = _channel_max(cv2.subtract(aligned, model.upper))
    under_max = _channel_max(cv2.subtract(model.lower, aligned))
    bright = (over_max > 0).astype(np.uint8)
    dark = (under_max > 0).astype(np.uint8)
    # Pixels near the border were filled by the shift, not seen: never judged.
    b = s.border_px + int(np.ceil(reg.shift_px))
    for m in (bright, dark):
        m[:b, :] = 0
        m[-b:, :] = 0
        m[:, :b] = 0
        m[:, -b:] = 0
    blobs = _blobs(bright, over_max, "bright", s.min_area_px, s.strong_dn) + _blobs(
        dark, under_max, "dark", s.min_area_px, s.strong_dn
    )
    explained = 0
    if s.local_shift_px > 0 and blobs:
        flagged = cv2.bitwise_or(bright, dark)
        kept = [b for b in blobs if not _explained(model, aligned, flagged, b, s.local_shift_px)]
        explained, blobs = len(blobs) - len(kept), kept
    reason = f"{len(blobs)} deviation(s)" if blobs else "no deviation"
    if explained:
        reason += f"; {explained} blob(s) explained by local motion <= {s.local_shift_px} px"
    return CompareResult(reg, False, reason, tuple(blobs), {"bright": bright, "dark": dark})


def _explained(
    model: VariationModel, aligned: np.ndarray, flagged: np.ndarray, blob: Blob, limit: int
) -> bool:
    """Whether one integer shift (|dx|, |dy| <= limit) of the golden bands puts every flagged
    pixel of the blob's neighbourhood (its box grown by limit + 2) inside them. Only flagged
    pixels are tested: the projected pattern around a glint stays put (it rides with the
    camera), so the neighbourhood as a whole cannot follow the glint's shift."""
    h, w = aligned.shape[:2]
    x, y, bw, bh = blob.bbox_px
    m = limit + 2
    x0, y0 = max(0, x - m), max(0, y - m)
    x1, y1 = min(w, x + bw + m), min(h, y + bh + m)
    sel = flagged[y0:y1, x0:x1] > 0
    patch = aligned[y0:y1, x0:x1][sel]
    for dy in range(-limit, limit + 1):
        for dx in range(-limit, limit + 1):
            if dx == 0 and dy == 0:
                continue
            # The golden part seen dx, dy away: its bands sampled at (x - dx, y - dy).
            sx0, sy0, sx1, sy1 = x0 - dx, y0 - dy, x1 - dx, y1 - dy
            if sx0 < 0 or sy0 < 0 or sx1 > w or sy1 > h:
                continue
            upper = model.upper[sy0:sy1, sx0:sx1][sel]
            lower = model.lower[sy0:sy1, sx0:sx1][sel]
            if not (np.any(patch > upper) or np.any(patch < lower)):
                return True
    return False


def overlay(image: np.ndarray, result: CompareResult) -> np.ndarray:
    """An RGB uint8 picture of ``image`` with each blob outlined (bright red, dark blue)."""
    rgb = np.atleast_3d(image)
    if rgb.dtype != np.uint8:
        rgb = (rgb.astype(np.float32) / max(1.0, float(rgb.max())) * 255).astype(np.uint8)
    if rgb.shape[2] == 1:
        rgb = np.repeat(rgb, 3, axis=2)
    out = np.ascontiguousarray(rgb.copy())
    if result.unalignable:
        cv2.putText(out, "UNALIGNABLE", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 200, 0), 2)
        return out
    for blob in result.blobs:
        x, y, w, h = blob.bbox_px
        colour = (255, 0, 0) if blob.polarity == "bright" else (0, 80, 255)
        pad = 6
        cv2.rectangle(out, (x - pad, y - pad), (x + w + pad, y + h + pad), colour, 2)
    return out
