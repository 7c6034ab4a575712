"""Parts to plan for: a triangle mesh in millimetres in the part frame, and which of its faces
are to be inspected.

The part frame's origin is the centre the viewpoints turn about (the paper's Figure 16b: the
origin of coordinates at the centre of the object); z points away from the fixture. Any STL, OBJ
or PLY mesh in that frame works; ``emblem`` names the built-in case-study part
(:mod:`cell.planning.emblem`), also committed as ``recipes/parts/emblem.ply``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from cell.planning.emblem import emblem_mesh

BUILTIN_PARTS = ("emblem",)
MESH_SUFFIXES = (".stl", ".obj", ".ply")

# A face whose outward normal points more than this far below the horizon faces the fixture
# (the part's bottom); vertical walls and everything above are inspectable.
MIN_INSPECTABLE_NORMAL_Z = -0.01


@dataclass(frozen=True)
class Part:
    """A mesh and its inspectable faces. ``source`` is the path or built-in name it came from."""

    name: str
    mesh: trimesh.Trimesh
    inspectable: np.ndarray  # (F,) bool
    source: str

    @property
    def face_areas_mm2(self) -> np.ndarray:
        return np.asarray(self.mesh.area_faces, dtype=np.float64)

    @property
    def inspectable_area_mm2(self) -> float:
        return float(self.face_areas_mm2[self.inspectable].sum())


def inspectable_mask(
    mesh: trimesh.Trimesh, min_normal_z: float = MIN_INSPECTABLE_NORMAL_Z
) -> np.ndarray:
    """Faces that do not face the fixture: outward normal z >= ``min_normal_z``.

    The bottom of a part lies on its fixture and is never inspected; every other face counts,
    including faces no viewpoint can reach (the planner reports those as unreachable rather than
    silently dropping them).
    """
    return np.asarray(mesh.face_normals[:, 2] >= min_normal_z, dtype=bool)


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """Load a single triangle mesh, keeping the file's face order (so face ids are stable)."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{path}: unsupported mesh type (expected {', '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    mesh = trimesh.load(path, force="mesh", process=False)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path}: no triangles in the file")
    return mesh


def load_part(spec: str | Path) -> Part:
    """A built-in part name (``emblem``) or a mesh path."""
    text = str(spec)
    if text in BUILTIN_PARTS:
        mesh = emblem_mesh()
        return Part(text, mesh, inspectable_mask(mesh), f"builtin:{text}")
    mesh = load_mesh(text)
    return Part(Path(text).stem, mesh, inspectable_mask(mesh), text)


def write_mesh(mesh: trimesh.Trimesh, path: str | Path) -> None:
    """Write a mesh (binary PLY or STL by suffix) without reordering its faces."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = mesh.export(file_type=path.suffix.lower().lstrip("."))
    if not isinstance(data, bytes | str):
        raise ValueError(f"{path}: trimesh did not export {path.suffix}")
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
