"""The commissioning check (``cell run --config FILE --check``): connect to every configured
device, read its identity and state, move nothing, and say one line per device.

Nothing is spawned: the check is for a cell whose devices are already there (hardware, or twins
started by hand with ``cell twin NAME``, which speak the same wire). A device that cannot be
reached, or answers what the cell cannot use, is named with what went wrong.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from cell.compose import devices
from cell.config import CellConfig, ConfigError
from cell.hal import Camera, DeviceError, PatternScreen, Plc, Robot

CONNECT_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class DeviceCheck:
    device: str
    where: str
    ok: bool
    detail: str

    def line(self) -> str:
        mark = "OK  " if self.ok else "FAIL"
        return f"{mark} {self.device:<7} {self.where:<40} {self.detail}"


async def _plc(plc: Plc) -> str:
    i = await plc.read_inputs()
    return (
        f"heartbeat {i.heartbeat}, part_present {int(i.part_present)}, recipe {i.recipe_id}, "
        f"door_closed {int(i.door_closed)}, estop_ok {int(i.estop_ok)}"
    )


async def _screen(screen: PatternScreen) -> str:
    ident = await screen.identify()
    d = await screen.display()
    return f"{ident}; showing {d.source} (sequence {d.sequence})"


async def _robot(robot: Robot) -> str:
    safety = await robot.safety()
    q = await robot.actual_joints()
    state = "ok" if safety.ok else f"NOT ok ({safety})"
    return f"safety {state}; joints [{', '.join(f'{v:.3f}' for v in q)}] rad"


async def _camera(camera: Camera) -> str:
    w, h = camera.sensor_size_px
    return f"sensor {w} x {h} px"


async def _one(
    name: str, where: str, device: Any, read: Callable[[Any], Awaitable[str]]
) -> DeviceCheck:
    try:
        await asyncio.wait_for(device.connect(), CONNECT_TIMEOUT_S)
        detail = await asyncio.wait_for(read(device), CONNECT_TIMEOUT_S)
        return DeviceCheck(name, where, True, detail)
    except TimeoutError:
        return DeviceCheck(name, where, False, f"no answer within {CONNECT_TIMEOUT_S:g} s")
    except (DeviceError, OSError, ConfigError) as exc:
        return DeviceCheck(name, where, False, str(exc))
    except Exception as exc:  # a driver's own error: still this device's, by name
        return DeviceCheck(name, where, False, f"{type(exc).__name__}: {exc}")
    finally:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(device.close(), 5.0)


async def check_cell(config: CellConfig) -> list[DeviceCheck]:
    """One :class:`DeviceCheck` per configured device (backend none: skipped)."""
    out: list[DeviceCheck] = []
    for name in ("plc", "screen", "robot", "camera"):
        dev = config.devices[name]
        if dev.backend == "none":
            continue
        where = devices.describe(name, dev, None)
        if dev.twin.spawn or dev.backend == "sim":
            out.append(
                DeviceCheck(
                    name,
                    where,
                    False,
                    "the config spawns this device's twin: --check is for devices that are "
                    "already there (set twin.spawn false and give its address)",
                )
            )
            continue
        try:
            device: Any
            read: Callable[[Any], Awaitable[str]]
            if name == "plc":
                device, read = devices.plc(dev, None), _plc
            elif name == "screen":
                device, read = devices.screen(dev, None), _screen
            elif name == "robot":
                device, read = devices.robot(dev, None), _robot
            else:
                device, read = devices.opencv_camera(dev, None), _camera
        except ConfigError as exc:
            out.append(DeviceCheck(name, where, False, str(exc)))
            continue
        out.append(await _one(name, where, device, read))
    return out
