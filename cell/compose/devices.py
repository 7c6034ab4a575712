"""One device from its config: the twin's command line where the config spawns it, and the
driver that talks to it (or to the real device) over the real wire.

Each builder imports only the driver its backend names. The camera's ``sim`` backend is the
camera twin in this process (:mod:`cell.compose.sim_camera`); every other device's twin runs as
its own process behind the same driver that runs against hardware.
"""

from __future__ import annotations

from typing import Any

from cell.compose.twins import TwinProcess
from cell.config import CellConfig, ConfigError, DeviceConfig
from cell.hal import Camera, PatternScreen, Plc, Robot

ROBOT_HOST = "127.0.0.61"  # ur-rtde's ports are fixed: each robot twin gets its own address


def twin_command(
    name: str, config: CellConfig, twins: dict[str, TwinProcess], extra: tuple[str, ...]
) -> tuple[str, ...]:
    """The arguments of ``cell twin NAME`` for a spawned twin: a free port (the robot's are
    ur-rtde's fixed ports on its own loopback address), the config's twin args, then ``extra``
    (e.g. the shift's manifest); a camera twin renders from the robot's and the screen's twins
    where the config spawns them."""
    dev = config.devices[name]
    if name == "robot":
        return ("--host", robot_host(dev), *dev.twin.args, *extra)
    args: tuple[str, ...] = ("--port", "0", *dev.twin.args, *extra)
    if name == "camera":
        if "robot" in twins:
            args += ("--robot-host", str(twins["robot"].info["host"]))
        if "screen" in twins:
            args += ("--screen-control", str(twins["screen"].info["control"]))
    return args


def robot_host(dev: DeviceConfig) -> str:
    return str(dev.options.get("host", ROBOT_HOST))


def plc(dev: DeviceConfig, twin: TwinProcess | None) -> Plc:
    from drivers.plc_modbus import ModbusPlc

    host, port = str(dev.options.get("host", "127.0.0.1")), int(dev.options.get("port", 502))
    if twin is not None:
        host, port_text = str(twin.info["address"]).rsplit(":", 1)
        port = int(port_text)
    return ModbusPlc(host, port, timeout_s=float(dev.options.get("timeout_s", 1.0)))


def screen(dev: DeviceConfig, twin: TwinProcess | None) -> PatternScreen | None:
    if dev.backend == "none":
        return None
    from drivers.screen_serial import SerialPatternScreen

    url = str(twin.info["url"]) if twin is not None else str(dev.options.get("url", ""))
    if not url:
        raise ConfigError(f"devices.screen.url: empty and no twin spawned ({dev})")
    return SerialPatternScreen(url, timeout_s=float(dev.options.get("timeout_s", 1.0)))


def robot(dev: DeviceConfig, twin: TwinProcess | None, clock: Any = None) -> Robot | None:
    if dev.backend == "none":
        return None
    if dev.backend == "sim":  # the robot twin without a wire (same model, planner, safety)
        from cell.geometry.layout import DEFAULT_LAYOUT
        from sim.robot.inprocess import SimRobot

        return SimRobot(DEFAULT_LAYOUT, clock=clock)
    from drivers.ur_robot import UrRobot

    host = str(twin.info["host"]) if twin is not None else robot_host(dev)
    o = dev.options  # the driver's deadlines (drivers/ur_robot.py checks them), its defaults
    try:
        return UrRobot(
            host,
            timeout_s=o.get("timeout_s", 10.0),
            move_timeout_s=o.get("move_timeout_s", 120.0),
            connect_timeout_s=o.get("connect_timeout_s", 20.0),
            stale_s=o.get("stale_s", 2.0),
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"devices.robot: {exc}") from exc


def opencv_camera(dev: DeviceConfig, twin: TwinProcess | None) -> Camera:
    from drivers.opencv_camera import OpenCvCamera

    info: dict[str, Any] = twin.info if twin is not None else dev.options
    url = info.get("url")
    if not url:
        raise ConfigError(f"devices.camera.url: empty and no twin spawned ({dev})")
    settings = info.get("settings") or dev.options.get("settings_url")
    return OpenCvCamera(
        str(url),
        timeout_s=float(dev.options.get("timeout_s", 2.0)),
        settings_url=None if settings is None else str(settings),
    )


def describe(name: str, dev: DeviceConfig, twin: TwinProcess | None) -> str:
    """Where a device is, for logs and the commissioning check."""
    if twin is not None:
        where = twin.info.get("address") or twin.info.get("url") or twin.info.get("host")
        return f"{dev.backend} {where} (twin, pid {twin.process.pid})"
    if dev.backend == "sim":
        return f"sim ({name} twin in this process)"
    opts = dev.options
    if name == "plc":
        return f"modbus {opts.get('host', '127.0.0.1')}:{opts.get('port', 502)}"
    if name == "screen":
        return f"serial {opts.get('url', '')}"
    if name == "robot":
        return f"ur-rtde {robot_host(dev)}"
    return f"{dev.backend} {opts.get('url', '')}"
