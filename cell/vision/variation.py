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

With ``envelope`` the bands also hold each pixel's taught range widened by ``envelope_dn``:

    upper = max(upper, max_taught + envelope_dn),  lower = min(lower, min_taught - envelope_dn)

Why: on a specular part some glints switch on only past some placement of the part. Taught over
the placement tolerance, a few of N parts show such a glint; mean + k std of N samples holding one
glint of height g reaches only about g (1/N + k / sqrt(N)), short of g for N = 40 and k = 5,
so the next part placed there is rejected. Where the taught images agree (noise only) the range
mostly stays inside mean +- max(abs, var std): only the noise's tail (a sample beyond
abs - envelope_dn) widens a band, by a DN or two.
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
    envelope: bool = False
    envelope_dn: float = 3.0

    def __post_init__(self) -> None:
        if not isinstance(self.envelope, bool):
            raise ValueError(f"threshold envelope must be true or false, got {self.envelope!r}")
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
    lo: np.ndarray  # taught per-pixel minimum and maximum (float32, like mean)
    hi: np.ndarray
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
            lo=self.lo,
            hi=self.hi,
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
            # Golden data taught before the envelope existed has no range: mean stands in (the
            # envelope then adds nothing beyond the bands).
            lo = z["lo"] if "lo" in z.files else z["mean"]
            hi = z["hi"] if "hi" in z.files else z["mean"]
            return build(
                z["mean"],
                z["std"],
                int(z["samples"]),
                thresholds,
                str(z["version"]),
                np.dtype(str(z["dtype"])),
                lo,
                hi,
            )


def build(
    mean: np.ndarray,
    std: np.ndarray,
    samples: int,
    thresholds: ThresholdModel,
    version: str,
    dtype: np.dtype | None = None,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
) -> VariationModel:
    dtype = dtype or np.dtype(np.uint8)
    top = float(np.iinfo(dtype).max)
    lo = mean if lo is None else lo
    hi = mean if hi is None else hi
    band_hi = np.maximum(thresholds.abs_bright, thresholds.var_bright * std)
    band_lo = np.maximum(thresholds.abs_dark, thresholds.var_dark * std)
    up, low = mean + band_hi, mean - band_lo
    if thresholds.envelope:
        up = np.maximum(up, hi + thresholds.envelope_dn)
        low = np.minimum(low, lo - thresholds.envelope_dn)
    # Saturated at the sensor's range: a pixel at full scale can never read brighter.
    upper = np.clip(np.floor(up), 0, top).astype(dtype)
    lower = np.clip(np.ceil(low), 0, top).astype(dtype)
    if thresholds.edge_px > 0:
        k = np.ones((2 * thresholds.edge_px + 1,) * 2, np.uint8)
        upper = np.atleast_3d(cv2.dilate(upper, k)).reshape(upper.shape)
        lower = np.atleast_3d(cv2.erode(lower, k)).reshape(lower.shape)
    mean32 = mean.astype(np.float32)
    return VariationModel(
        mean32,
        std.astype(np.float32),
        np.asarray(lo, np.float32),
        np.asarray(hi, np.float32),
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
        stack.min(axis=0),
        stack.max(axis=0),
    )
