"""Just enough HTTP/1.1 for the camera twin's server on asyncio streams (aiohttp is not a
dependency): one request per connection, JSON answers, ``Connection: close``."""

from __future__ import annotations

import asyncio
import json
from typing import Any
from urllib.parse import urlsplit

_MAX_HEADER_LINES = 64
_MAX_BODY = 1 << 16


async def read_request(reader: asyncio.StreamReader) -> tuple[str, str, bytes]:
    line = (await reader.readline()).decode("latin-1").strip()
    parts = line.split()
    if len(parts) != 3 or not parts[2].startswith("HTTP/"):
        raise ValueError(f"not an HTTP request line: {line!r}")
    length = 0
    for _ in range(_MAX_HEADER_LINES):
        header = (await reader.readline()).decode("latin-1").strip()
        if not header:
            break
        key, _, value = header.partition(":")
        if key.strip().lower() == "content-length":
            length = int(value.strip())
    if not 0 <= length <= _MAX_BODY:
        raise ValueError(f"request body of {length} bytes refused")
    body = await reader.readexactly(length) if length else b""
    return parts[0].upper(), urlsplit(parts[1]).path, body


_REASONS = {200: "OK", 400: "Bad Request", 404: "Not Found", 409: "Conflict"}


def respond(writer: asyncio.StreamWriter, status: int, answer: dict[str, Any]) -> None:
    body = json.dumps(answer).encode()
    writer.write(
        (
            f"HTTP/1.1 {status} {_REASONS.get(status, 'Error')}\r\n"
            "Content-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n"
        ).encode("ascii")
        + body
    )


def jsonable(value: Any) -> Any:
    if hasattr(value, "__dataclass_fields__"):
        return {k: getattr(value, k) for k in value.__dataclass_fields__}
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return repr(value)
