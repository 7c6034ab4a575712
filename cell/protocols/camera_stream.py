"""The camera twin's MJPEG-over-HTTP transport: the contract between the OpenCV driver and the
stream twin (docs/protocols/camera-twin.md is the human-readable copy).

OpenCV's FFmpeg backend hands the driver decoded pixels only: the part headers of a
``multipart/x-mixed-replace`` stream (where the twin also writes them) and the container's
timestamps (``CAP_PROP_POS_MSEC`` is a guess for MJPEG) never reach it. So each frame carries its
**stamp** in the image itself: a strip of flat grey 8 x 8 blocks below the picture, one hex digit
(level x 17) per block, that JPEG reproduces exactly at any sane quality (a flat block aligned to
the 8 x 8 grid has only a DC coefficient; grey has no chroma). The stamp holds the frame's
sequence, its exposure start on the camera's clock, the settings it was taken with and a CRC32,
so a driver can prove that an image was exposed after its trigger, with the settings it read
back, or refuse it.

Layout of a transmitted frame (W x H picture, rows counted from the top)::

    rows 0 .. H-1           the picture
    rows H .. P-1           padding (black) up to P = H rounded up to a multiple of 16, so the
                            strip starts on a chroma block boundary (4:2:0 JPEG)
    rows P .. P+S-1         the stamp strip: S = strip_height(W) rows of 8 x 8 blocks, digits
                            left to right, top to bottom; unused blocks are 0

The camera's clock is read by the driver through ``GET /time`` (see :data:`TIME_PATH`) to map a
stamp onto its own clock.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from cell.hal import CameraSettings, PixelFormat, Roi

STREAM_PATH: Final = "/stream"
SETTINGS_PATH: Final = "/settings"
TIME_PATH: Final = "/time"
BOUNDARY: Final = "cellframe"
CONTENT_TYPE: Final = f"multipart/x-mixed-replace;boundary={BOUNDARY}"
# Part headers (for browsers, curl and tools that can read them; OpenCV cannot).
HEADER_SEQUENCE: Final = "X-Frame-Sequence"
HEADER_EXPOSURE_START: Final = "X-Exposure-Start-S"
HEADER_EXPOSURE_US: Final = "X-Exposure-Us"
HEADER_GENERATION: Final = "X-Settings-Generation"

BLOCK_PX: Final = 8
ALIGN_ROWS: Final = 16
LEVEL_STEP: Final = 17  # 16 grey levels 0, 17, ..., 255
MAGIC: Final = 0xCA5E
VERSION: Final = 1
MIN_WIDTH_PX: Final = 64
"""Narrower frames would need a strip taller than it is useful; the twin refuses such ROIs."""
STREAM_FORMATS: Final[tuple[PixelFormat, ...]] = ("rgb8", "mono8")
"""What MJPEG carries: 8 bits per channel. 12-bit formats are refused by the twin."""

_PAYLOAD = struct.Struct(">HBIqIHHHB")
_FORMAT_CODES: Final[dict[str, int]] = {"rgb8": 0, "mono8": 1}
_DIGITS: Final = (_PAYLOAD.size + 4) * 2


@dataclass(frozen=True)
class FrameStamp:
    """What a frame says about itself. ``exposure_start_ns`` is on the camera's clock."""

    sequence: int
    exposure_start_ns: int
    exposure_us: int
    generation: int
    width_px: int
    height_px: int
    pixel_format: PixelFormat

    @property
    def exposure_start_s(self) -> float:
        return self.exposure_start_ns * 1e-9


class StampError(ValueError):
    """The frame carries no readable stamp (not the twin's stream, or a damaged frame)."""


def padded_rows(height_px: int) -> int:
    return -(-height_px // ALIGN_ROWS) * ALIGN_ROWS


def strip_height(width_px: int) -> int:
    """Rows of the stamp strip for a frame ``width_px`` wide (a multiple of 16)."""
    if width_px < MIN_WIDTH_PX:
        raise ValueError(f"frame width {width_px} px: the stamp needs at least {MIN_WIDTH_PX}")
    per_row = width_px // BLOCK_PX
    rows = math.ceil(_DIGITS / per_row) * BLOCK_PX
    return padded_rows(rows)


def frame_height(width_px: int, height_px: int) -> int:
    """Height of the transmitted frame for a picture of ``width_px`` x ``height_px``."""
    return padded_rows(height_px) + strip_height(width_px)


def _digits(stamp: FrameStamp) -> list[int]:
    try:
        body = _PAYLOAD.pack(
            MAGIC,
            VERSION,
            stamp.sequence & 0xFFFFFFFF,
            stamp.exposure_start_ns,
            stamp.exposure_us & 0xFFFFFFFF,
            stamp.generation & 0xFFFF,
            stamp.width_px,
            stamp.height_px,
            _FORMAT_CODES[stamp.pixel_format],
        )
    except (struct.error, KeyError) as exc:  # a size over 65535, a start outside int64
        raise ValueError(f"stamp {stamp} cannot be written: {exc}") from None
    raw = body + struct.pack(">I", zlib.crc32(body))
    return [d for b in raw for d in (b >> 4, b & 0xF)]


def stamp_image(image: np.ndarray, stamp: FrameStamp) -> np.ndarray:
    """The transmitted frame: ``image`` (H, W) or (H, W, 3) uint8, padded, with its strip."""
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"stamp_image takes uint8 (H, W[, 3]) images, got {image.dtype}")
    h, w = image.shape[:2]
    if (w, h) != (stamp.width_px, stamp.height_px):
        raise ValueError(f"stamp says {stamp.width_px}x{stamp.height_px}, image is {w}x{h}")
    out = np.zeros((frame_height(w, h), w, *image.shape[2:]), np.uint8)
    out[:h] = image
    top = padded_rows(h)
    per_row = w // BLOCK_PX
    for i, digit in enumerate(_digits(stamp)):
        r, c = divmod(i, per_row)
        y, x = top + r * BLOCK_PX, c * BLOCK_PX
        out[y : y + BLOCK_PX, x : x + BLOCK_PX] = digit * LEVEL_STEP
    return out


def read_stamp(frame: np.ndarray) -> FrameStamp:
    """The stamp of a received frame (BGR/RGB (H, W, 3) or grey (H, W) uint8).

    Raises :class:`StampError` when the strip is missing or its CRC does not match.
    """
    if (
        not isinstance(frame, np.ndarray)
        or frame.dtype != np.uint8
        or frame.ndim not in (2, 3)
        or (frame.ndim == 3 and frame.shape[2] == 0)
    ):
        shape, dtype = getattr(frame, "shape", None), getattr(frame, "dtype", type(frame))
        raise StampError(f"frame {shape} of {dtype}: not a (H, W) or (H, W, C) uint8 image")
    # a grey strip decodes to R = G = B (up to chroma bleed into its top rows, which the mean of
    # the channels, close to the luma JPEG coded exactly, absorbs)
    grey = frame.astype(np.float32)
    if grey.ndim == 3:
        grey = grey.mean(axis=2)
    h, w = grey.shape
    if w < MIN_WIDTH_PX:
        raise StampError(f"frame {w}x{h}: too narrow for a stamp")
    s = strip_height(w)
    if h <= s:
        raise StampError(f"frame {w}x{h}: too short for a stamp strip of {s} rows")
    strip = grey[h - s :]
    per_row = w // BLOCK_PX
    digits = []
    for i in range(_DIGITS):
        r, c = divmod(i, per_row)
        y, x = r * BLOCK_PX + 2, c * BLOCK_PX + 2  # the block's centre, away from its edges
        level = float(strip[y : y + 4, x : x + 4].mean()) / LEVEL_STEP
        digits.append(min(15, max(0, round(level))))
    raw = bytes((digits[2 * i] << 4) | digits[2 * i + 1] for i in range(_DIGITS // 2))
    body, (crc,) = raw[: _PAYLOAD.size], struct.unpack(">I", raw[_PAYLOAD.size :])
    if zlib.crc32(body) != crc:
        raise StampError("stamp CRC mismatch (not a stamped frame, or damaged)")
    magic, version, seq, start_ns, exp_us, gen, width, height, fmt = _PAYLOAD.unpack(body)
    if magic != MAGIC or version != VERSION:
        raise StampError(f"stamp magic/version {magic:#x}/{version} not understood")
    formats = {v: k for k, v in _FORMAT_CODES.items()}
    if fmt not in formats or width != w or frame_height(width, height) != h:
        raise StampError(f"stamp describes {width}x{height} ({fmt}), frame is {w}x{h}")
    pixel_format: PixelFormat = "mono8" if formats[fmt] == "mono8" else "rgb8"
    return FrameStamp(seq, start_ns, exp_us, gen, width, height, pixel_format)


def picture(frame: np.ndarray, stamp: FrameStamp) -> np.ndarray:
    """The picture part of a received frame (strip and padding cut off)."""
    return frame[: stamp.height_px]


# ------------------------------------------------------------------------ settings as JSON


def settings_to_json(settings: CameraSettings) -> dict[str, Any]:
    return {
        "exposure_us": settings.exposure_us,
        "gain_db": settings.gain_db,
        "roi": asdict(settings.roi) if settings.roi is not None else None,
        "pixel_format": settings.pixel_format,
    }


def settings_from_json(d: dict[str, Any]) -> CameraSettings:
    """Settings from ``GET/PUT /settings`` JSON (raises ``KeyError``/``TypeError`` if malformed)."""
    roi = d.get("roi")
    return CameraSettings(
        exposure_us=float(d["exposure_us"]),
        gain_db=float(d.get("gain_db", 0.0)),
        roi=Roi(**{k: int(v) for k, v in roi.items()}) if roi is not None else None,
        pixel_format=d.get("pixel_format", "rgb8"),
    )
