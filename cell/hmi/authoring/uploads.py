"""Mesh uploads for a new recipe: declared, sent in pieces, checked, then kept or deleted.

The HMI takes no request body over 16 KiB (cell.hmi.server), so a mesh comes in pieces: the page
declares the file's name and size first (a size over :data:`MAX_MESH_BYTES` or a name that is
not STL, PLY or OBJ is refused before a byte is stored), then sends it piece by piece in order;
a piece past the declared size is refused. When it is all there the mesh is read and checked
(:func:`check_mesh`); a mesh that fails is deleted, with the reason, so nothing bad is saved.
Uploads live in ``DATA/recipes/.uploads/`` under a random id until a recipe takes them.
"""

from __future__ import annotations

import contextlib
import secrets
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

MAX_MESH_BYTES = 32 * 1024 * 1024
PIECE_BYTES = 16 * 1024  # the HMI's request body limit
SUFFIXES = (".stl", ".ply", ".obj")
# A part the cell inspects is between a few mm and the robot's reach across; a mesh whose
# bounds are outside this is in other units (metres: a 60 mm part reads 0.06) or not this part.
MIN_EXTENT_MM, MAX_EXTENT_MM = 1.0, 1000.0
MIN_FACE_AREA_MM2 = 1e-9
UPLOAD_TTL_S = 3600.0


class UploadError(ValueError):
    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class Upload:
    id: str
    filename: str
    size: int
    path: Path
    received: int = 0
    created: float = field(default_factory=time.time)
    summary: dict[str, Any] | None = None  # set once the mesh is checked


def check_mesh(path: Path, filename: str) -> dict[str, Any]:
    """Read the mesh and check it is one a recipe can use; raises UploadError naming why."""
    import trimesh

    try:
        mesh = trimesh.load(
            str(path),
            file_type=Path(filename).suffix.lower().lstrip("."),
            force="mesh",
            process=False,
        )
    except Exception as exc:  # trimesh raises many kinds for a broken file
        raise UploadError(f"{filename}: cannot be read as a mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise UploadError(f"{filename}: the file holds no triangles")
    v = np.asarray(mesh.vertices, float)
    if not np.isfinite(v).all():
        raise UploadError(f"{filename}: vertices that are not finite numbers (NaN or infinity)")
    extent = v.max(axis=0) - v.min(axis=0)
    biggest = float(extent.max())
    if biggest < MIN_EXTENT_MM or biggest > MAX_EXTENT_MM:
        raise UploadError(
            f"{filename}: its bounds are {' x '.join(f'{e:.4g}' for e in extent)}: not a part in "
            f"millimetres (the largest side must be {MIN_EXTENT_MM:g} to {MAX_EXTENT_MM:g} mm; "
            "metres or inches? export it in mm)"
        )
    faces = np.asarray(mesh.faces)
    repeated = (
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    )
    flat = np.asarray(mesh.area_faces) < MIN_FACE_AREA_MM2
    bad = int((repeated | flat).sum())
    if bad:
        first = int(np.flatnonzero(repeated | flat)[0])
        raise UploadError(
            f"{filename}: {bad} degenerate face(s) (zero area or a repeated vertex; the first is "
            f"face {first}): repair the mesh before planning with it"
        )
    return {
        "faces": len(faces),
        "vertices": len(v),
        "extent_mm": [round(float(e), 3) for e in extent],
        "area_mm2": round(float(mesh.area), 3),
        "watertight": bool(mesh.is_watertight),
    }


class Uploads:
    def __init__(self, folder: Path, max_bytes: int = MAX_MESH_BYTES) -> None:
        self.folder = folder
        self.max_bytes = max_bytes
        self._by_id: dict[str, Upload] = {}

    def begin(self, filename: str, size: Any) -> Upload:
        self._expire()
        name = Path(str(filename)).name  # the browser's name, never a path
        if Path(name).suffix.lower() not in SUFFIXES:
            raise UploadError(f"{name!r}: a mesh is STL, PLY or OBJ (.stl, .ply, .obj)")
        if not isinstance(size, int) or isinstance(size, bool) or size <= 0:
            raise UploadError("give the file's size in bytes (a whole number above 0)")
        if size > self.max_bytes:
            raise UploadError(
                f"{name}: {size} bytes is over the limit of {self.max_bytes} bytes; nothing stored",
                413,
            )
        uid = secrets.token_hex(8)
        suffix = Path(name).suffix.lower()
        up = Upload(uid, name, size, self.folder / f"{uid}{suffix}")
        self._by_id[uid] = up
        return up

    def get(self, uid: str) -> Upload:
        up = self._by_id.get(uid)
        if up is None:
            raise UploadError(f"no upload {uid!r} (expired or never begun)", 404)
        return up

    def piece(self, uid: str, offset: int, data: bytes) -> Upload:
        up = self.get(uid)
        if up.summary is not None:
            raise UploadError("this upload is complete")
        if offset != up.received:
            raise UploadError(f"piece at byte {offset}; expected byte {up.received}", 409)
        if up.received + len(data) > up.size:
            self.drop(uid)
            raise UploadError(
                f"more bytes than the {up.size} declared; upload dropped, nothing kept", 413
            )
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(up.path, "ab") as f:
            f.write(data)
        up.received += len(data)
        return up

    def finish(self, uid: str) -> Upload:
        """Check the whole mesh (blocking: run it in a thread); a bad one is deleted."""
        up = self.get(uid)
        if up.received != up.size:
            raise UploadError(f"{up.received} of {up.size} bytes arrived; send the rest first")
        try:
            up.summary = check_mesh(up.path, up.filename)
        except UploadError:
            self.drop(uid)
            raise
        return up

    def drop(self, uid: str) -> None:
        up = self._by_id.pop(uid, None)
        if up is not None:
            with contextlib.suppress(OSError):
                up.path.unlink()

    def _expire(self) -> None:
        now = time.time()
        for uid in [u.id for u in self._by_id.values() if now - u.created > UPLOAD_TTL_S]:
            self.drop(uid)
