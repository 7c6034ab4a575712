"""Where the camera twin on its transport gets the world from: the robot twin's actual TCP pose
(over RTDE, as any RTDE client reads it) and the screen twin's actual framebuffer (over its
control port). Both are the :class:`sim.camera.twin.SimCamera` source callables.

The blocking ur-rtde client runs in one worker thread of its own; a lost robot link raises
:class:`cell.hal.DeviceDisconnected` for that frame and is reopened on the next one.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from cell.geometry.layout import DEFAULT_LAYOUT, CellLayout
from cell.hal import DeviceDisconnected
from sim.camera.mesh_scene import look_at
from sim.camera.twin import ProjectorView, tcp_in_part_mm, view_from_framebuffer
from sim.control import request


def fixed_pose(standoff_mm: float = 300.0) -> Any:
    """A pose source for a camera without a robot: straight above the part's centre."""
    pose = look_at((0.0, 0.0, standoff_mm), (0.0, 0.0, 0.0))

    async def source() -> np.ndarray:
        return pose

    return source


def uniform_light(size_px: int = 64, brightness: float = 1.0) -> Any:
    """A pattern source for a camera without a screen: full white."""
    view = ProjectorView(np.ones((size_px, size_px, 3), np.float32), brightness, 0, "uniform")

    async def source() -> ProjectorView:
        return view

    return source


class RtdePoseSource:
    """The robot twin's actual TCP pose, read over RTDE, as the camera's pose in the part frame."""

    def __init__(self, host: str, layout: CellLayout = DEFAULT_LAYOUT, timeout_s: float = 5.0):
        self.host = host
        self.layout = layout
        self.timeout_s = timeout_s
        self._receive: Any = None
        self._executor: ThreadPoolExecutor | None = None

    def _read(self) -> list[float]:
        if self._receive is None:
            import rtde_receive  # only a camera wired to a robot needs ur-rtde

            self._receive = rtde_receive.RTDEReceiveInterface(self.host)
        if not self._receive.isConnected():
            self._drop()
            raise ConnectionError("RTDE link down")
        return list(self._receive.getActualTCPPose())

    def _drop(self) -> None:
        receive, self._receive = self._receive, None
        if receive is not None:
            with contextlib.suppress(Exception):
                receive.disconnect()

    async def __call__(self) -> np.ndarray:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="camera-rtde")
        loop = asyncio.get_running_loop()
        try:
            tcp = await asyncio.wait_for(
                loop.run_in_executor(self._executor, self._read), self.timeout_s
            )
        except (RuntimeError, ConnectionError, OSError, TimeoutError) as exc:
            await loop.run_in_executor(self._executor, self._drop)
            raise DeviceDisconnected(f"robot {self.host}", f"no actual TCP pose: {exc}") from exc
        return tcp_in_part_mm(tcp, self.layout.part_centre_base_m, self.layout.part_yaw_rad)

    async def close(self) -> None:
        executor, self._executor = self._executor, None
        if executor is not None:
            await asyncio.get_running_loop().run_in_executor(executor, self._drop)
            executor.shutdown(wait=False)


class ScreenPatternSource:
    """The screen twin's framebuffer and brightness, read over its control port (``display``,
    then ``frame`` to a .npy file only when the display sequence changed)."""

    def __init__(self, control: str, timeout_s: float = 5.0) -> None:
        self.control = control
        self.timeout_s = timeout_s
        self._dir: str | None = None
        self._view: ProjectorView | None = None

    async def __call__(self) -> ProjectorView:
        try:
            info = await request(self.control, "display", timeout_s=self.timeout_s)
            if not info.get("ok"):
                raise OSError(info.get("error", "display refused"))
            state = info["display"]
            seq, brightness = int(state["sequence"]), float(state["brightness_pct"])
            view = self._view
            if view is None or view.sequence != seq:
                if self._dir is None:
                    self._dir = tempfile.mkdtemp(prefix="camera-twin-screen-")
                path = os.path.join(self._dir, "frame.npy")
                got = await request(self.control, "frame", timeout_s=self.timeout_s, path=path)
                if not got.get("ok"):
                    raise OSError(got.get("error", "frame refused"))
                fb = await asyncio.to_thread(np.load, path)
                view = view_from_framebuffer(fb, brightness, seq, f"screen-{seq}")
            elif view.brightness != brightness / 100.0:
                view = ProjectorView(view.image, brightness / 100.0, seq, view.key)
            self._view = view
            return view
        except (OSError, TimeoutError, ValueError, KeyError) as exc:
            raise DeviceDisconnected(f"screen {self.control}", f"no display: {exc}") from exc

    async def close(self) -> None:
        folder, self._dir = self._dir, None
        if folder is not None:
            await asyncio.to_thread(shutil.rmtree, folder, True)
