"""The screen host in-process: firmware on 127.0.0.1 TCP and a pty, its Python fault API and the
control port, with the real driver (loopback only, bounded timeouts)."""

from __future__ import annotations

import base64
import io
from collections.abc import AsyncIterator

import numpy as np
import pytest
from PIL import Image

from cell.hal import DeviceTimeout, PatternSpec
from drivers.screen_serial import SerialPatternScreen
from sim.control import request
from sim.screen.firmware import ScreenFirmware
from sim.screen.host import ScreenHost


@pytest.fixture
async def host() -> AsyncIterator[ScreenHost]:
    h = ScreenHost(ScreenFirmware(80, 60), port=0, pty=True, control_port=0)
    await h.start()
    try:
        yield h
    finally:
        await h.close()


async def test_construction_does_no_io() -> None:
    h = ScreenHost(ScreenFirmware(8, 8), port=0)
    with pytest.raises(RuntimeError):
        _ = h.url
    assert h.pty_path is None and h.control_address is None
    await h.close()  # closing a host never started is fine


async def test_addresses_and_both_links(host: ScreenHost) -> None:
    info = host.addresses()
    assert info["twin"] == "screen" and info["url"].startswith("socket://127.0.0.1:")
    assert info["pty"].startswith("/dev/") and info["control"].startswith("127.0.0.1:")
    for url in (host.url, host.pty_path):
        assert url is not None
        async with SerialPatternScreen(url, timeout_s=0.5) as dev:
            assert (await dev.identify()).endswith("80x60,SN0001,FW1.0")


async def test_python_fault_api_and_frame(host: ScreenHost) -> None:
    async with SerialPatternScreen(host.url, timeout_s=0.2, retries=1) as dev:
        await host.fault("garble", count=1)
        state = await dev.show_pattern(PatternSpec("linear-xy", 4, 10, True))
        assert host.display_info()["display"]["sequence"] == state.sequence
        frame = host.write_frame()
        png = Image.open(io.BytesIO(base64.b64decode(frame["png_b64"])))
        np.testing.assert_array_equal(np.asarray(png), host.firmware.framebuffer)
        await host.fault("mute")
        with pytest.raises(DeviceTimeout):
            await dev.identify()
        await host.clear_faults()
        assert (await dev.display()).source == "pattern"
    with pytest.raises(ValueError, match="unknown fault"):
        await host.fault("melt")


async def test_control_port_errors_keep_it_working(host: ScreenHost) -> None:
    address = host.control_address
    assert address is not None
    bad = await request(address, "fault", name="slow", delay_s=-1)
    assert bad["ok"] is False and "delay_s" in bad["error"]
    assert (await request(address, "fault"))["ok"] is False
    assert (await request(address, "display"))["display"]["source"] == "blank"
