"""Fuzzing the camera stream's frame stamp (cell.protocols.camera_stream): a stamped frame reads
back its stamp, also under noise JPEG cannot make; a damaged, cropped or foreign frame reads back
its own stamp or raises StampError saying why; nothing else escapes (the OpenCV driver catches
StampError only)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cell.protocols import camera_stream as P


@st.composite
def stamped(draw: st.DrawFn) -> tuple[np.ndarray, P.FrameStamp]:
    w = draw(st.integers(P.MIN_WIDTH_PX, 200))
    h = draw(st.integers(1, 40))
    fmt = draw(st.sampled_from(P.STREAM_FORMATS))
    stamp = P.FrameStamp(
        sequence=draw(st.integers(0, 2**32 - 1)),
        exposure_start_ns=draw(st.integers(-(2**63), 2**63 - 1)),
        exposure_us=draw(st.integers(0, 2**32 - 1)),
        generation=draw(st.integers(0, 0xFFFF)),
        width_px=w,
        height_px=h,
        pixel_format=fmt,
    )
    shape = (h, w) if fmt == "mono8" else (h, w, 3)
    seed = draw(st.integers(0, 2**32 - 1))
    image = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    return P.stamp_image(image, stamp), stamp


@given(stamped(), st.integers(-7, 7), st.integers(0, 2**32 - 1))
def test_a_stamped_frame_reads_back_its_stamp_under_small_noise(
    case: tuple[np.ndarray, P.FrameStamp], amplitude: int, seed: int
) -> None:
    frame, stamp = case
    rng = np.random.default_rng(seed)
    noise = rng.integers(-abs(amplitude), abs(amplitude) + 1, frame.shape)
    noisy = np.clip(frame.astype(np.int32) + noise, 0, 255).astype(np.uint8)
    assert P.read_stamp(noisy) == stamp
    assert P.picture(noisy, stamp).shape[:2] == (stamp.height_px, stamp.width_px)


@st.composite
def damaged(draw: st.DrawFn) -> tuple[np.ndarray, P.FrameStamp]:
    frame, stamp = draw(stamped())
    frame = frame.copy()
    how = draw(st.sampled_from(["blocks", "crop_rows", "crop_cols", "pad", "channels", "flip"]))
    h, w = frame.shape[:2]
    if how == "blocks":  # paint some of the strip
        for _ in range(draw(st.integers(1, 4))):
            y, x = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
            frame[y : y + draw(st.integers(1, 9)), x : x + draw(st.integers(1, 9))] = draw(
                st.integers(0, 255)
            )
    elif how == "crop_rows":
        top, bottom = draw(st.integers(0, 20)), draw(st.integers(0, 20))
        frame = frame[top : h - bottom]
    elif how == "crop_cols":
        frame = frame[:, draw(st.integers(0, 20)) : w - draw(st.integers(0, 20))]
    elif how == "pad":
        pad = [(draw(st.integers(0, 16)), draw(st.integers(0, 16))), (0, draw(st.integers(0, 9)))]
        frame = np.pad(frame, pad + [(0, 0)] * (frame.ndim - 2))
    elif how == "channels":
        grey = frame if frame.ndim == 2 else frame[:, :, 0]
        frame = np.repeat(grey[:, :, None], draw(st.sampled_from([0, 1, 2, 4])), axis=2)
    else:
        frame = frame[::-1] if draw(st.booleans()) else frame[:, ::-1]
    return np.ascontiguousarray(frame), stamp


@given(damaged())
def test_a_damaged_frame_reads_its_own_stamp_or_says_why_not(
    case: tuple[np.ndarray, P.FrameStamp],
) -> None:
    frame, stamp = case
    try:
        got = P.read_stamp(frame)
    except P.StampError as err:
        assert str(err)
    else:
        assert got == stamp  # only damage outside the strip's block centres leaves it readable


ARRAYS = st.tuples(
    st.one_of(
        st.lists(st.integers(0, 90), max_size=2),
        st.lists(st.integers(0, 90), min_size=2, max_size=2).map(lambda s: [*s, 3]),
        st.lists(st.integers(0, 6), min_size=3, max_size=4),
    ),
    st.sampled_from([np.uint8, np.uint8, np.uint16, np.float32, np.float64, np.bool_]),
    st.sampled_from(["zeros", "grey", "random", "nan"]),
)


@given(ARRAYS)
def test_any_array_is_a_stamp_error_not_a_crash(spec: tuple[list[int], type, str]) -> None:
    shape, dtype, fill = spec
    rng = np.random.default_rng(len(shape))
    if fill == "random":
        frame = rng.integers(0, 256, shape).astype(dtype)
    elif fill == "nan" and np.dtype(dtype).kind == "f":
        frame = np.full(shape, np.nan, dtype)
    else:
        frame = np.full(shape, 0 if fill == "zeros" else 136, dtype)
    with pytest.raises(P.StampError):
        P.read_stamp(frame)


# ------------------------------------------------------------- what the fuzzing found (plain)


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((80, 96, 0), np.uint8),  # no channels: was numpy's empty-mean RuntimeWarning
        np.zeros((80 * 96,), np.uint8),  # one dimension: was "not enough values to unpack"
        np.zeros((2, 80, 96, 3), np.uint8),  # a batch
        np.full((80, 96), np.nan, np.float32),  # was round(nan)'s ValueError
        [[0] * 96] * 80,  # not an array at all
    ],
)
def test_found_frames_that_are_no_image_are_stamp_errors(frame: object) -> None:
    with pytest.raises(P.StampError, match="not a"):
        P.read_stamp(frame)  # type: ignore[arg-type]


def test_found_a_stamp_that_cannot_be_written_says_so() -> None:
    stamp = P.FrameStamp(1, 2**63, 3, 4, 96, 8, "mono8")  # start outside int64: struct.error
    with pytest.raises(ValueError, match="cannot be written"):
        P.stamp_image(np.zeros((8, 96), np.uint8), stamp)
