"""The serial driver byte for byte: a scripted Fake line states the exact bytes the driver must
send and the bytes the screen answers (PyMeasure's expected_protocol style). The exchanges are
the ones in docs/protocols/pattern-screen.md. Then the same driver on ``loop://`` and on the
firmware in-process."""

from __future__ import annotations

import time
import zlib

import numpy as np
import pytest
import serial

from cell.clock import ManualClock
from cell.hal import (
    DeviceDisconnected,
    DeviceProtocolError,
    DeviceTimeout,
    DisplayState,
    PatternScreen,
    PatternSpec,
    SettingRefused,
)
from cell.protocols import pattern_screen as P
from drivers.screen_serial import ScreenReplyError, SerialPatternScreen
from sim.screen.firmware import ScreenFirmware

IDN = b"CELLSIM,PATTERN-SCREEN-1920x1080,SN0001,FW1.0"
CONNECT = [(b"\n", b""), (b"SYNC 1\n", b"OK SYNC 1\n")]
GARBLED = bytes(c | 0x80 for c in b"OK " + IDN) + b"\n"

Reply = bytes | Exception


class FakePort:
    """A scripted serial line: every write must equal the next expected bytes; its reply is then
    what the line gives back (an exception is raised by the next read, like a dropped link)."""

    def __init__(self, script: list[tuple[bytes, Reply]]) -> None:
        self.script = list(script)
        self.is_open = False
        self.opens = 0
        self._rx = bytearray()
        self._fail: Exception | None = None

    def open(self) -> None:
        self.is_open = True
        self.opens += 1

    def close(self) -> None:
        self.is_open = False

    @property
    def in_waiting(self) -> int:
        return len(self._rx)

    def read(self, size: int = 1) -> bytes:
        if self._fail is not None:
            exc, self._fail = self._fail, None
            raise exc
        if not self._rx:
            time.sleep(0.001)  # as a read timeout would, without spinning the CPU
            return b""
        out = bytes(self._rx[:size])
        del self._rx[:size]
        return out

    def write(self, data: bytes) -> int:
        assert self.script, f"unexpected write {data[:60]!r}"
        want, reply = self.script.pop(0)
        assert data == want, f"driver sent {data[:60]!r}, expected {want[:60]!r}"
        if isinstance(reply, Exception):
            self._fail = reply
        else:
            self._rx += reply
        return len(data)

    def reset_input_buffer(self) -> None:
        self._rx.clear()


def screen(fake: FakePort, **kw: float) -> SerialPatternScreen:
    opts = {"timeout_s": 0.05, "busy_timeout_s": 0.05, **kw}
    return SerialPatternScreen("fake://", opener=lambda: fake, **opts)  # type: ignore[arg-type]


async def run(
    script: list[tuple[bytes, Reply]], **kw: float
) -> tuple[SerialPatternScreen, FakePort]:
    fake = FakePort(CONNECT + script)
    dev = screen(fake, **kw)
    await dev.connect()
    return dev, fake


def test_the_driver_is_a_pattern_screen() -> None:
    assert isinstance(SerialPatternScreen("loop://"), PatternScreen)


async def test_connect_synchronises_then_identify() -> None:
    dev, fake = await run([(b"*IDN?\n", b"OK " + IDN + b"\n")])
    assert await dev.identify() == IDN.decode()
    assert fake.script == [] and fake.opens == 1
    await dev.close()
    await dev.close()  # twice is fine
    assert not fake.is_open


async def test_commands_before_connect_raise_without_io() -> None:
    fake = FakePort([])
    with pytest.raises(DeviceDisconnected, match="not connected"):
        await screen(fake).identify()
    assert fake.opens == 0


async def test_brightness_is_set_and_read_back() -> None:
    dev, fake = await run([(b"BRIG 42.5\n", b"OK\n"), (b"BRIG?\n", b"OK 42.5\n")])
    await dev.set_brightness(42.5)
    assert fake.script == []


async def test_brightness_read_back_that_differs_is_refused() -> None:
    dev, _ = await run([(b"BRIG 42.5\n", b"OK\n"), (b"BRIG?\n", b"OK 40.0\n")])
    with pytest.raises(SettingRefused) as err:
        await dev.set_brightness(42.5)
    assert (err.value.setting, err.value.requested, err.value.read_back) == (
        "brightness_pct",
        42.5,
        40.0,
    )


async def test_brightness_the_device_refuses_carries_its_code() -> None:
    dev, fake = await run([(b"BRIG 50.0\n", b"ERR 104 brightness out of range 0..100\n")])
    with pytest.raises(SettingRefused) as err:
        await dev.set_brightness(50.0)
    assert "ERR 104" in str(err.value.read_back)
    assert isinstance(err.value.__cause__, ScreenReplyError) and err.value.__cause__.code == 104
    with pytest.raises(SettingRefused):
        await dev.set_brightness(150.0)  # refused before anything is sent
    assert fake.script == []


PATTERN_STATE = (
    b"OK source=pattern bright=100.0 since=12.500000 w=1920 h=1080 seq=3"
    b" kind=interlaced-xy cell=4 levels=120 colour=1\n"
)


async def test_show_pattern_reads_the_display_back() -> None:
    spec = PatternSpec("interlaced-xy", 4, 120, True)
    dev, fake = await run(
        [(b"PAT interlaced-xy 4 120 COLOUR\n", b"OK\n"), (b"DISP?\n", PATTERN_STATE)]
    )
    state = await dev.show_pattern(spec)
    assert state == DisplayState("pattern", 100.0, 12.5, 1920, 1080, spec, None, 3)
    assert fake.script == []


async def test_show_pattern_that_reads_back_another_is_refused() -> None:
    spec = PatternSpec("interlaced-xy", 4, 60, True)
    dev, _ = await run([(b"PAT interlaced-xy 4 60 COLOUR\n", b"OK\n"), (b"DISP?\n", PATTERN_STATE)])
    with pytest.raises(SettingRefused) as err:
        await dev.show_pattern(spec)
    assert err.value.setting == "pattern" and err.value.read_back.levels == 120  # type: ignore[attr-defined]


async def test_upload_image_header_payload_and_crc() -> None:
    image = np.arange(6, dtype=np.uint8).reshape(2, 3)
    crc = b"%08x" % zlib.crc32(image.tobytes())
    dev, fake = await run(
        [
            (b"IMG 3 2 1 6 " + crc + b"\n", b"OK READY\n"),
            (b"\x00\x01\x02\x03\x04\x05", b"OK " + crc + b"\n"),
            (
                b"DISP?\n",
                b"OK source=image bright=100.0 since=3.000000 w=1920 h=1080 seq=4 crc="
                + crc
                + b" iw=3 ih=2 ch=1\n",
            ),
        ]
    )
    state = await dev.upload_image(image)
    assert (state.source, state.image_crc32) == ("image", int(crc, 16))
    assert fake.script == []


async def test_blank() -> None:
    dev, _ = await run(
        [
            (b"BLANK\n", b"OK\n"),
            (b"DISP?\n", b"OK source=blank bright=100.0 since=9.000000 w=1920 h=1080 seq=5\n"),
        ]
    )
    assert (await dev.blank()).source == "blank"


async def test_garbled_answer_resynchronises_and_repeats() -> None:
    dev, fake = await run(
        [
            (b"*IDN?\n", GARBLED),
            (b"\n", b""),
            (b"SYNC 2\n", b"ERR 101 bad character\nOK SYNC 2\n"),  # stale lines are discarded
            (b"*IDN?\n", b"OK " + IDN + b"\n"),
        ]
    )
    assert await dev.identify() == IDN.decode()
    assert fake.script == []


async def test_lost_answer_times_out_resynchronises_and_repeats() -> None:
    dev, fake = await run(
        [
            (b"BRIG?\n", b""),
            (b"\n", b""),
            (b"SYNC 2\n", b"\xff\xfeOK SYNC 2\n"),  # noise glued in front still syncs
            (b"BRIG?\n", b"OK 50.0\n"),
        ]
    )
    assert await dev.brightness() == 50.0
    assert fake.script == []


async def test_transient_error_is_repeated_a_final_one_is_not() -> None:
    dev, fake = await run(
        [
            (b"BLANK\n", b"ERR 101 bad character\n"),
            (b"\n", b""),
            (b"SYNC 2\n", b"OK SYNC 2\n"),
            (b"BLANK\n", b"OK\n"),
            (b"DISP?\n", b"OK source=blank bright=100.0 since=9.000000 w=1920 h=1080 seq=5\n"),
            (b"*IDN?\n", b"ERR 103 unknown command *IDN?\n"),
        ]
    )
    assert (await dev.blank()).source == "blank"
    with pytest.raises(ScreenReplyError) as err:
        await dev.identify()
    assert (err.value.code, err.value.text) == (103, "unknown command *IDN?")
    assert fake.script == []


async def test_non_idempotent_command_is_not_repeated() -> None:
    dev, fake = await run(
        [
            (b"SYST:ERR?\n", GARBLED),
            (b"\n", b""),
            (b"SYNC 2\n", b"OK SYNC 2\n"),
            (b"SYST:ERR?\n", b"OK 104 brightness out of range 0..100\n"),
        ]
    )
    with pytest.raises(DeviceProtocolError):
        await dev.next_error()
    assert len(fake.script) == 3  # nothing more sent until the next command
    assert await dev.next_error() == (104, "brightness out of range 0..100")


async def test_gives_up_after_the_retries() -> None:
    dev, fake = await run([(b"*IDN?\n", b""), (b"\n", b""), (b"SYNC 2\n", b"")], retries=1)
    with pytest.raises(DeviceTimeout, match="2 tries failed"):
        await dev.identify()
    assert fake.script == []


async def test_interrupted_upload_is_completed_with_zeros_before_resync() -> None:
    image = np.full((2, 2), 9, dtype=np.uint8)
    crc = b"%08x" % zlib.crc32(image.tobytes())
    header = b"IMG 2 2 1 4 " + crc + b"\n"
    dev, fake = await run(
        [
            (header, bytes(c | 0x80 for c in b"OK READY") + b"\n"),
            (b"\x00\x00\x00\x00", b"ERR 106 bad crc\n"),  # the device was counting bytes
            (b"\n", b""),
            (b"SYNC 2\n", b"OK SYNC 2\n"),
            (header, b"OK READY\n"),
            (b"\x09\x09\x09\x09", b"OK " + crc + b"\n"),
            (
                b"DISP?\n",
                b"OK source=image bright=100.0 since=1.000000 w=1920 h=1080 seq=1 crc="
                + crc
                + b"\n",
            ),
        ]
    )
    assert (await dev.upload_image(image)).image_crc32 == int(crc, 16)
    assert fake.script == []


async def test_dropped_link_is_reopened_and_the_command_repeated() -> None:
    dev, fake = await run(
        [
            (b"*IDN?\n", serial.SerialException("socket disconnected")),
            (b"\n", b""),
            (b"SYNC 2\n", b"OK SYNC 2\n"),
            (b"*IDN?\n", b"OK " + IDN + b"\n"),
        ]
    )
    assert await dev.identify() == IDN.decode()
    assert fake.opens == 2 and fake.script == []


async def test_loop_url_echo_is_no_device() -> None:
    """On ``loop://`` the driver hears its own lines: a protocol error, raised promptly."""
    dev = SerialPatternScreen("loop://", timeout_s=0.1, retries=0)
    with pytest.raises(DeviceProtocolError, match="none was 'OK SYNC'"):
        await dev.connect()
    with pytest.raises(DeviceDisconnected):
        await dev.identify()


async def test_unopenable_url_is_disconnected() -> None:
    with pytest.raises(DeviceDisconnected, match="cannot open"):
        await SerialPatternScreen("/dev/nonexistent-screen-tty").connect()


# ------------------------------------------------------------------ against the firmware itself


class FirmwarePort(FakePort):
    """The firmware in-process as the serial line: what is written is fed, answers come back."""

    def __init__(self, firmware: ScreenFirmware) -> None:
        super().__init__([])
        self.session = firmware.session()

    def write(self, data: bytes) -> int:
        self._rx += self.session.feed(data)
        return len(data)


async def test_driver_against_the_firmware_in_process() -> None:
    fw = ScreenFirmware(96, 64, ManualClock(10.0))
    dev = SerialPatternScreen("fw://", timeout_s=0.05, opener=lambda: FirmwarePort(fw))
    async with dev:
        assert await dev.identify() == fw.identity
        await dev.set_brightness(33.3)
        state = await dev.show_pattern(PatternSpec("linear-xy", 6, 10, False))
        assert state == fw.display
        image = np.random.default_rng(2).integers(0, 256, (40, 50, 3), dtype=np.uint8)
        fw.garble(1)  # the READY is lost: the driver fills the payload and uploads again
        state = await dev.upload_image(image)
        assert state == fw.display and fw.image == P.ImageHeader.of(image)[0]
        np.testing.assert_array_equal(fw.framebuffer[:40, :50], image)
        assert (await dev.next_error())[0] == P.ErrorCode.BAD_CRC
        fw.reboot()
        assert (await dev.display()).source == "blank"
        assert await dev.brightness() == P.DEFAULT_BRIGHTNESS_PCT
