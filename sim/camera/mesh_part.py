"""The part of a cell view: a triangle mesh in mm (part frame), its material, its defects.

Defects sit on the mesh surface (:class:`MeshDefect`): a centre point, the face it lies on, a
size and, for a crack, a direction in the surface. Their profiles are those of the study's
plate (camera_common.md, :func:`sim.camera.plate.height_and_gradient`) evaluated in the defect's
tangent frame (:func:`defect_frame`); the renderers perturb the normal analytically (no
displacement: see docs/camera-twin.md for what that omits). Re-exported by
:mod:`sim.camera.mesh_scene`.
"""

from __future__ import annotations

import base64
import hashlib
from dataclasses import dataclass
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
    path: str, material: Material | str = "metal", name: str | None = None, smooth: bool = False
) -> MeshPart:
    """A part from a mesh file trimesh reads (STL, OBJ, PLY, GLB), in mm, with the file's face
    order kept (``process=False``), so face ids match the planner's (cell.planning.parts).
    ``smooth`` interpolates vertex normals; leave it off for faceted parts whose creases share
    vertices (it would round the creases)."""
    mat = MATERIALS[material] if isinstance(material, str) else material
    loaded = trimesh.load(path, force="mesh", process=False)
    if not isinstance(loaded, trimesh.Trimesh):
        raise ValueError(f"{path}: not a single triangle mesh")
    return MeshPart.from_trimesh(name or loaded.metadata.get("name", path), loaded, mat, (), smooth)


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
