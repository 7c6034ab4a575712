"""The TCP plumbing every twin port and the operator port share (docs/protocols/loopback-servers.md).

:class:`LoopbackServer` is one asyncio TCP listener, on 127.0.0.1 unless told otherwise, that
knows its client connections: :meth:`~LoopbackServer.start` (port 0 picks a free one),
:attr:`~LoopbackServer.address` (``host:port``), :meth:`~LoopbackServer.drop_connections` (what
the "drop" faults do), :meth:`~LoopbackServer.close`. Each connection runs one handler coroutine
``handler(reader, writer)``, given to the constructor or as an override of
:meth:`~LoopbackServer.handle`; the server registers the connection, ends it quietly when the
peer goes away or the server drops it, and always closes the writer afterwards.

:func:`serve_until_signal` is the body of every ``cell twin NAME`` process: start, print the
first line (one JSON object with the addresses), wait for SIGINT or SIGTERM, close, exit 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import signal
import sys
from collections.abc import Awaitable, Callable, Mapping
from typing import Any

log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"
STREAM_LIMIT = 1 << 16
"""asyncio's own buffer limit of a ``StreamReader`` (the longest line ``readline`` takes)."""

ClientHandler = Callable[[asyncio.StreamReader, asyncio.StreamWriter], Awaitable[None]]
_LINK_ENDED = (ConnectionError, asyncio.IncompleteReadError, asyncio.CancelledError)


class LoopbackServer:
    """A TCP server on ``host:port`` (``port=0``: a free one) with one handler task a client.

    After :meth:`close`, :meth:`start` listens again on the port it had, so a twin can be taken
    down and brought back on the same address (a controller restart, a dropped camera link).
    ``limit`` is the reader's buffer limit (the longest line ``readline`` accepts).
    """

    def __init__(
        self,
        handler: ClientHandler | None = None,
        host: str = LOOPBACK,
        port: int = 0,
        *,
        limit: int = STREAM_LIMIT,
    ) -> None:
        self._handler = handler
        self._host = host
        self._port = port
        self._limit = limit
        self._server: asyncio.Server | None = None
        self._clients: dict[asyncio.Task[Any], asyncio.StreamWriter] = {}

    # ------------------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Listen (a no-op while listening). Raises OSError when the port cannot be bound."""
        if self._server is not None:
            return
        self._server = await asyncio.start_server(
            self._client, self._host, self._port, limit=self._limit, reuse_address=True
        )
        self._port = int(self._server.sockets[0].getsockname()[1])

    async def close(self, *, abort: bool = False) -> None:
        """Stop listening and end every connection (see :meth:`drop_connections`)."""
        server, self._server = self._server, None
        if server is None:
            return
        server.close()
        await self.drop_connections(abort=abort)
        await server.wait_closed()

    async def drop_connections(self, *, abort: bool = False) -> int:
        """End every current connection and wait until their handlers have finished; the
        listener stays up. Returns how many there were.

        By default each handler is cancelled and its writer closed, so bytes already written
        are still sent before the FIN. ``abort=True`` cuts the transports first, unsent bytes
        and all, as a pulled cable does.
        """
        clients = dict(self._clients)
        for task, writer in clients.items():
            if abort:
                writer.transport.abort()
            task.cancel()
        current = asyncio.current_task()  # a handler dropping its own server's clients
        await asyncio.gather(*(t for t in clients if t is not current), return_exceptions=True)
        return len(clients)

    async def __aenter__(self) -> LoopbackServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ------------------------------------------------------------------------------- state

    @property
    def listening(self) -> bool:
        return self._server is not None

    @property
    def host(self) -> str:
        return self._host

    @property
    def port(self) -> int:
        """The bound port once started (kept after :meth:`close`), else the one asked for."""
        return self._port

    @property
    def address(self) -> str:
        """``host:port`` as bound; raises RuntimeError while not listening."""
        if self._server is None:
            raise RuntimeError(f"server for {self._host}:{self._port} not listening")
        host, port = self._server.sockets[0].getsockname()[:2]
        return f"{host}:{port}"

    @property
    def clients(self) -> int:
        """How many client connections are open now."""
        return len(self._clients)

    # ------------------------------------------------------------------------ the clients

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Serve one client: the constructor's handler, or a subclass's override."""
        if self._handler is None:
            raise NotImplementedError("give LoopbackServer a handler or override handle()")
        await self._handler(reader, writer)

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients[task] = writer
        try:
            await self.handle(reader, writer)
        except _LINK_ENDED:
            pass  # the peer went away, or the server dropped the connection
        except Exception:  # one bad connection must never take the server down
            log.exception("client handler on %s:%s failed", self._host, self._port)
        finally:
            self._clients.pop(task, None)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()


# ------------------------------------------------------------------------- standalone runner


async def serve_until_signal(
    start: Callable[[], Awaitable[None]],
    close: Callable[[], Awaitable[None]],
    first_line: Callable[[], Mapping[str, Any]],
    *,
    name: str,
    where: str,
    stop: asyncio.Event | None = None,
) -> int:
    """Run a standalone twin: ``start()``, print ``first_line()`` as one JSON line, serve until
    SIGINT or SIGTERM (or until ``stop`` is set), then ``close()``; returns the exit status.

    ``close`` runs whatever happens, also after a failed start. A start that cannot bind (an
    OSError) is reported on stderr as ``NAME: cannot serve on WHERE: ...`` and returns 1.
    """
    stop = stop or asyncio.Event()
    loop = asyncio.get_running_loop()
    signals = (signal.SIGINT, signal.SIGTERM)
    for sig in signals:
        loop.add_signal_handler(sig, stop.set)
    try:
        try:
            await start()
        except OSError as exc:
            print(f"{name}: cannot serve on {where}: {exc}", file=sys.stderr, flush=True)
            return 1
        print(json.dumps(dict(first_line())), flush=True)
        await stop.wait()
        return 0
    finally:
        for sig in signals:
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)
        await close()
