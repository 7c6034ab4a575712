"""The screen twin as a separate process (``cell twin screen --port 0``) and the real pyserial
driver, over TCP (``socket://``) and over the twin's pty: garbage and overlong lines on the link,
a bad-CRC upload, the control port's faults, and the display state read back both ways."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
from collections.abc import AsyncIterator, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import serial
from twins import TwinProcess, start_twin, twin_factory_fixture  # noqa: F401  (the fixture)

from cell.hal import (
    DeviceTimeout,
    PatternSpec,
    SettingRefused,
)
from cell.patterns import render_pattern
from cell.protocols import pattern_screen as P
from drivers.screen_serial import SerialPatternScreen
from sim.control import request

LINKS = ["tcp", "pty"]


@pytest.fixture(scope="module")
def twin(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TwinProcess]:
    proc = start_twin("screen", "--port", "0", log_dir=tmp_path_factory.mktemp("screen"))
    yield proc
    assert proc.stop() == 0, proc.stderr_text()


@pytest.fixture(autouse=True)
async def _no_faults(twin: TwinProcess) -> AsyncIterator[None]:
    yield
    await request(twin.control, "clear_faults")


def url_of(twin: TwinProcess, link: str) -> str:
    return str(twin.info["url"] if link == "tcp" else twin.info["pty"])


@contextlib.asynccontextmanager
async def driver(url: str, **kw: Any) -> AsyncIterator[SerialPatternScreen]:
    dev = SerialPatternScreen(url, **{"timeout_s": 0.5, **kw})
    await dev.connect()
    try:
        yield dev
    finally:
        await dev.close()


async def control(twin: TwinProcess, cmd: str, **args: Any) -> dict[str, Any]:
    answer = await request(twin.control, cmd, **args)
    assert answer["ok"], answer
    return answer


class NoisyHop:
    """A TCP hop between the driver and the twin that writes raw bytes into the link."""

    def __init__(self, target: str) -> None:
        host, port = target.removeprefix("socket://").rsplit(":", 1)
        self._target = (host, int(port))
        self._server: asyncio.Server | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._writers: list[asyncio.StreamWriter] = []
        self._upstream: asyncio.StreamWriter | None = None

    async def __aenter__(self) -> NoisyHop:
        self._server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self._server is not None
        self._server.close()
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for w in self._writers:
            w.close()
        await self._server.wait_closed()

    @property
    def url(self) -> str:
        assert self._server is not None
        return f"socket://127.0.0.1:{self._server.sockets[0].getsockname()[1]}"

    async def to_device(self, data: bytes) -> None:
        assert self._upstream is not None, "no client connected through the hop"
        self._upstream.write(data)
        await self._upstream.drain()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        up_reader, up_writer = await asyncio.open_connection(*self._target)
        self._upstream = up_writer
        self._writers += [writer, up_writer]
        loop = asyncio.get_running_loop()
        self._tasks += [
            loop.create_task(self._pump(reader, up_writer)),
            loop.create_task(self._pump(up_reader, writer)),
        ]

    @staticmethod
    async def _pump(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        with contextlib.suppress(ConnectionError):
            while data := await src.read(1 << 16):
                dst.write(data)
                await dst.drain()
        dst.close()


GARBAGE = [b"\xff\xfe\x00\x13\x11garbage\n", b"A" * 5000 + b"\n", b"\x80\x81 no newline"]


def test_first_line_and_clean_exit(twin_factory) -> None:
    proc = twin_factory("screen", "--port", "0", "--no-pty", "--width", "320", "--height", "200")
    assert proc.info["twin"] == "screen" and proc.info["pty"] is None
    assert proc.info["url"].startswith("socket://127.0.0.1:")
    assert proc.info["control"].startswith("127.0.0.1:")
    assert proc.info["resolution"] == [320, 200]
    proc.process.send_signal(signal.SIGINT)
    assert proc.process.wait(10) == 0


@pytest.mark.parametrize("link", LINKS)
async def test_identify(twin: TwinProcess, link: str) -> None:
    async with driver(url_of(twin, link)) as dev:
        assert (await dev.identify()).startswith("CELLSIM,PATTERN-SCREEN-1920x1080,")


async def test_garbage_on_the_tcp_link_then_the_driver_still_works(twin: TwinProcess) -> None:
    async with NoisyHop(twin.info["url"]) as hop, driver(hop.url) as dev:
        await control(twin, "clear_faults")
        await dev.set_brightness(61.0)
        for noise in GARBAGE:
            await hop.to_device(noise)
            assert (await dev.identify()).startswith("CELLSIM")
        await dev.set_brightness(62.0)
        assert await dev.brightness() == 62.0
    codes = [code for code, _ in (await control(twin, "display"))["errors"]]
    assert {101, 102} <= set(codes)


async def test_garbage_on_the_pty_then_the_driver_still_works(twin: TwinProcess) -> None:
    async with driver(twin.info["pty"]) as dev:
        raw = serial.serial_for_url(twin.info["pty"], timeout=0.5)
        try:
            for noise in GARBAGE:
                raw.write(noise)
                raw.flush()
                assert (await dev.identify()).startswith("CELLSIM")
        finally:
            raw.close()
        await dev.set_brightness(33.0)
        assert await dev.brightness() == 33.0


@pytest.mark.parametrize("link", LINKS)
def test_bad_crc_upload_gets_err_and_the_device_keeps_working(twin: TwinProcess, link: str) -> None:
    raw = serial.serial_for_url(url_of(twin, link), timeout=2.0)
    try:
        raw.reset_input_buffer()
        raw.write(b"\nIMG 4 2 1 8 00000000\n")
        assert raw.readline() == b"OK READY\n"
        raw.write(bytes(range(8)))
        assert raw.readline().startswith(b"ERR 106 bad crc")
        raw.write(b"*IDN?\n")
        assert raw.readline().startswith(b"OK CELLSIM")
    finally:
        raw.close()


@pytest.mark.parametrize("link", LINKS)
async def test_display_state_via_control_port_equals_what_the_driver_set(
    twin: TwinProcess, link: str, tmp_path: Path
) -> None:
    # over TCP a pattern at another phase too (the optional PAT shift words)
    shift = (3, 2) if link == "tcp" else (0, 0)
    spec = PatternSpec("interlaced-x", 6, 12, link == "tcp", shift)
    async with driver(url_of(twin, link)) as dev:
        await dev.set_brightness(72.5)
        state = await dev.show_pattern(spec)
        assert state.pattern == spec
        info = await control(twin, "display")
        assert info["display"] == json.loads(json.dumps(asdict(state)))  # tuples as lists
        assert info["display"]["pattern"] == {
            "kind": "interlaced-x",
            "cell_px": 6,
            "levels": 12,
            "colour": link == "tcp",
            "shift_px": list(shift),
        }
        frame_path = tmp_path / "frame.npy"
        answer = await control(twin, "frame", path=str(frame_path))
        assert answer["sequence"] == state.sequence
        expected = render_pattern("interlaced-x", 12, 6, 1920, 1080, link == "tcp", shift)
        if expected.ndim == 2:
            expected = np.repeat(expected[:, :, None], 3, axis=2)
        np.testing.assert_array_equal(np.load(frame_path), expected)

        image = np.random.default_rng(3).integers(0, 256, (480, 640, 3), dtype=np.uint8)
        state = await dev.upload_image(image)
        info = await control(twin, "display")
        assert info["display"]["source"] == "image"
        assert (
            info["display"]["image_crc32"] == state.image_crc32 == P.ImageHeader.of(image)[0].crc32
        )
        assert info["image"]["width_px"] == 640 and info["image"]["channels"] == 3
        await control(twin, "frame", path=str(frame_path))
        np.testing.assert_array_equal(np.load(frame_path)[:480, :640], image)
        assert (await dev.blank()).source == "blank"


@pytest.mark.parametrize("link", LINKS)
async def test_garble_is_recovered_by_a_retry(twin: TwinProcess, link: str) -> None:
    async with driver(url_of(twin, link)) as dev:
        await control(twin, "fault", name="garble", count=2)
        assert (await dev.identify()).startswith("CELLSIM")
        state = await dev.show_pattern(PatternSpec("linear-x", 16, 10, True))
        assert state.pattern == PatternSpec("linear-x", 16, 10, True)


@pytest.mark.parametrize("link", LINKS)
async def test_mute_raises_a_timeout_and_clearing_it_recovers(twin: TwinProcess, link: str) -> None:
    async with driver(url_of(twin, link), timeout_s=0.2, retries=1) as dev:
        await control(twin, "fault", name="mute")
        with pytest.raises(DeviceTimeout, match="2 tries failed"):
            await dev.identify()
        await control(twin, "clear_faults")
        assert (await dev.identify()).startswith("CELLSIM")


async def test_dropped_tcp_link_is_reopened(twin: TwinProcess) -> None:
    async with driver(twin.info["url"]) as dev:
        await dev.identify()
        assert (await control(twin, "fault", name="drop_link"))["dropped"] == 1
        assert (await dev.identify()).startswith("CELLSIM")
        assert (await control(twin, "display"))["tcp_clients"] == 1


@pytest.mark.parametrize("link", LINKS)
async def test_slow_answers_within_the_timeout_and_reboot(twin: TwinProcess, link: str) -> None:
    async with driver(url_of(twin, link), timeout_s=1.0) as dev:
        await dev.set_brightness(20.0)
        await control(twin, "fault", name="slow", delay_s=0.1)
        assert await dev.brightness() == 20.0
        await control(twin, "clear_faults")
        await control(twin, "fault", name="reboot")
        state = await dev.display()
        assert (state.source, state.brightness_pct, state.sequence) == ("blank", 100.0, 0)


@pytest.mark.parametrize("link", LINKS)
async def test_refused_settings(twin: TwinProcess, link: str) -> None:
    async with driver(url_of(twin, link)) as dev:
        await dev.clear_errors()
        with pytest.raises(SettingRefused):
            await dev.show_pattern(PatternSpec("linear-x", 8, 1, True))  # ERR 104: levels >= 2
        with pytest.raises(SettingRefused):
            await dev.upload_image(np.zeros((1081, 10), dtype=np.uint8))  # ERR 105: too tall
        assert (await dev.next_error())[0] == 104
        assert await dev.next_error() == (
            105,
            "image must be 1..1920 x 1..1080 with 1 or 3 channels",
        )
