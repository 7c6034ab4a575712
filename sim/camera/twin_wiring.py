"""What the camera twin is wired to (the frames and the projector mount are the cell's, in
:mod:`cell.geometry.frames`; re-exported here): the projector view, the robot's TCP pose in the part frame,
the projector's mount on the tool, the part's placement error, the renderer by name.

Re-exported by :mod:`sim.camera.twin`; the composition root and the stream twin build a
:class:`sim.camera.twin.SimCamera`'s sources from these.
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cell.geometry.frames import DEFAULT_PROJECTOR_OFFSET, projector_offset, tcp_in_part_mm
from sim.camera.mesh_scene import MeshScene
from sim.camera.quality import Quality

__all__ = ["DEFAULT_PROJECTOR_OFFSET", "projector_offset", "tcp_in_part_mm"]


@dataclass(frozen=True)
class ProjectorView:
    """What the projector casts now: linear RGB (H, W, 3) in [0, 1], brightness 0..1."""

    image: np.ndarray
    brightness: float = 1.0
    sequence: int = 0
    key: str | None = None  # the image's identity if the source knows it (saves hashing it)


def view_from_framebuffer(
    framebuffer: np.ndarray, brightness_pct: float, sequence: int = 0, key: str | None = None
) -> ProjectorView:
    """The screen twin's framebuffer (uint8, linear code values; sim/screen/firmware.py emits
    ``framebuffer / 255 x brightness``) as a projector view. ``key`` names the content if the
    caller knows it (the screen's display sequence, the image CRC)."""
    fb = np.asarray(framebuffer)
    if fb.ndim == 2:
        fb = np.repeat(fb[..., None], 3, axis=-1)
    return ProjectorView(fb.astype(np.float32) / 255.0, brightness_pct / 100.0, sequence, key)


PoseSource = Callable[[], Awaitable[np.ndarray]]
PatternSource = Callable[[], Awaitable[ProjectorView]]


class Renderer(Protocol):
    def render(self, scene: MeshScene) -> np.ndarray: ...


def make_renderer(engine: str, quality: str | Quality) -> Renderer:
    """ "gl" (:class:`sim.camera.mesh_renderer.MeshRenderer`) or "numpy" (the reference)."""
    if engine == "gl":
        from sim.camera.mesh_renderer import MeshRenderer

        return MeshRenderer(quality)
    if engine == "numpy":
        from sim.camera.mesh_reference import NumpyMeshRenderer

        return NumpyMeshRenderer(quality)
    raise ValueError(f"unknown camera-twin engine {engine!r}; expected 'gl' or 'numpy'")


def placement_pose(rng: np.random.Generator, sigma_mm: float, sigma_deg: float) -> np.ndarray:
    """A random placement error of the part on its fixture: in-plane shift (x, y) and yaw about
    the part's z, each Gaussian with the given standard deviation."""
    dx, dy = rng.normal(0.0, sigma_mm, 2) if sigma_mm > 0 else (0.0, 0.0)
    yaw_deg = rng.normal(0.0, sigma_deg) if sigma_deg > 0 else 0.0
    return placement_at(float(dx), float(dy), float(yaw_deg))


def tolerance_design(n: int, sigma_mm: float, sigma_deg: float, k: float = 2.5) -> np.ndarray:
    """n placements (dx, dy [mm], yaw [deg]) spread evenly over the tolerance box +-k sigma: a
    Halton sequence in bases 2, 3, 5. For teaching: a variation model taught from random
    placements misses the tail where glints switch on; one taught over the tolerance covers it
    (docs/shift.md)."""

    def halton(i: int, base: int) -> float:
        f, r = 1.0, 0.0
        while i > 0:
            f /= base
            r += f * (i % base)
            i //= base
        return r

    u = np.array([[halton(i + 1, b) for b in (2, 3, 5)] for i in range(n)])
    scale = np.array([sigma_mm, sigma_mm, sigma_deg]) * k
    return (2.0 * u - 1.0) * scale


def placement_at(dx_mm: float, dy_mm: float, yaw_deg: float) -> np.ndarray:
    """The placement pose of an in-plane shift and a yaw about the part's z."""
    dx, dy, yaw = dx_mm, dy_mm, math.radians(yaw_deg)
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[0, 3], t[1, 3] = dx, dy
    return t
