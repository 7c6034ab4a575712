"""The screen firmware as a byte-stream machine, on a manual clock (no I/O, instant)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from cell.clock import ManualClock
from cell.hal import PatternSpec
from cell.patterns import render_pattern
from cell.protocols import pattern_screen as P
from sim.screen.firmware import ScreenFirmware

W, H = 64, 48


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock(start_s=100.0)


@pytest.fixture
def fw(clock: ManualClock) -> ScreenFirmware:
    return ScreenFirmware(W, H, clock, payload_timeout_s=2.0)


def upload(fw: ScreenFirmware, image: np.ndarray) -> bytes:
    header, payload = P.ImageHeader.of(image)
    assert fw.feed(header.line().encode() + b"\n") == b"OK READY\n"
    return fw.feed(payload)


def test_identity_and_defaults(fw: ScreenFirmware) -> None:
    assert fw.feed(b"*IDN?\n") == b"OK CELLSIM,PATTERN-SCREEN-64x48,SN0001,FW1.0\n"
    assert fw.feed(b"BRIG?\n") == b"OK 100.0\n"
    state = fw.display
    assert (state.source, state.width_px, state.height_px, state.sequence) == ("blank", W, H, 0)
    assert fw.framebuffer.shape == (H, W, 3) and not fw.framebuffer.any()


def test_brightness_is_rounded_and_stamped(fw: ScreenFirmware, clock: ManualClock) -> None:
    clock.advance(5.0)
    assert fw.feed(b"BRIG 42.34\nBRIG?\n") == b"OK\nOK 42.3\n"
    assert fw.display.brightness_pct == 42.3
    assert fw.display.since_s == 105.0
    assert fw.display.sequence == 1
    assert fw.feed(b"BRIG 101\n") == b"ERR 104 brightness out of range 0..100\n"
    assert fw.display.brightness_pct == 42.3


@pytest.mark.parametrize("colour", [True, False])
def test_pattern_is_rendered_at_native_resolution(fw: ScreenFirmware, colour: bool) -> None:
    tone = "COLOUR" if colour else "GREY"
    assert fw.feed(f"PAT interlaced-xy 5 12 {tone}\n".encode()) == b"OK\n"
    expected = render_pattern("interlaced-xy", 12, 5, W, H, colour)
    if not colour:
        expected = np.repeat(expected[:, :, None], 3, axis=2)
    np.testing.assert_array_equal(fw.framebuffer, expected)
    assert not fw.framebuffer.flags.writeable
    state = fw.display
    assert state.source == "pattern"
    assert state.pattern == PatternSpec("interlaced-xy", 5, 12, colour)
    answer = fw.feed(b"DISP?\n")
    assert answer == f"OK {P.format_display(state)}\n".encode()


def test_shifted_pattern_is_rendered_and_reported(fw: ScreenFirmware) -> None:
    assert fw.feed(b"PAT interlaced-xy 5 12 COLOUR 2 4\n") == b"OK\n"
    expected = render_pattern("interlaced-xy", 12, 5, W, H, True, (2, 4))
    np.testing.assert_array_equal(fw.framebuffer, expected)
    assert fw.display.pattern == PatternSpec("interlaced-xy", 5, 12, True, (2, 4))
    assert fw.feed(b"DISP?\n").rstrip().endswith(b"colour=1 sx=2 sy=4")
    assert fw.feed(b"PAT interlaced-xy 5 12 COLOUR 5 0\n").startswith(b"ERR 104")
    assert fw.display.pattern == PatternSpec("interlaced-xy", 5, 12, True, (2, 4))


def test_reference_pattern_with_one_level_is_white(fw: ScreenFirmware) -> None:
    assert fw.feed(b"PAT reference 8 1 COLOUR\n") == b"OK\n"
    assert (fw.framebuffer == 255).all()


def test_image_upload_is_shown_top_left(fw: ScreenFirmware, clock: ManualClock) -> None:
    grey = np.arange(6, dtype=np.uint8).reshape(2, 3) + 10
    crc = zlib.crc32(grey.tobytes())
    clock.advance(1.0)
    assert upload(fw, grey) == f"OK {crc:08x}\n".encode()
    fb = fw.framebuffer
    np.testing.assert_array_equal(fb[:2, :3, 1], grey)
    assert fb[:2, :3].std(axis=2).max() == 0  # grey shows as R = G = B
    assert not fb[2:].any() and not fb[:, 3:].any()
    state = fw.display
    assert (state.source, state.image_crc32, state.since_s) == ("image", crc, 101.0)
    assert fw.image == P.ImageHeader(3, 2, 1, 6, crc)
    assert fw.feed(b"DISP?\n").endswith(f"crc={crc:08x} iw=3 ih=2 ch=1\n".encode())
    rgb = np.random.default_rng(1).integers(0, 256, (H, W, 3), dtype=np.uint8)
    upload(fw, rgb)
    np.testing.assert_array_equal(fw.framebuffer, rgb)


def test_payload_may_arrive_in_pieces_followed_by_a_command(fw: ScreenFirmware) -> None:
    image = np.full((4, 4), 7, dtype=np.uint8)
    header, payload = P.ImageHeader.of(image)
    stream = header.line().encode() + b"\n" + payload + b"BRIG?\n"
    out = b"".join(fw.feed(stream[i : i + 1]) for i in range(len(stream)))
    assert out == f"OK READY\nOK {header.crc32:08x}\nOK 100.0\n".encode()


def test_bad_crc_is_refused_and_the_device_keeps_working(fw: ScreenFirmware) -> None:
    fw.feed(b"PAT linear-x 8 10 COLOUR\n")
    before = fw.display
    assert fw.feed(b"IMG 2 2 1 4 00000000\n") == b"OK READY\n"
    answer = fw.feed(b"abcd")
    assert answer.startswith(b"ERR 106 bad crc")
    assert fw.display == before
    assert fw.feed(b"*IDN?\n").startswith(b"OK CELLSIM")


def test_short_payload_times_out_on_the_device_clock(
    fw: ScreenFirmware, clock: ManualClock
) -> None:
    assert fw.feed(b"IMG 4 4 1 16 00000000\n") == b"OK READY\n"
    fw.feed(b"12345")
    clock.advance(1.9)
    assert fw.poll() == b""
    fw.feed(b"6")  # every byte restarts the silence timer
    clock.advance(1.9)
    assert fw.poll() == b""
    clock.advance(0.2)
    assert fw.poll() == b"ERR 107 payload timeout: 6 of 16 bytes\n"
    assert fw.poll() == b""
    assert fw.feed(b"BRIG?\n") == b"OK 100.0\n"


@pytest.mark.parametrize(
    ("line", "code"),
    [
        (b"\xff\xfe\x00\n", 101),
        (b"BRIG\t50\n", 101),
        (b"A" * (P.MAX_LINE + 2) + b"\n", 102),
        (b"HELLO\n", 103),
        (b"*IDN? now\n", 104),
        (b"PAT linear-x\n", 104),
        (b"IMG 65 48 1 3120 00000000\n", 105),
    ],
)
def test_bad_input_gets_one_err_and_the_device_keeps_working(
    fw: ScreenFirmware, line: bytes, code: int
) -> None:
    answer = fw.feed(line)
    assert answer.startswith(f"ERR {code} ".encode()) and answer.count(b"\n") == 1
    assert fw.errors[-1][0] == code
    assert fw.feed(b"*IDN?\n").startswith(b"OK CELLSIM")


def test_overlong_line_stays_bounded_in_memory(fw: ScreenFirmware) -> None:
    session = fw.session()
    for _ in range(100):
        assert session.feed(b"x" * 10_000) == b""
    assert len(session._line) <= P.MAX_LINE + 1
    assert session.feed(b"\n*IDN?\n") == (
        b"ERR 102 line too long (max 256 bytes)\nOK CELLSIM,PATTERN-SCREEN-64x48,SN0001,FW1.0\n"
    )


def test_empty_lines_and_crlf(fw: ScreenFirmware) -> None:
    assert fw.feed(b"\n\r\n   \n") == b""
    assert fw.feed(b"BRIG?\r\n") == b"OK 100.0\n"
    assert fw.feed(b"SYNC 17\n") == b"OK SYNC 17\n"


def test_error_queue_pops_in_order_and_overflows(fw: ScreenFirmware) -> None:
    assert fw.feed(b"SYST:ERR?\n") == b"OK 0 no error\n"
    fw.feed(b"HELLO\nBRIG 200\n")
    assert fw.feed(b"SYST:ERR?\n") == b"OK 103 unknown command HELLO\n"
    assert fw.feed(b"SYST:ERR?\n") == b"OK 104 brightness out of range 0..100\n"
    assert fw.feed(b"SYST:ERR?\n") == b"OK 0 no error\n"
    fw.feed(b"NOPE\n" * (P.ERROR_QUEUE_DEPTH + 3))
    assert len(fw.errors) == P.ERROR_QUEUE_DEPTH
    assert fw.errors[-1] == (108, "error queue overflow")
    assert fw.feed(b"*CLS\n") == b"OK\n" and fw.errors == ()


def test_reset_blanks_but_keeps_errors(fw: ScreenFirmware) -> None:
    fw.feed(b"BRIG 20\nPAT linear-x 8 10 GREY\nHELLO\n")
    assert fw.feed(b"*RST\n") == b"OK\n"
    assert fw.display.source == "blank" and fw.display.brightness_pct == 100.0
    assert len(fw.errors) == 1


def test_sessions_do_not_mix_half_lines(fw: ScreenFirmware) -> None:
    a, b = fw.session(), fw.session()
    assert a.feed(b"BRIG 3") == b""
    assert b.feed(b"BRIG?\n") == b"OK 100.0\n"
    assert a.feed(b"0\n") == b"OK\n"
    assert b.feed(b"BRIG?\n") == b"OK 30.0\n"  # the device state is shared


def test_garble_corrupts_exactly_n_answers(fw: ScreenFirmware) -> None:
    fw.garble(2)
    first = fw.feed(b"BRIG?\n")
    assert first == bytes(c | 0x80 for c in b"OK 100.0") + b"\n"
    with pytest.raises(P.AnswerError):
        P.parse_answer(first)
    assert fw.feed(b"BRIG?\n") != b"OK 100.0\n"
    assert fw.feed(b"BRIG?\n") == b"OK 100.0\n"


def test_mute_discards_input_until_cleared(fw: ScreenFirmware) -> None:
    fw.mute()
    assert fw.feed(b"BRIG 10\n*IDN?\n") == b""
    assert fw.faults["mute"] is True
    fw.clear_faults()
    assert fw.feed(b"BRIG?\n") == b"OK 100.0\n"


def test_reboot_restores_defaults_and_drops_partial_input(
    fw: ScreenFirmware, clock: ManualClock
) -> None:
    session = fw.session()
    session.feed(b"BRIG 20\nPAT linear-x 8 10 COLOUR\nHELLO\nIMG 2 2 1 4 00000000\n")
    assert session.receiving_payload
    fw.reboot(boot_s=1.0)
    assert fw.display.source == "blank" and fw.display.brightness_pct == 100.0
    assert fw.errors == () and fw.display.sequence == 0 and not fw.framebuffer.any()
    assert session.feed(b"*IDN?\n") == b""  # still booting
    clock.advance(1.0)
    assert session.feed(b"BRIG?\n") == b"OK 100.0\n"  # not eaten as payload
    assert not session.receiving_payload


def test_resolution_is_a_parameter(clock: ManualClock) -> None:
    fw = ScreenFirmware(1920, 1080, clock)
    assert fw.feed(b"PAT linear-x 1920 10 GREY\n") == b"OK\n"
    assert fw.framebuffer.shape == (1080, 1920, 3)
    with pytest.raises(ValueError):
        ScreenFirmware(0, 10, clock)
