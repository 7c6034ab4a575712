"""The device layer: one async protocol per device of the cell, and the values they exchange.

Everything above this module (controller, recipe engine, HMI) talks to devices only through these
protocols; everything below it (``drivers/`` for real hardware, ``sim/`` for the twins) implements
them. Units and frames are in the names: ``_m`` metres, ``_rad`` radians, ``_us`` microseconds,
``_s`` seconds, ``_pct`` percent, ``_px`` pixels. Poses are in the robot base frame as
``(x_m, y_m, z_m, rx_rad, ry_rad, rz_rad)`` with a rotation vector (axis times angle), as UR uses.

Construction never does I/O: every device has explicit ``connect`` and ``close`` and works as an
async context manager through :class:`DeviceBase`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from types import TracebackType
from typing import Any, Literal, Protocol, Self, runtime_checkable

import numpy as np

# --------------------------------------------------------------------------------------- errors


class DeviceError(Exception):
    """A device failed. The message names the device; subclasses say how."""

    def __init__(self, device: str, message: str) -> None:
        super().__init__(f"{device}: {message}")
        self.device = device


class DeviceTimeout(DeviceError):
    """The device did not answer in time."""


class DeviceDisconnected(DeviceError):
    """The link to the device is down (and reconnecting has not brought it back yet)."""


class DeviceProtocolError(DeviceError):
    """The device answered something that does not follow its protocol."""


class SettingRefused(DeviceError):
    """A setting was not taken: the device refused it or read back another value."""

    def __init__(self, device: str, setting: str, requested: object, read_back: object) -> None:
        super().__init__(
            device, f"setting {setting!r} refused: requested {requested!r}, read back {read_back!r}"
        )
        self.setting = setting
        self.requested = requested
        self.read_back = read_back


class ProtectiveStop(DeviceError):
    """The robot is in a protective stop; only an operator's unlock releases it."""


class EmergencyStop(DeviceError):
    """An emergency stop is active."""


# ------------------------------------------------------------------------------------- lifecycle


@runtime_checkable
class Device(Protocol):
    """What every device has: a name for messages and an explicit lifecycle."""

    name: str

    async def connect(self) -> None:
        """Open the link; raise :class:`DeviceError` if the device cannot be reached."""
        ...

    async def close(self) -> None:
        """Close the link; safe to call twice."""
        ...


class DeviceBase:
    """Mixin giving ``async with device:`` on top of ``connect``/``close``."""

    name: str = "device"

    async def connect(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    async def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    async def __aenter__(self) -> Self:
        await self.connect()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()


# ---------------------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Roi:
    """A sensor region of interest in pixels, origin at the sensor's top-left corner."""

    x_px: int
    y_px: int
    width_px: int
    height_px: int

    def fits(self, sensor_width_px: int, sensor_height_px: int) -> bool:
        return (
            self.x_px >= 0
            and self.y_px >= 0
            and self.width_px > 0
            and self.height_px > 0
            and self.x_px + self.width_px <= sensor_width_px
            and self.y_px + self.height_px <= sensor_height_px
        )


PixelFormat = Literal["rgb8", "rgb12", "mono8", "mono12"]


@dataclass(frozen=True)
class CameraSettings:
    """What a capture is taken with. ``roi=None`` means the full sensor."""

    exposure_us: float
    gain_db: float = 0.0
    roi: Roi | None = None
    pixel_format: PixelFormat = "rgb8"


@dataclass(frozen=True)
class Frame:
    """One image and the facts needed to trust it.

    ``image`` is (H, W, 3) for RGB formats and (H, W) for mono, dtype uint8 for 8-bit formats and
    uint16 (values 0..4095) for 12-bit ones. ``exposure_start_s`` is on the cell's monotonic clock
    (``time.monotonic`` unless a clock was injected), so it can be compared with a trigger time.
    """

    image: np.ndarray
    exposure_start_s: float
    settings: CameraSettings
    sequence: int
    metadata: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Camera(Device, Protocol):
    """An area-scan camera with a software trigger."""

    @property
    def sensor_size_px(self) -> tuple[int, int]:
        """(width, height) of the full sensor."""
        ...

    async def configure(self, settings: CameraSettings) -> CameraSettings:
        """Apply settings and return what the device reads back.

        Raises :class:`SettingRefused` when a value is not taken as asked (no silent ignore).
        """
        ...

    async def capture(self, timeout_s: float = 5.0) -> Frame:
        """Trigger one exposure now and return its frame.

        Only a frame whose exposure started after this call may be returned, so an image can
        never belong to a previous robot pose or pattern. Raises :class:`DeviceTimeout`.
        """
        ...


# -------------------------------------------------------------------------------- pattern screen

PatternKind = Literal["reference", "linear-x", "interlaced-x", "linear-xy", "interlaced-xy"]
PATTERN_KINDS: tuple[PatternKind, ...] = (
    "reference",
    "linear-x",
    "interlaced-x",
    "linear-xy",
    "interlaced-xy",
)


@dataclass(frozen=True)
class PatternSpec:
    """A pattern the screen generates itself (see :mod:`cell.patterns`).

    ``cell_px`` is the side of one region of the grid (ROG) on the screen in screen pixels;
    ``levels`` is the number of wavelengths (or grey levels) in the sequence. ``shift_px`` moves
    the whole grid right and down by (x, y) screen pixels, each in 0 .. cell_px - 1: the same
    pattern at another phase, so that a second exposure puts region edges where the first had
    region centres.
    """

    kind: PatternKind
    cell_px: int
    levels: int
    colour: bool = True
    shift_px: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class DisplayState:
    """What the screen shows now, as the screen reports it.

    ``source`` is ``"pattern"`` (generated from ``pattern``), ``"image"`` (an uploaded raw image,
    identified by ``image_crc32``) or ``"blank"``. ``since_s`` is the screen's own clock.
    """

    source: Literal["pattern", "image", "blank"]
    brightness_pct: float
    since_s: float
    width_px: int
    height_px: int
    pattern: PatternSpec | None = None
    image_crc32: int | None = None
    sequence: int = 0


@runtime_checkable
class PatternScreen(Device, Protocol):
    """A programmable pattern screen or projector."""

    async def identify(self) -> str:
        """The device's identification string (``*IDN?``)."""
        ...

    async def set_brightness(self, brightness_pct: float) -> None: ...

    async def show_pattern(self, spec: PatternSpec) -> DisplayState:
        """Generate and show a pattern on the device; returns the display state read back."""
        ...

    async def upload_image(self, image: np.ndarray) -> DisplayState:
        """Show a raw image (H, W) uint8 grey or (H, W, 3) uint8 RGB, sent with length and CRC32."""
        ...

    async def blank(self) -> DisplayState: ...

    async def display(self) -> DisplayState:
        """What is on the screen now."""
        ...


# ----------------------------------------------------------------------------------------- robot

Pose = tuple[float, float, float, float, float, float]
"""(x_m, y_m, z_m, rx_rad, ry_rad, rz_rad) in the robot base frame, rotation vector."""

Joints = tuple[float, float, float, float, float, float]
"""Joint angles in radians, base to wrist 3."""


@dataclass(frozen=True)
class RobotSafety:
    """The robot's safety state as the controller reports it."""

    protective_stopped: bool
    emergency_stopped: bool
    mode: str = "NORMAL"

    @property
    def ok(self) -> bool:
        return not (self.protective_stopped or self.emergency_stopped)


@runtime_checkable
class Robot(Device, Protocol):
    """A six-axis arm carrying the camera and projector tool."""

    async def move_joints(
        self, q_rad: Sequence[float], speed_rad_s: float = 1.05, accel_rad_s2: float = 1.4
    ) -> None:
        """Move to joint angles and return when there. Raises :class:`ProtectiveStop`."""
        ...

    async def move_pose(self, pose: Pose, speed_m_s: float = 0.25, accel_m_s2: float = 1.2) -> None:
        """Move the TCP linearly to a base-frame pose. Raises :class:`ProtectiveStop`."""
        ...

    async def actual_joints(self) -> Joints: ...

    async def actual_pose(self) -> Pose:
        """The measured TCP pose (not the commanded one)."""
        ...

    async def stop(self) -> None:
        """Decelerate and stop any motion."""
        ...

    async def safety(self) -> RobotSafety: ...

    async def unlock_protective_stop(self) -> None:
        """The operator's unlock. Never called automatically by the cell."""
        ...


# ------------------------------------------------------------------------------------------- PLC


class PlcResult(IntEnum):
    """Holding register 1, the last result (see docs/plc-register-map.md)."""

    NONE = 0
    OK = 1
    NOK = 2
    INCOMPLETE = 3


@dataclass(frozen=True)
class PlcInputs:
    """One snapshot of everything the line PLC tells the cell."""

    part_present: bool
    start_request: bool
    door_closed: bool
    estop_ok: bool
    result_ack: bool
    reset_request: bool
    recipe_id: int
    part_serial: int
    heartbeat: int


@dataclass(frozen=True)
class PlcOutputs:
    """Everything the cell tells the line PLC, written as a whole."""

    cell_ready: bool = False
    cycle_busy: bool = False
    result_ok: bool = False
    result_nok: bool = False
    result_valid: bool = False
    alarm_active: bool = False
    heartbeat: bool = False
    packml_state: int = 0
    last_result: PlcResult = PlcResult.NONE
    parts_inspected: int = 0
    ok_count: int = 0
    nok_count: int = 0
    last_cycle_ms: int = 0
    alarm_code: int = 0


@runtime_checkable
class Plc(Device, Protocol):
    """The line PLC as the cell sees it: a snapshot of inputs, a full image of outputs."""

    async def read_inputs(self) -> PlcInputs: ...

    async def write_outputs(self, outputs: PlcOutputs) -> None: ...
