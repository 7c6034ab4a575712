"""The shared loopback server base and the serve-until-signal runner (cell.protocols.loopback)."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
from collections.abc import Callable

import pytest

from cell.protocols.loopback import LoopbackServer, serve_until_signal


async def _echo(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    while line := await reader.readline():
        writer.write(line.upper())
        await writer.drain()


async def _connect(server: LoopbackServer) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    host, port = server.address.rsplit(":", 1)
    return await asyncio.wait_for(asyncio.open_connection(host, int(port)), 5.0)


async def _until(condition: Callable[[], bool], tries: int = 200) -> None:
    for _ in range(tries):
        if condition():
            return
        await asyncio.sleep(0.01)
    raise AssertionError("condition not met")


async def _closed(writer: asyncio.StreamWriter) -> None:
    writer.close()
    await writer.wait_closed()


async def test_serves_each_client_with_the_handler_on_a_free_loopback_port() -> None:
    async with LoopbackServer(_echo) as server:
        host, port = server.address.rsplit(":", 1)
        assert host == "127.0.0.1" and int(port) > 0 and server.port == int(port)
        pairs = [await _connect(server) for _ in range(2)]
        for i, (reader, writer) in enumerate(pairs):
            writer.write(f"hello {i}\n".encode())
            assert await asyncio.wait_for(reader.readline(), 5.0) == f"HELLO {i}\n".encode()
        assert server.clients == 2
        await _closed(pairs[0][1])
        await _until(lambda: server.clients == 1)
        await _closed(pairs[1][1])
    assert not server.listening
    with pytest.raises(RuntimeError, match="not listening"):
        _ = server.address


@pytest.mark.parametrize("abort", [False, True])
async def test_drop_ends_every_connection_and_keeps_listening(abort: bool) -> None:
    async with LoopbackServer(_echo) as server:
        pairs = [await _connect(server) for _ in range(3)]
        await _until(lambda: server.clients == 3)
        assert await server.drop_connections(abort=abort) == 3
        assert server.clients == 0
        for reader, writer in pairs:
            assert await asyncio.wait_for(reader.read(), 5.0) == b""  # EOF (or a reset: b"")
            writer.close()
        reader, writer = await _connect(server)
        writer.write(b"again\n")
        assert await asyncio.wait_for(reader.readline(), 5.0) == b"AGAIN\n"
        await _closed(writer)


async def test_a_plain_drop_still_sends_what_the_handler_wrote() -> None:
    async def greet_then_wait(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writer.write(b"greeting\n")
        await asyncio.Event().wait()

    async with LoopbackServer(greet_then_wait) as server:
        reader, writer = await _connect(server)
        await _until(lambda: server.clients == 1)
        await server.drop_connections()
        assert await asyncio.wait_for(reader.read(), 5.0) == b"greeting\n"
        await _closed(writer)


async def test_start_after_close_listens_on_the_same_port_again() -> None:
    server = LoopbackServer(_echo)
    await server.start()
    address = server.address
    reader, writer = await _connect(server)
    await server.close()
    assert await asyncio.wait_for(reader.read(), 5.0) == b""
    writer.close()
    await server.start()
    try:
        assert server.address == address
        reader, writer = await _connect(server)
        writer.write(b"back\n")
        assert await asyncio.wait_for(reader.readline(), 5.0) == b"BACK\n"
        await _closed(writer)
    finally:
        await server.close()


async def test_a_subclass_overrides_handle_and_a_failing_handler_only_ends_its_client(
    caplog: pytest.LogCaptureFixture,
) -> None:
    class Fragile(LoopbackServer):
        async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            line = await reader.readline()
            if line == b"boom\n":
                raise ValueError("boom")
            writer.write(b"ok\n")
            await writer.drain()

    caplog.set_level(logging.ERROR, logger="cell.protocols.loopback")
    async with Fragile() as server:
        reader, writer = await _connect(server)
        writer.write(b"boom\n")
        assert await asyncio.wait_for(reader.read(), 5.0) == b""
        writer.close()
        reader, writer = await _connect(server)
        writer.write(b"fine\n")
        assert await asyncio.wait_for(reader.readline(), 5.0) == b"ok\n"
        await _closed(writer)
    assert any("handler" in r.getMessage() for r in caplog.records)


async def test_a_port_in_use_raises_oserror() -> None:
    async with LoopbackServer(_echo) as first:
        second = LoopbackServer(_echo, port=first.port)
        # reuse_address lets a restarted twin rebind at once, never two listeners on one port
        with pytest.raises(OSError):
            await second.start()
        assert not second.listening


# --------------------------------------------------------------------------------- the runner


class _Service:
    def __init__(self, fail: bool = False) -> None:
        self.fail = fail
        self.calls: list[str] = []

    async def start(self) -> None:
        self.calls.append("start")
        if self.fail:
            raise OSError(98, "Address already in use")

    async def close(self) -> None:
        self.calls.append("close")


async def test_runner_prints_the_first_line_and_closes_on_sigterm(
    capsys: pytest.CaptureFixture[str],
) -> None:
    service = _Service()

    def first_line() -> dict[str, str]:
        # the signal arrives once the line is out, as from a supervisor that read it
        asyncio.get_running_loop().call_soon(os.kill, os.getpid(), signal.SIGTERM)
        return {"twin": "test", "control": "127.0.0.1:1"}

    code = await asyncio.wait_for(
        serve_until_signal(
            service.start, service.close, first_line, name="test twin", where="127.0.0.1:0"
        ),
        10.0,
    )
    assert code == 0 and service.calls == ["start", "close"]
    out = capsys.readouterr().out.splitlines()
    assert json.loads(out[0]) == {"twin": "test", "control": "127.0.0.1:1"}


async def test_runner_stops_on_its_event_and_reports_a_bind_failure(
    capsys: pytest.CaptureFixture[str],
) -> None:
    service, stop = _Service(), asyncio.Event()
    stop.set()
    code = await serve_until_signal(
        service.start, service.close, dict, name="test twin", where="h:1", stop=stop
    )
    assert code == 0 and service.calls == ["start", "close"]
    assert json.loads(capsys.readouterr().out.splitlines()[0]) == {}

    failing = _Service(fail=True)
    code = await serve_until_signal(
        failing.start, failing.close, dict, name="test twin", where="127.0.0.1:15020"
    )
    captured = capsys.readouterr()
    assert code == 1 and failing.calls == ["start", "close"] and captured.out == ""
    assert captured.err.startswith("test twin: cannot serve on 127.0.0.1:15020: ")
