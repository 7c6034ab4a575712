"""The golden reference of one capture: a variation model, as in HALCON's variation model.

Taught from N images of known-good parts (already registered to each other): per pixel and
channel the mean and the standard deviation. Two thresholds follow, kept apart because a bright
and a dark deviation do not mean the same on a specular part:

    upper = mean + max(abs_bright, var_bright * std)
    lower = mean - max(abs_dark,   var_dark   * std)

A pixel of an inspected image above ``upper`` or below ``lower`` deviates from the golden part.
``abs_*`` [DN] is the floor that noise-free regions still get; ``var_*`` scales the taught
variation. ``edge_px`` widens both bands by a grey dilation (upper) and erosion (lower) over a
(2 edge_px + 1)^2 neighbourhood: registration leaves sub-pixel residuals and the placement of a
part moves its glints and edges slightly, which at a sharp edge of the pattern or silhouette
would otherwise read as a deviation. A defect a few pixels wide still stands out.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from cell.vision.register import Template


@dataclass(frozen=True)
class ThresholdModel:
    abs_bright: float = 12.0
    abs_dark: float = 12.0
    var_bright: float = 4.0
    var_dark: float = 4.0
    edge_px: int = 1

    def __post_init__(self) -> None:
        if int(self.edge_px) != self.edge_px or not 0 <= self.edge_px <= 5:
            raise ValueError(f"threshold edge_px must be an integer 0..5, got {self.edge_px}")
        for name, value in asdict(self).items():
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"threshold {name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class VariationModel:
    """mean/std as float32 (H, W, C); thresholds in the images' own dtype (saturated), so the
    comparison is two saturating subtractions; ``template`` is prepared for registration."""

    mean: np.ndarray
    std: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    samples: int
    thresholds: ThresholdModel
    version: str
    template: Template

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.mean.shape)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(
            tmp,
            mean=self.mean,
            std=self.std,
            samples=np.array(self.samples),
            thresholds=np.array(json.dumps(asdict(self.thresholds))),
            version=np.array(self.version),
            dtype=np.array(str(self.upper.dtype)),
        )
        tmp.replace(path)  # a crash never leaves a half-written reference

    @staticmethod
    def load(path: Path) -> VariationModel:
        with np.load(path, allow_pickle=False) as z:
            thresholds = ThresholdModel(**json.loads(str(z["thresholds"])))
            return build(
                z["mean"],
                z["std"],
                int(z["samples"]),
                thresholds,
                str(z["version"]),
                np.dtype(str(z["dtype"])),
            )


def build(
    mean: np.ndarray,
    std: np.ndarray,
    samples: int,
    thresholds: ThresholdModel,
    version: str,
    dtype: np.dtype | None = None,
) -> VariationModel:
    dtype = dtype or np.dtype(np.uint8)
    top = float(np.iinfo(dtype).max)
    band_hi = np.maximum(thresholds.abs_bright, thresholds.var_bright * std)
    band_lo = np.maximum(thresholds.abs_dark, thresholds.var_dark * std)
    # Saturated at the sensor's range: a pixel at full scale can never read brighter.
    upper = np.clip(np.floor(mean + band_hi), 0, top).astype(dtype)
    lower = np.clip(np.ceil(mean - band_lo), 0, top).astype(dtype)
    if thresholds.edge_px > 0:
        k = np.ones((2 * thresholds.edge_px + 1,) * 2, np.uint8)
        upper = np.atleast_3d(cv2.dilate(upper, k)).reshape(upper.shape)
        lower = np.atleast_3d(cv2.erode(lower, k)).reshape(lower.shape)
    mean32 = mean.astype(np.float32)
    return VariationModel(
        mean32,
        std.astype(np.float32),
        upper,
        lower,
        samples,
        thresholds,
        version,
        Template.of(mean32),
    )


def teach(images: list[np.ndarray], thresholds: ThresholdModel | None = None) -> VariationModel:
    """Build the model from registered good images (same shape and dtype)."""
    if len(images) < 2:
        raise ValueError(f"teaching needs at least 2 good images, got {len(images)}")
    shapes = {im.shape for im in images}
    if len(shapes) != 1:
        raise ValueError(f"teach images differ in shape: {sorted(shapes)}")
    dtypes = {im.dtype for im in images}
    if len(dtypes) != 1 or not np.issubdtype(images[0].dtype, np.unsignedinteger):
        raise ValueError(f"teach images must share one unsigned integer dtype, got {dtypes}")
    stack = np.stack([np.atleast_3d(im).astype(np.float32) for im in images])
    mean = stack.mean(axis=0)
    std = stack.std(axis=0, ddof=1)
    digest = hashlib.sha256(mean.tobytes()).hexdigest()[:12]
    return build(
        mean,
        std,
        len(images),
        thresholds or ThresholdModel(),
        f"{len(images)}x-{digest}",
        images[0].dtype,
    )
