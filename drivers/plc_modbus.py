"""The line PLC over Modbus TCP: :class:`ModbusPlc` implements :class:`cell.hal.Plc` with pymodbus.

Every pymodbus call of the cell lives in this module (pymodbus renames things between minor
releases; this is written for 3.16, where the unit id keyword is ``device_id``). Addresses and
packing come from :mod:`cell.protocols.plc_map` through :mod:`cell.protocols.plc_codec`.

Error policy (the cell's, not pymodbus'):

- pymodbus' own reconnect is off (``reconnect_delay=0``) and a fresh client is made for each
  connection, so no pymodbus task outlives :meth:`ModbusPlc.close`.
- :class:`~cell.hal.DeviceDisconnected` when the link is down or drops during a request (the
  request is abandoned at once, not after the timeout); :class:`~cell.hal.DeviceTimeout` when
  the PLC does not answer within ``timeout_s`` (tried ``1 + retries`` times);
  :class:`~cell.hal.DeviceProtocolError` on a Modbus exception response or a malformed answer.
- A disconnect or a timeout closes the link (a late answer must never be taken for the answer to
  a later request). Later calls reconnect with exponential back-off: the first attempt
  ``backoff_initial_s`` after the failure, each failed attempt doubling the wait up to
  ``backoff_max_s``; a call inside the back-off window raises DeviceDisconnected at once without
  touching the network. A successful connection resets the back-off.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable
from typing import Any

from pymodbus.client import AsyncModbusTcpClient
from pymodbus.constants import ExcCodes
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.pdu import ModbusPDU

from cell.clock import Clock, MonotonicClock
from cell.hal import (
    DeviceBase,
    DeviceDisconnected,
    DeviceProtocolError,
    DeviceTimeout,
    PlcInputs,
    PlcOutputs,
)
from cell.protocols.plc_codec import (
    decode_inputs,
    decode_outputs,
    encode_outputs,
)
from cell.protocols.plc_map import (
    COILS,
    DISCRETE_INPUTS,
    HOLDING_REGISTERS,
    INPUT_REGISTERS,
    UNIT_ID,
)

log = logging.getLogger(__name__)

Request = Callable[[AsyncModbusTcpClient], Awaitable[ModbusPDU]]


class ModbusPlc(DeviceBase):
    """The line PLC at ``host:port`` (Modbus TCP, unit ``unit_id``).

    ``clock`` times the back-off only (default: monotonic wall time); ``timeout_s`` and the
    request retries are pymodbus' and always wall time. Construction does no I/O.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        unit_id: int = UNIT_ID,
        timeout_s: float = 1.0,
        retries: int = 1,
        backoff_initial_s: float = 0.2,
        backoff_max_s: float = 5.0,
        name: str = "plc",
        clock: Clock | None = None,
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        if not 0 < backoff_initial_s <= backoff_max_s:
            raise ValueError(
                f"need 0 < backoff_initial_s <= backoff_max_s, got {backoff_initial_s}, "
                f"{backoff_max_s}"
            )
        self.name = name
        self.host = host
        self.port = port
        self.unit_id = unit_id
        self.timeout_s = timeout_s
        self.retries = retries
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._clock = clock or MonotonicClock()
        self._client: AsyncModbusTcpClient | None = None
        self._lost: asyncio.Event | None = None  # set when this client's link goes down
        self._wanted = False  # between connect() and close(): calls may reconnect
        self._backoff_s = backoff_initial_s
        self._next_attempt_s = float("-inf")
        self._lock = asyncio.Lock()

    def __repr__(self) -> str:
        return f"ModbusPlc({self.host!r}, {self.port}, unit_id={self.unit_id}, name={self.name!r})"

    # ----------------------------------------------------------------------------- lifecycle

    @property
    def connected(self) -> bool:
        """The link is up now (as far as the last event on the socket tells)."""
        return (
            self._client is not None
            and self._client.connected
            and self._lost is not None
            and not self._lost.is_set()
        )

    @property
    def next_attempt_in_s(self) -> float:
        """Seconds until a call may try to reconnect (0 when it may now)."""
        return max(0.0, self._next_attempt_s - self._clock.now_s())

    async def connect(self) -> None:
        """Open the link now (ignoring any back-off window); raise DeviceDisconnected if the PLC
        cannot be reached. After a failure, later calls keep trying with back-off."""
        async with self._lock:
            self._wanted = True
            if not self.connected:
                await self._open()

    async def close(self) -> None:
        """Close the link; a request in flight fails with DeviceDisconnected. Safe to call twice."""
        self._wanted = False
        self._drop()
        self._backoff_s = self.backoff_initial_s
        self._next_attempt_s = float("-inf")

    # ------------------------------------------------------------------------------- the PLC

    async def read_inputs(self) -> PlcInputs:
        """Discrete inputs, then input registers (two requests)."""
        async with self._lock:
            di = await self._request(
                "read discrete inputs",
                lambda c: c.read_discrete_inputs(
                    DISCRETE_INPUTS.start, count=DISCRETE_INPUTS.count, device_id=self.unit_id
                ),
            )
            ir = await self._request(
                "read input registers",
                lambda c: c.read_input_registers(
                    INPUT_REGISTERS.start, count=INPUT_REGISTERS.count, device_id=self.unit_id
                ),
            )
        bits = _bits(self.name, "discrete inputs", di, DISCRETE_INPUTS.count)
        regs = _registers(self.name, "input registers", ir, INPUT_REGISTERS.count)
        return decode_inputs(bits, regs)

    async def write_outputs(self, outputs: PlcOutputs) -> None:
        """Holding registers, then coils (two requests). The words go first so that the PLC has
        last_result and the counters by the time it sees result_valid rise in the coils."""
        coils, regs = encode_outputs(outputs)
        async with self._lock:
            await self._request(
                "write holding registers",
                lambda c: c.write_registers(HOLDING_REGISTERS.start, regs, device_id=self.unit_id),
            )
            await self._request(
                "write coils",
                lambda c: c.write_coils(COILS.start, coils, device_id=self.unit_id),
            )

    async def read_outputs(self) -> PlcOutputs:
        """Read back what the PLC holds of the cell's outputs (coils, then holding registers)."""
        async with self._lock:
            co = await self._request(
                "read coils",
                lambda c: c.read_coils(COILS.start, count=COILS.count, device_id=self.unit_id),
            )
            hr = await self._request(
                "read holding registers",
                lambda c: c.read_holding_registers(
                    HOLDING_REGISTERS.start, count=HOLDING_REGISTERS.count, device_id=self.unit_id
                ),
            )
        coils = _bits(self.name, "coils", co, COILS.count)
        regs = _registers(self.name, "holding registers", hr, HOLDING_REGISTERS.count)
        try:
            return decode_outputs(coils, regs)
        except ValueError as exc:
            raise DeviceProtocolError(self.name, str(exc)) from exc

    # ------------------------------------------------------------------------------ the link

    async def _open(self) -> None:
        self._drop()
        lost = asyncio.Event()

        def on_link(up: bool) -> None:
            if not up:
                lost.set()

        client = AsyncModbusTcpClient(
            self.host,
            port=self.port,
            name=self.name,
            reconnect_delay=0,  # no pymodbus reconnect task: the policy is ours
            reconnect_delay_max=0,
            timeout=self.timeout_s,
            retries=self.retries,
            trace_connect=on_link,
        )
        if not await client.connect():
            client.close()
            self._failed()
            raise DeviceDisconnected(
                self.name,
                f"cannot connect to {self.host}:{self.port}; "
                f"next attempt in {self.next_attempt_in_s:.2f} s",
            )
        self._client, self._lost = client, lost
        self._backoff_s = self.backoff_initial_s
        self._next_attempt_s = float("-inf")
        log.info("%s: connected to %s:%d", self.name, self.host, self.port)

    def _drop(self) -> None:
        """Close the current client, if any; a request in flight sees the link lost."""
        if self._lost is not None:
            self._lost.set()
        if self._client is not None:
            self._client.close()
        self._client, self._lost = None, None

    def _failed(self) -> None:
        """Start (or lengthen) the back-off window after a failure."""
        self._next_attempt_s = self._clock.now_s() + self._backoff_s
        self._backoff_s = min(2 * self._backoff_s, self.backoff_max_s)

    def _lose_link(self, why: str) -> DeviceDisconnected:
        self._drop()
        self._failed()
        log.warning("%s: %s", self.name, why)
        return DeviceDisconnected(self.name, why)

    async def _link(self) -> tuple[AsyncModbusTcpClient, asyncio.Event]:
        if not self._wanted:
            raise DeviceDisconnected(self.name, "not connected (call connect())")
        if self.connected:
            assert self._client is not None and self._lost is not None
            return self._client, self._lost
        if self._client is not None:  # it went down between calls
            raise self._lose_link(f"link to {self.host}:{self.port} lost")
        if self._clock.now_s() < self._next_attempt_s:
            raise DeviceDisconnected(
                self.name,
                f"link down; next reconnect attempt in {self.next_attempt_in_s:.2f} s",
            )
        await self._open()
        assert self._client is not None and self._lost is not None
        return self._client, self._lost

    async def _request(self, what: str, call: Request) -> ModbusPDU:
        client, lost = await self._link()
        request: asyncio.Future[ModbusPDU] = asyncio.ensure_future(call(client))
        watch = asyncio.ensure_future(lost.wait())
        try:
            await asyncio.wait((request, watch), return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (request, watch):
                task.cancel()
            await asyncio.gather(request, watch, return_exceptions=True)
        if request.cancelled():
            raise self._lose_link(f"link lost during {what}")
        exc = request.exception()
        if exc is None:
            response = request.result()
        elif isinstance(exc, ConnectionException):
            raise self._lose_link(f"{what}: {exc}") from exc
        elif isinstance(exc, ModbusIOException):
            if lost.is_set() or not client.connected:
                raise self._lose_link(f"link lost during {what}") from exc
            if "No response" not in str(exc):
                raise DeviceProtocolError(self.name, f"{what}: {exc}") from exc
            self._drop()
            self._failed()
            raise DeviceTimeout(
                self.name,
                f"no answer to {what} within {self.timeout_s} s "
                f"({1 + self.retries} tries); link closed",
            ) from exc
        elif isinstance(exc, ModbusException):
            raise DeviceProtocolError(self.name, f"{what}: {exc}") from exc
        else:
            raise exc
        if response.isError():
            code = int(getattr(response, "exception_code", 0))
            label = ExcCodes(code).name if code in ExcCodes._value2member_map_ else "unknown"
            raise DeviceProtocolError(
                self.name, f"{what}: Modbus exception {code} ({label.lower()})"
            )
        return response


def _bits(device: str, what: str, response: ModbusPDU, count: int) -> list[bool]:
    bits: list[Any] = list(getattr(response, "bits", None) or [])
    if len(bits) < count:
        raise DeviceProtocolError(device, f"{what}: expected {count} bits, got {len(bits)}")
    return [bool(b) for b in bits[:count]]


def _registers(device: str, what: str, response: ModbusPDU, count: int) -> list[int]:
    regs: list[Any] = list(getattr(response, "registers", None) or [])
    if len(regs) != count:
        raise DeviceProtocolError(device, f"{what}: expected {count} registers, got {len(regs)}")
    return [int(r) for r in regs]
