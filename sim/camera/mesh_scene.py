"""The description of one cell view: a mesh part under the projector (or a pattern screen seen in
reflection), seen by the camera.

Everything that decides an image of the cell camera twin is in one frozen, JSON-serialisable
:class:`MeshScene`, so the GL renderer and the numpy reference render the same thing, the twin
can hash it into a frame's metadata, and a frame can be re-rendered later from its scene.

Frames and conventions (docs/camera-twin.md has the details):
- The **part frame** is the mesh's own frame, in millimetres. All poses here are 4x4 rigid
  transforms *from* a device frame *to* the part frame (``pose @ [x, y, z, 1]`` of a point in
  the device frame gives it in the part frame).
- The **camera frame** and the **projector frame** follow OpenCV: x right, y down, z forward
  (along the optical axis); image pixel (col, row) has its centre at (col + 0.5, row + 0.5) with
  the origin at the top-left corner, and ``u = f x / z + cx``, ``v = f y / z + cy``.
- The projector is a pinhole too: its image (linear RGB, row 0 at the top) is cast along its
  rays; the irradiance on a surface facing it at ``reference_mm`` is ``irradiance x brightness x
  image value``, falling off with the inverse square of the distance, times cos(incidence).
- Or the light is a pattern screen seen in reflection (:class:`sim.screen_reflection.ScreenSource`:
  its pose, size, image and the radiance of a white pixel, ``screen``); a scene has one source,
  the projector or the screen. A projector scene serialises and hashes exactly as before the
  screen existed (no ``screen`` key).
- The part and its defects are in :mod:`sim.camera.mesh_part` (re-exported here).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from sim.camera.mesh_part import (
    MESH_DEFECT_KINDS,
    SAME_SURFACE_COS,
    SAME_SURFACE_MM,
    MeshDefect,
    MeshDefectKind,
    MeshPart,
    _decode,
    _encode,
    _readonly,
    defect_frame,
    defect_table,
    load_part,
    plate_defect,
    plate_part,
)
from sim.screen_reflection import ScreenSource

__all__ = [
    "MESH_DEFECT_KINDS",
    "SAME_SURFACE_COS",
    "SAME_SURFACE_MM",
    "Intrinsics",
    "MeshDefect",
    "MeshDefectKind",
    "MeshPart",
    "MeshScene",
    "Projector",
    "ScreenSource",
    "defect_frame",
    "defect_table",
    "load_part",
    "look_at",
    "plate_defect",
    "plate_part",
    "uniform_image",
]


def _check_pose(pose: np.ndarray, what: str) -> None:
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"{what}: a pose is a finite 4x4 matrix, got shape {pose.shape}")
    r = pose[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError(f"{what}: the rotation part is not a proper rotation")
    if not np.allclose(pose[3], [0, 0, 0, 1]):
        raise ValueError(f"{what}: last row must be [0, 0, 0, 1]")


def look_at(eye_mm: Any, target_mm: Any, up: Any = (0.0, 1.0, 0.0)) -> np.ndarray:
    """A device pose (OpenCV axes: z from ``eye`` towards ``target``, y down in the image) in the
    part frame. ``up`` is the part-frame direction that appears towards the top of the image
    (the default +y, as the study's plate is drawn from a camera above it)."""
    eye = np.asarray(eye_mm, dtype=np.float64)
    z = np.asarray(target_mm, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:  # looking along up: any perpendicular will do
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, eye
    return pose


# -------------------------------------------------------------------------- camera, projector


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera: sensor size, focal length and principal point in pixels (OpenCV)."""

    width_px: int
    height_px: int
    focal_px: float
    cx_px: float
    cy_px: float

    def __post_init__(self) -> None:
        if self.width_px < 1 or self.height_px < 1 or not self.focal_px > 0:
            raise ValueError(f"intrinsics: size and focal length must be positive, got {self}")

    @staticmethod
    def from_fov(width_px: int, height_px: int, hfov_deg: float) -> Intrinsics:
        """Centred principal point, horizontal field of view ``hfov_deg``."""
        f = width_px / 2 / math.tan(math.radians(hfov_deg) / 2)
        return Intrinsics(width_px, height_px, f, width_px / 2, height_px / 2)

    def matrix(self) -> np.ndarray:
        return np.array(
            [[self.focal_px, 0, self.cx_px], [0, self.focal_px, self.cy_px], [0, 0, 1.0]]
        )

    def scaled(self, factor: int) -> Intrinsics:
        """The same camera sampled ``factor`` times finer per axis (supersampling)."""
        return Intrinsics(
            self.width_px * factor,
            self.height_px * factor,
            self.focal_px * factor,
            self.cx_px * factor,
            self.cy_px * factor,
        )


@dataclass(frozen=True, eq=False)
class Projector:
    """The projector: its pose in the part frame, its optics and the image it shows.

    ``image`` is linear RGB float (H, W, 3) in [0, 1] at the projector's resolution (row 0 at the
    top); ``throw`` is the throw ratio (distance / projected image width), so the focal length is
    ``throw x width`` pixels with a centred principal point unless ``cx_px``/``cy_px`` are given.
    ``brightness`` (0..1) scales the whole image, as the screen's brightness setting does.
    """

    pose: np.ndarray
    image: np.ndarray
    throw: float = 2.0
    brightness: float = 1.0
    cx_px: float | None = None
    cy_px: float | None = None
    sequence: int = 0
    image_key: str | None = None

    def __post_init__(self) -> None:
        pose = _readonly(self.pose)
        _check_pose(pose, "projector pose")
        img = np.asarray(self.image, dtype=np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        if img.ndim != 3 or img.shape[2] != 3 or not np.all(np.isfinite(img)):
            raise ValueError(f"projector image must be finite (H, W, 3), got {img.shape}")
        img = np.clip(img, 0, None)
        img.setflags(write=False)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "image", img)
        if not self.throw > 0 or not self.brightness >= 0:
            raise ValueError(f"projector throw > 0 and brightness >= 0 expected: {self.throw}")

    @property
    def intrinsics(self) -> Intrinsics:
        h, w = self.image.shape[:2]
        cx = w / 2 if self.cx_px is None else self.cx_px
        cy = h / 2 if self.cy_px is None else self.cy_px
        return Intrinsics(w, h, self.throw * w, cx, cy)

    def image_hash(self) -> str:
        """The image's identity: ``image_key`` when the caller knows it (e.g. the screen's
        display sequence and CRC), else a hash of the pixels, computed once (a 1080p float
        image takes tens of milliseconds to hash)."""
        if self.image_key is not None:
            return self.image_key
        cached = self.__dict__.get("_image_hash")
        if cached is None:
            cached = hashlib.sha256(self.image.tobytes()).hexdigest()[:16]
            object.__setattr__(self, "_image_hash", cached)
        return cached


def uniform_image(width_px: int = 64, height_px: int = 64, value: float = 1.0) -> np.ndarray:
    return np.full((height_px, width_px, 3), value, dtype=np.float32)


@dataclass(frozen=True, eq=False)
class MeshScene:
    """One view of the cell: part, camera (intrinsics + pose), one light, exposure.

    The light is ``projector`` or ``screen`` (exactly one). ``irradiance`` is the irradiance
    [sensor units before exposure] on a surface facing the projector at ``reference_mm`` under a
    full-white image at full brightness (projector only; a screen carries its own radiance);
    ``exposure`` scales radiance to sensor full scale (1.0 = saturation), as in
    :class:`sim.camera.scene.Scene`.
    """

    part: MeshPart
    intrinsics: Intrinsics
    camera_pose: np.ndarray
    projector: Projector | None
    irradiance: float = 1.0
    exposure: float = 1.0
    reference_mm: float = 300.0
    g: Literal["v-cavity", "smith"] = "v-cavity"
    extra: dict[str, Any] = field(default_factory=dict)
    screen: ScreenSource | None = None

    def __post_init__(self) -> None:
        pose = _readonly(self.camera_pose)
        _check_pose(pose, "camera pose")
        object.__setattr__(self, "camera_pose", pose)
        if not self.reference_mm > 0 or self.irradiance < 0 or self.exposure < 0:
            raise ValueError("irradiance, exposure >= 0 and reference_mm > 0 expected")
        if (self.projector is None) == (self.screen is None):
            raise ValueError("a mesh scene has one light: a projector or a screen")

    @property
    def lit_by_screen(self) -> bool:
        return self.screen is not None

    def the_projector(self) -> Projector:
        """The projector (a ValueError for a screen-lit scene)."""
        if self.projector is None:
            raise ValueError("this scene is lit by a screen, not a projector")
        return self.projector

    def with_(self, **changes: Any) -> MeshScene:
        return replace(self, **changes)

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-ready; ``arrays=False`` puts hashes in place of the mesh and the image."""
        p = self.projector
        d: dict[str, Any] = {
            "part": self.part.to_dict(arrays),
            "intrinsics": self.intrinsics.__dict__,
            "camera_pose": self.camera_pose.tolist(),
            "projector": None
            if p is None
            else {
                "pose": p.pose.tolist(),
                "image": _encode(p.image) if arrays else p.image_hash(),
                "throw": p.throw,
                "brightness": p.brightness,
                "cx_px": p.cx_px,
                "cy_px": p.cy_px,
                "sequence": p.sequence,
                "image_key": p.image_key,
            },
            "irradiance": self.irradiance,
            "exposure": self.exposure,
            "reference_mm": self.reference_mm,
            "g": self.g,
            "extra": self.extra,
        }
        s = self.screen
        if s is not None:  # absent for a projector scene: its hash stays what it was
            d["screen"] = {
                "pose": s.pose.tolist(),
                "size_mm": list(s.size_mm),
                "image": _encode(s.image) if arrays else s.image_hash(),
                "radiance": s.radiance,
                "image_key": s.image_key,
            }
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> MeshScene:
        projector = None
        if d.get("projector") is not None:
            p = dict(d["projector"])
            p["pose"] = np.array(p["pose"])
            p["image"] = _decode(p["image"])
            projector = Projector(**p)
        screen = None
        if d.get("screen") is not None:
            s = d["screen"]
            screen = ScreenSource(
                pose=np.array(s["pose"]),
                size_mm=(float(s["size_mm"][0]), float(s["size_mm"][1])),
                image=_decode(s["image"]),
                radiance=float(s["radiance"]),
                image_key=s.get("image_key"),
            )
        return MeshScene(
            part=MeshPart.from_dict(d["part"]),
            intrinsics=Intrinsics(**d["intrinsics"]),
            camera_pose=np.array(d["camera_pose"]),
            projector=projector,
            irradiance=float(d["irradiance"]),
            exposure=float(d["exposure"]),
            reference_mm=float(d["reference_mm"]),
            g=d["g"],
            extra=dict(d.get("extra", {})),
            screen=screen,
        )

    @staticmethod
    def from_json(text: str) -> MeshScene:
        return MeshScene.from_dict(json.loads(text))

    def scene_hash(self) -> str:
        """A short hash of everything that decides the image (for a frame's metadata); the
        mesh and the projector image enter through their own hashes, so it stays cheap."""
        d = self.to_dict(arrays=False)
        for light in ("projector", "screen"):
            if d.get(light) is not None:
                d[light].pop("image_key", None)
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
