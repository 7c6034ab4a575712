"""The cell's camera twin: :class:`SimCamera` renders the part from where the robot actually is,
under what the screen actually shows, at the moment of the trigger.

It implements :class:`cell.hal.Camera`. The composition root hands it
- a **pose source**: an async callable returning the camera's pose (4x4, mm) in the part frame,
  wired to the robot twin's *actual* TCP pose (the TCP is the camera's optical centre, see
  cell/geometry/layout.py), so a robot error shows in the image;
- a **pattern source**: an async callable returning a :class:`ProjectorView` (the projector's
  image as linear RGB, its brightness and display sequence), wired to the screen twin's actual
  framebuffer (:func:`view_from_framebuffer`);
- optionally a **fixture**: an async callable naming the part now at the station (the PLC line
  twin's, :class:`sim.camera.fixture.LineFixture`); a new part gets a new placement;
- a clock (exposure start and end are on it; no bare sleep) and a seed (sensor noise and part
  placement jitter are reproducible from it).

A capture samples both sources after the trigger, waits the trigger latency and the exposure
on the clock, renders (in the twin's own worker thread, which owns the GL context) and applies
the sensor model of :mod:`sim.camera.sensor`. The projector rides on the tool at
``projector_offset`` from the camera (or stands still at ``projector_pose``). Faults for tests
and the transport twin: see :data:`FAULTS` and docs/camera-twin.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import math
import time
from collections.abc import Awaitable, Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from cell.clock import Clock, MonotonicClock
from cell.hal import (
    CameraSettings,
    DeviceBase,
    DeviceDisconnected,
    DeviceTimeout,
    Frame,
    SettingRefused,
)
from sim.camera.fixture import OnFixture
from sim.camera.mesh_scene import (
    Intrinsics,
    MeshDefect,
    MeshPart,
    MeshScene,
    Projector,
    ScreenSource,
)
from sim.camera.quality import Quality
from sim.camera.sensor import STUDY_EXPOSURE, Sensor
from sim.camera.twin_wiring import (
    DEFAULT_PROJECTOR_OFFSET,
    PatternSource,
    PoseSource,
    ProjectorView,
    Renderer,
    make_renderer,
    placement_at,
    placement_pose,
    tcp_in_part_mm,
    view_from_framebuffer,
)

__all__ = [
    "DEFAULT_PROJECTOR_OFFSET",
    "FAULTS",
    "PatternSource",
    "PoseSource",
    "ProjectorView",
    "Renderer",
    "SimCamera",
    "make_renderer",
    "placement_at",
    "placement_pose",
    "tcp_in_part_mm",
    "view_from_framebuffer",
]

EXPOSURE_RANGE_US = (10.0, 1_000_000.0)
GAIN_RANGE_DB = (0.0, 24.0)
GAIN_STEP_DB = 0.1
PIXEL_FORMATS = ("rgb8", "rgb12", "mono8", "mono12")
# The exposure at which a Lambertian white (albedo 1) facing the projector at the reference
# distance, under a full-white image at full brightness, reaches 80% of full scale: the study's
# a-priori exposure rule (sim.camera.sensor.STUDY_EXPOSURE) put on a time scale.
REFERENCE_EXPOSURE_US = 10_000.0
FAULTS = ("no_frames", "black", "saturated", "stale", "late", "disconnect")
RENDER_HANG_S = 120.0  # a renderer that takes longer has hung (see capture)


def screen_at(
    mount_pose: np.ndarray,
    size_mm: tuple[float, float],
    view: ProjectorView,
    irradiance: float,
    key: str,
) -> ScreenSource:
    """The screen at a light's mount pose (OpenCV axes, z towards the part, the framebuffer's
    columns along x and rows along y as seen from behind): the image reads the right way from
    the part, so the screen frame's x (image right) and y (image up) are -x and -y of the
    mount. A white pixel at full brightness has radiance irradiance / pi (a white screen filling
    a surface's hemisphere would give it the projector's reference irradiance)."""
    pose = np.asarray(mount_pose, dtype=np.float64) @ np.diag([-1.0, -1.0, 1.0, 1.0])
    return ScreenSource(
        pose, size_mm, view.image, irradiance * view.brightness / math.pi, image_key=key
    )


class SimCamera(DeviceBase):
    """A camera twin rendering ``part`` (see the module docstring for the sources).

    ``engine`` "gl" or "numpy", or any object with ``render(scene)``; ``ideal`` turns sensor noise
    off. ``placement_jitter_mm`` / ``_deg`` are the spread of :meth:`new_placement` (golden teach
    with realistic placement); the first placement is exact. ``trigger_latency_s`` is the delay
    from the trigger to the start of the exposure (> 0, so a frame's exposure always starts after
    the call).
    """

    def __init__(
        self,
        part: MeshPart,
        intrinsics: Intrinsics,
        pose_source: PoseSource,
        pattern_source: PatternSource,
        *,
        clock: Clock | None = None,
        seed: int = 0,
        engine: str | Renderer = "gl",
        quality: str | Quality = "standard",
        ideal: bool = False,
        projector_offset: np.ndarray | None = None,
        projector_pose: np.ndarray | None = None,
        projector_throw: float = 1.875,
        screen_size_mm: tuple[float, float] | None = None,
        irradiance: float = 1.0,
        reference_mm: float = 300.0,
        full_well_e: float = 10_000.0,
        read_noise_e: float = 5.0,
        trigger_latency_s: float = 50e-6,
        placement_jitter_mm: float = 0.0,
        placement_jitter_deg: float = 0.0,
        fixture: Callable[[], Awaitable[OnFixture]] | None = None,
        name: str = "sim-camera",
    ) -> None:
        if projector_offset is not None and projector_pose is not None:
            raise ValueError("give the projector an offset from the camera or a fixed pose")
        if not trigger_latency_s > 0:
            raise ValueError("trigger_latency_s must be > 0 (exposure starts after the trigger)")
        self.name = name
        self.part = part
        self.intrinsics = intrinsics
        self._pose_source = pose_source
        self._pattern_source = pattern_source
        self.clock: Clock = clock or MonotonicClock()
        self.seed = seed
        self._engine = engine
        self._quality = quality
        self.ideal = ideal
        self._fixed_projector = projector_pose
        self._projector_offset = (
            DEFAULT_PROJECTOR_OFFSET if projector_offset is None else np.asarray(projector_offset)
        )
        self.projector_throw = projector_throw
        # a pattern screen seen in reflection instead of the projector: at the same mount
        self.screen_size_mm = screen_size_mm
        self.irradiance = irradiance
        self.reference_mm = reference_mm
        self.full_well_e = full_well_e
        self.read_noise_e = read_noise_e
        self.trigger_latency_s = trigger_latency_s
        self.placement_jitter_mm = placement_jitter_mm
        self.placement_jitter_deg = placement_jitter_deg
        self._placement_rng = np.random.default_rng([seed, 1])
        self.placement = np.eye(4)
        self.settings = CameraSettings(exposure_us=REFERENCE_EXPOSURE_US)
        self.faults: dict[str, Any] = {}
        self._renderer: Renderer | None = None
        self._executor: ThreadPoolExecutor | None = None
        self._lock = asyncio.Lock()
        self._sequence = 0
        self._last: Frame | None = None
        self._key_of: tuple[ProjectorView, str] | None = None
        self._connected = False
        self._fixture = fixture
        self._fixture_key: object = object()  # no part seen yet

    # ------------------------------------------------------------------------------ lifecycle

    @property
    def sensor_size_px(self) -> tuple[int, int]:
        return (self.intrinsics.width_px, self.intrinsics.height_px)

    async def connect(self) -> None:
        self.faults.pop("disconnect", None)  # a reconnect ends a dropped link
        if self._connected:
            return
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix=f"{self.name}-render")
        if self._renderer is None:
            self._renderer = (
                make_renderer(self._engine, self._quality)
                if isinstance(self._engine, str)
                else self._engine
            )
            opener = getattr(self._renderer, "open", None)
            if opener is not None:
                await asyncio.get_running_loop().run_in_executor(self._executor, opener)
        self._connected = True

    async def close(self) -> None:
        self._connected = False
        renderer, executor = self._renderer, self._executor
        self._renderer = self._executor = None
        if executor is None:
            return
        closer = getattr(renderer, "close", None)
        if closer is not None:
            with contextlib.suppress(Exception):
                await asyncio.get_running_loop().run_in_executor(executor, closer)
        executor.shutdown(wait=True)

    # ------------------------------------------------------------------------------- settings

    async def configure(self, settings: CameraSettings) -> CameraSettings:
        """Validate every setting, then take them all; returns the read-back (exposure rounded
        to 1 us, gain to 0.1 dB). Raises :class:`SettingRefused` naming the setting."""
        self._check_link()
        cur = self.settings
        lo, hi = EXPOSURE_RANGE_US
        if not (math.isfinite(settings.exposure_us) and lo <= settings.exposure_us <= hi):
            raise SettingRefused(self.name, "exposure_us", settings.exposure_us, cur.exposure_us)
        glo, ghi = GAIN_RANGE_DB
        if not (math.isfinite(settings.gain_db) and glo <= settings.gain_db <= ghi):
            raise SettingRefused(self.name, "gain_db", settings.gain_db, cur.gain_db)
        if settings.roi is not None and not settings.roi.fits(*self.sensor_size_px):
            raise SettingRefused(self.name, "roi", settings.roi, cur.roi)
        if settings.pixel_format not in PIXEL_FORMATS:
            raise SettingRefused(self.name, "pixel_format", settings.pixel_format, cur.pixel_format)
        self.settings = CameraSettings(
            exposure_us=float(round(settings.exposure_us)),
            gain_db=round(round(settings.gain_db / GAIN_STEP_DB) * GAIN_STEP_DB, 6),
            roi=settings.roi,
            pixel_format=settings.pixel_format,
        )
        return self.settings

    # ------------------------------------------------------------------------- part, placement

    def set_part(self, part: MeshPart, new_placement: bool = False) -> None:
        """The part now in the fixture (e.g. the PLC twin's next part, with its defects)."""
        self.part = part
        if new_placement:
            self.new_placement()

    def new_placement(self, at: tuple[float, float, float] | None = None) -> np.ndarray:
        """Draw the next seeded placement error (the part was taken out and put back), or put
        the part at ``at`` = (dx [mm], dy [mm], yaw [deg]), as a designed teach does."""
        if at is not None:
            self.placement = placement_at(*at)
        else:
            self.placement = placement_pose(
                self._placement_rng, self.placement_jitter_mm, self.placement_jitter_deg
            )
        return self.placement

    def scene(self, camera_pose: np.ndarray, view: ProjectorView) -> MeshScene:
        """The scene a capture renders: the part's placement error moves the devices the
        other way (rendering happens in the part's own frame)."""
        inv = np.linalg.inv(self.placement)
        cam = inv @ np.asarray(camera_pose, dtype=np.float64)
        if self._fixed_projector is not None:
            proj_pose = inv @ np.asarray(self._fixed_projector, dtype=np.float64)
        else:
            proj_pose = cam @ self._projector_offset
        s = self.settings
        intr = self.intrinsics
        if s.roi is not None:  # render just the region: the same camera, shifted centre
            r = s.roi
            intr = Intrinsics(
                r.width_px, r.height_px, intr.focal_px, intr.cx_px - r.x_px, intr.cy_px - r.y_px
            )
        exposure = STUDY_EXPOSURE * s.exposure_us / REFERENCE_EXPOSURE_US
        if self.screen_size_mm is not None:
            return MeshScene(
                self.part, intr, cam, None, self.irradiance, exposure, self.reference_mm,
                screen=screen_at(proj_pose, self.screen_size_mm, view, self.irradiance,
                                 view.key or self._view_key(view)),
            )  # fmt: skip
        projector = Projector(
            proj_pose,
            view.image,
            self.projector_throw,
            view.brightness,
            sequence=view.sequence,
            image_key=view.key or self._view_key(view),
        )
        return MeshScene(
            self.part, intr, cam, projector, self.irradiance, exposure, self.reference_mm
        )

    def _view_key(self, view: ProjectorView) -> str:
        """The hash of a view's image, computed once per view object the source hands out."""
        if self._key_of is not None and self._key_of[0] is view:
            return self._key_of[1]
        key = hashlib.sha256(np.ascontiguousarray(view.image).tobytes()).hexdigest()[:16]
        self._key_of = (view, key)
        return key

    # -------------------------------------------------------------------------------- capture

    def _check_link(self) -> None:
        if not self._connected or "disconnect" in self.faults:
            raise DeviceDisconnected(self.name, "not connected (call connect)")

    def _sensor(self, sequence: int) -> Sensor:
        bits = 12 if self.settings.pixel_format.endswith("12") else 8
        gain = 10 ** (self.settings.gain_db / 20)
        # gain lowers the electrons needed for full scale; read noise is before the gain
        seed = int(np.random.SeedSequence([self.seed, 2, sequence]).generate_state(1)[0])
        return Sensor(bits, self.ideal, self.full_well_e / gain, self.read_noise_e, seed)

    async def capture(self, timeout_s: float = 5.0) -> Frame:
        """Trigger now; the exposure starts ``trigger_latency_s`` later, the pose and pattern
        are read after the trigger, and the frame arrives after the exposure and the render."""
        async with self._lock:
            self._check_link()
            trigger_s = self.clock.now_s()
            if "no_frames" in self.faults:
                await self.clock.sleep(timeout_s)
                raise DeviceTimeout(self.name, f"no frame within {timeout_s} s of the trigger")
            if "stale" in self.faults and self._last is not None:
                return self._last  # the previous frame again: consumers must refuse it
            start_s = trigger_s + self.trigger_latency_s
            if self._fixture is not None:
                await self._follow_fixture()
            pose = await self._pose_source()
            view = await self._pattern_source()
            scene = self.scene(pose, view)
            exposure_s = self.settings.exposure_us * 1e-6
            await self.clock.sleep(self.trigger_latency_s + exposure_s)
            t0 = time.perf_counter()
            # The render is the simulation's cost, not the camera's latency (a real camera's
            # frame comes after its exposure whatever the host is doing): a busy host must not
            # make the twin miss its deadline (issue 19 s2). RENDER_HANG_S only guards a hung
            # renderer; the camera's own lateness is the ``late`` and ``no_frames`` faults.
            try:
                signal = await asyncio.wait_for(self._render(scene), RENDER_HANG_S)
            except TimeoutError:
                raise DeviceTimeout(self.name, f"render hung for {RENDER_HANG_S} s") from None
            render_s = time.perf_counter() - t0
            late = float(self.faults.get("late", 0.0))
            if late > 0:
                await self.clock.sleep(late)
            self._sequence += 1
            image = self._expose(signal, self._sequence)
            frame = Frame(
                image=image,
                exposure_start_s=start_s,
                settings=self.settings,
                sequence=self._sequence,
                metadata={
                    "trigger_s": trigger_s,
                    "camera_pose_part_mm": np.asarray(pose, dtype=np.float64).tolist(),
                    "placement_part_mm": self.placement.tolist(),
                    "projector_pose_part_mm": (scene.screen or scene.the_projector()).pose.tolist(),
                    "display_sequence": view.sequence,
                    "brightness": view.brightness,
                    "scene_hash": scene.scene_hash(),
                    "part": self.part.name,
                    "defects": len(self.part.defects),
                    "render_s": render_s,
                    "faults": sorted(self.faults),
                },
            )
            self._last = frame
            return frame

    async def _follow_fixture(self) -> None:
        """Put the part now at the station on the fixture (a new placement per part)."""
        assert self._fixture is not None
        on = await self._fixture()
        if on.key != self._fixture_key:
            self._fixture_key = on.key
            self.set_part(on.part)
            self.new_placement(on.placement)

    async def _render(self, scene: MeshScene) -> np.ndarray:
        renderer, executor = self._renderer, self._executor
        if renderer is None or executor is None:
            raise DeviceDisconnected(self.name, "closed during the capture")
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(executor, renderer.render, scene)

    def _expose(self, signal: np.ndarray, sequence: int) -> np.ndarray:
        if self.settings.pixel_format.startswith("mono"):
            # a panchromatic sensor with a flat response over the three bands
            signal = signal.mean(axis=-1)
        sensor = self._sensor(sequence)
        # the faults are a stuck read-out: exactly 0 or exactly full scale, no noise
        if "black" in self.faults:
            return np.zeros(signal.shape, sensor.dtype)
        if "saturated" in self.faults:
            return np.full(signal.shape, sensor.max_dn, sensor.dtype)
        return sensor.expose(signal * 10 ** (self.settings.gain_db / 20))

    # --------------------------------------------------------------------- fault injection

    def inject(self, fault: str, **args: Any) -> None:
        """Turn on one of :data:`FAULTS` (``late`` takes ``late_s``)."""
        if fault not in FAULTS:
            raise ValueError(f"unknown camera fault {fault!r}; known: {', '.join(FAULTS)}")
        self.faults[fault] = float(args.get("late_s", 1.0)) if fault == "late" else True

    def clear_faults(self) -> None:
        self.faults.clear()

    def status(self) -> dict[str, Any]:
        s = self.settings
        return {
            "name": self.name,
            "connected": self._connected,
            "sensor_size_px": list(self.sensor_size_px),
            "settings": {**asdict(replace(s, roi=None)), "roi": asdict(s.roi) if s.roi else None},
            "part": self.part.name,
            "defects": len(self.part.defects),
            "placement_part_mm": self.placement.tolist(),
            "faults": dict(self.faults),
            "frames": self._sequence,
        }

    def handlers(self) -> Mapping[str, Callable[[dict[str, Any]], dict[str, Any]]]:
        """Control-port commands (sim.control.ControlServer); docs/camera-twin.md lists them."""

        def fault(req: dict[str, Any]) -> dict[str, Any]:
            self.inject(str(req["name"]), **{k: v for k, v in req.items() if k != "name"})
            return {"faults": dict(self.faults)}

        def clear(_: dict[str, Any]) -> dict[str, Any]:
            self.clear_faults()
            return {"faults": {}}

        def defects(req: dict[str, Any]) -> dict[str, Any]:
            items = tuple(
                MeshDefect(
                    d["kind"],
                    tuple(d["centre_mm"]),
                    int(d["face"]),
                    float(d.get("size_mm", 0.6)),
                    tuple(d.get("direction", (0.0, 1.0, 0.0))),
                )
                for d in req.get("defects", [])
            )
            self.set_part(self.part.with_defects(items), bool(req.get("new_placement", False)))
            return {"defects": len(items), "placement_part_mm": self.placement.tolist()}

        def placement(_: dict[str, Any]) -> dict[str, Any]:
            return {"placement_part_mm": self.new_placement().tolist()}

        def status(_: dict[str, Any]) -> dict[str, Any]:
            return self.status()

        return {
            "status": status,
            "fault": fault,
            "clear_faults": clear,
            "defects": defects,
            "placement": placement,
        }
