"""The description of one cell view: a mesh part under the projector, seen by the camera.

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
- Defects sit on the mesh surface (:class:`MeshDefect`): a centre point, the face it lies on, a
  size and, for a crack, a direction in the surface. Their profiles are those of the study's
  plate (camera_common.md) evaluated in the defect's tangent frame; the renderer perturbs the
  normal analytically (no displacement: see docs/camera-twin.md for what that omits).
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np
import trimesh

from sim.camera import plate
from sim.camera.scene import MATERIALS, Material

MeshDefectKind = Literal["crater", "crack", "colour"]
MESH_DEFECT_KINDS: tuple[MeshDefectKind, ...] = ("crater", "crack", "colour")

# A defect applies only to surface whose normal is within this angle's cosine of the defect's
# face normal, so a crater near an edge does not bleed around onto the neighbouring face.
SAME_SURFACE_COS = 0.9
# ... and within this distance of the defect's tangent plane [mm].
SAME_SURFACE_MM = 0.05


# ------------------------------------------------------------------------------ arrays in JSON


def _encode(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a)
    return {
        "dtype": str(a.dtype),
        "shape": list(a.shape),
        "b64": base64.b64encode(a.tobytes()).decode(),
    }


def _decode(d: dict[str, Any]) -> np.ndarray:
    raw = base64.b64decode(d["b64"])
    return np.frombuffer(raw, dtype=np.dtype(d["dtype"])).reshape(d["shape"]).copy()


def _readonly(a: Any, dtype: Any = np.float64) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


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


# ---------------------------------------------------------------------------------- the parts


@dataclass(frozen=True)
class MeshDefect:
    """One defect on the mesh surface.

    ``centre_mm`` is a point on face ``face`` (part frame); ``size_mm`` is a crater's diameter, a
    crack's length or a colour patch's side; ``direction`` is the crack's direction (projected
    into the surface; for a colour patch, the direction of one side; ignored for a crater).
    """

    kind: MeshDefectKind
    centre_mm: tuple[float, float, float]
    face: int
    size_mm: float = 0.6
    direction: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in MESH_DEFECT_KINDS:
            raise ValueError(f"defect kind {self.kind!r}: expected one of {MESH_DEFECT_KINDS}")
        if not self.size_mm > 0:
            raise ValueError(f"defect size_mm must be > 0, got {self.size_mm}")

    def area_mm2(self) -> float:
        """The defect's area as the study counts it (crater disc, crack size x width, patch)."""
        return plate.defect_area_mm2(self.kind, self.size_mm)


@dataclass(frozen=True, eq=False)
class MeshPart:
    """A part: a triangle mesh in mm (part frame), its material and its defects.

    ``smooth`` interpolates vertex normals over faces (curved parts); otherwise each face is flat.
    """

    name: str
    vertices_mm: np.ndarray
    faces: np.ndarray
    material: Material
    defects: tuple[MeshDefect, ...] = ()
    smooth: bool = False

    def __post_init__(self) -> None:
        v = _readonly(self.vertices_mm, np.float64)
        f = _readonly(self.faces, np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ValueError(f"part {self.name!r}: vertices (N, 3) and faces (M, 3) expected")
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"part {self.name!r}: a face indexes a vertex that does not exist")
        object.__setattr__(self, "vertices_mm", v)
        object.__setattr__(self, "faces", f)
        for d in self.defects:
            if not 0 <= d.face < len(f):
                raise ValueError(f"part {self.name!r}: defect on face {d.face}, mesh has {len(f)}")

    @staticmethod
    def from_trimesh(
        name: str,
        mesh: trimesh.Trimesh,
        material: Material,
        defects: tuple[MeshDefect, ...] = (),
        smooth: bool = False,
    ) -> MeshPart:
        return MeshPart(name, mesh.vertices, mesh.faces, material, tuple(defects), smooth)

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices_mm, self.faces, process=False)

    def with_defects(self, defects: tuple[MeshDefect, ...] | list[MeshDefect]) -> MeshPart:
        return MeshPart(
            self.name, self.vertices_mm, self.faces, self.material, tuple(defects), self.smooth
        )

    def mesh_hash(self) -> str:
        h = hashlib.sha256()
        h.update(self.vertices_mm.tobytes())
        h.update(self.faces.tobytes())
        return h.hexdigest()[:16]

    def defect_at(
        self,
        kind: MeshDefectKind,
        point_mm: Any,
        size_mm: float = 0.6,
        direction: Any = (0.0, 1.0, 0.0),
    ) -> MeshDefect:
        """A defect at the surface point nearest ``point_mm`` (snapped onto the mesh)."""
        closest, _, face = trimesh.proximity.closest_point(self.mesh, [point_mm])
        c = tuple(float(x) for x in closest[0])
        d = tuple(float(x) for x in direction)
        return MeshDefect(kind, (c[0], c[1], c[2]), int(face[0]), size_mm, (d[0], d[1], d[2]))

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-ready; ``arrays=False`` puts the mesh's hash in place of its arrays."""
        geometry = (
            {"vertices_mm": _encode(self.vertices_mm), "faces": _encode(self.faces)}
            if arrays
            else {"mesh_hash": self.mesh_hash()}
        )
        return {
            "name": self.name,
            **geometry,
            "material": self.material.__dict__,
            "defects": [d.__dict__ for d in self.defects],
            "smooth": self.smooth,
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> MeshPart:
        defects = tuple(
            MeshDefect(
                x["kind"],
                tuple(x["centre_mm"]),
                int(x["face"]),
                float(x["size_mm"]),
                tuple(x["direction"]),
            )
            for x in d["defects"]
        )
        return MeshPart(
            d["name"],
            _decode(d["vertices_mm"]),
            _decode(d["faces"]),
            Material(**d["material"]),
            defects,
            bool(d["smooth"]),
        )


def plate_part(
    material: Material | str = "metal",
    side_mm: float = 12.0,
    thickness_mm: float = 1.0,
    defects: tuple[MeshDefect, ...] = (),
) -> MeshPart:
    """The study's 12 mm plate as a thin box: top face z = 0 (normal +z), centred at the origin.

    Faces 0 and 1 are the top face (tests rely on it), so a defect on the top is on face 0 or 1.
    """
    mat = MATERIALS[material] if isinstance(material, str) else material
    h = side_mm / 2
    t = -thickness_mm
    v = np.array(
        [
            [-h, -h, 0],
            [h, -h, 0],
            [h, h, 0],
            [-h, h, 0],
            [-h, -h, t],
            [h, -h, t],
            [h, h, t],
            [-h, h, t],
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 1, 2], [0, 2, 3],  # top (+z)
            [4, 6, 5], [4, 7, 6],  # bottom
            [0, 4, 5], [0, 5, 1],  # -y
            [1, 5, 6], [1, 6, 2],  # +x
            [2, 6, 7], [2, 7, 3],  # +y
            [3, 7, 4], [3, 4, 0],  # -x
        ]
    )  # fmt: skip
    return MeshPart(f"plate-{mat.name}", v, f, mat, tuple(defects))


def plate_defect(
    kind: MeshDefectKind, x_mm: float, y_mm: float, size_mm: float = 0.6
) -> MeshDefect:
    """A defect on the plate's top face at (x, y); cracks run along y as on the study's plate."""
    face = 0 if x_mm - y_mm >= 0 else 1  # the top face's diagonal runs from (-h, -h) to (h, h)
    return MeshDefect(kind, (x_mm, y_mm, 0.0), face, size_mm, (0.0, 1.0, 0.0))


def load_part(
    path: str, material: Material | str = "metal", name: str | None = None, smooth: bool = True
) -> MeshPart:
    """A part from a mesh file trimesh reads (STL, OBJ, PLY, GLB), in mm."""
    mat = MATERIALS[material] if isinstance(material, str) else material
    loaded = trimesh.load(path, force="mesh")
    if not isinstance(loaded, trimesh.Trimesh):
        raise ValueError(f"{path}: not a single triangle mesh")
    return MeshPart.from_trimesh(name or loaded.metadata.get("name", path), loaded, mat, (), smooth)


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
    """One view of the cell: part, camera (intrinsics + pose), projector, exposure.

    ``irradiance`` is the irradiance [sensor units before exposure] on a surface facing the
    projector at ``reference_mm`` under a full-white image at full brightness; ``exposure`` scales
    radiance to sensor full scale (1.0 = saturation), as in :class:`sim.camera.scene.Scene`.
    """

    part: MeshPart
    intrinsics: Intrinsics
    camera_pose: np.ndarray
    projector: Projector
    irradiance: float = 1.0
    exposure: float = 1.0
    reference_mm: float = 300.0
    g: Literal["v-cavity", "smith"] = "v-cavity"
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pose = _readonly(self.camera_pose)
        _check_pose(pose, "camera pose")
        object.__setattr__(self, "camera_pose", pose)
        if not self.reference_mm > 0 or self.irradiance < 0 or self.exposure < 0:
            raise ValueError("irradiance, exposure >= 0 and reference_mm > 0 expected")

    def with_(self, **changes: Any) -> MeshScene:
        return replace(self, **changes)

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-ready; ``arrays=False`` puts hashes in place of the mesh and the image."""
        p = self.projector
        return {
            "part": self.part.to_dict(arrays),
            "intrinsics": self.intrinsics.__dict__,
            "camera_pose": self.camera_pose.tolist(),
            "projector": {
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

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> MeshScene:
        p = dict(d["projector"])
        p["pose"] = np.array(p["pose"])
        p["image"] = _decode(p["image"])
        return MeshScene(
            part=MeshPart.from_dict(d["part"]),
            intrinsics=Intrinsics(**d["intrinsics"]),
            camera_pose=np.array(d["camera_pose"]),
            projector=Projector(**p),
            irradiance=float(d["irradiance"]),
            exposure=float(d["exposure"]),
            reference_mm=float(d["reference_mm"]),
            g=d["g"],
            extra=dict(d.get("extra", {})),
        )

    @staticmethod
    def from_json(text: str) -> MeshScene:
        return MeshScene.from_dict(json.loads(text))

    def scene_hash(self) -> str:
        """A short hash of everything that decides the image (for a frame's metadata); the
        mesh and the projector image enter through their own hashes, so it stays cheap."""
        d = self.to_dict(arrays=False)
        d["projector"].pop("image_key", None)
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------- defect profiles (numpy)


def defect_frame(part: MeshPart, d: MeshDefect) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t1, t2, n): the defect's tangent frame; t1 along the crack (or the patch's side)."""
    n = np.asarray(part.mesh.face_normals[d.face], dtype=np.float64)
    t: np.ndarray = np.asarray(d.direction, dtype=np.float64)
    t = t - np.dot(t, n) * n
    if np.linalg.norm(t) < 1e-9:  # direction along the normal: pick any tangent
        t = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 = t / np.linalg.norm(t)
    return t1, np.cross(n, t1), n


def defect_table(part: MeshPart) -> np.ndarray:
    """(N, 4, 4) float32 per defect: [centre, kind], [t1, size], [t2, 0], [n, 0] (the renderer's
    uniform layout; kind 1 crater, 2 crack, 3 colour)."""
    codes = {"crater": 1.0, "crack": 2.0, "colour": 3.0}
    out = np.zeros((len(part.defects), 4, 4), np.float32)
    for i, d in enumerate(part.defects):
        t1, t2, n = defect_frame(part, d)
        out[i] = [[*d.centre_mm, codes[d.kind]], [*t1, d.size_mm], [*t2, 0.0], [*n, 0.0]]
    return out
