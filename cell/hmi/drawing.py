"""The part's drawing: a top view of the recipe's part mesh (looking down the part's -z, in its
own millimetres), drawn as SVG with each defect's place marked.

The outline is the silhouette of the projected triangles (rasterised at :data:`PX_PER_MM`, its
contours traced, holes kept by the even-odd rule); inside it the mesh's feature edges (where the
faces meet at more than :data:`FEATURE_DEG`, on the upward-facing side) show the relief. It is
computed once per mesh file (keyed by path, size and modification time) and cached: the markers
are added per request, which costs nothing. A part whose mesh cannot be drawn (a built-in part,
a missing file, no recipe) still gets its defects on a plain frame, with the reason written on
it: the drawing never pretends to be the part.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

PX_PER_MM = 4.0  # the silhouette's raster (0.25 mm: far below what a 300 px drawing shows)
MAX_RASTER_PX = 1600  # a large part is rasterised coarser, never bigger than this
FEATURE_DEG = 30.0


@dataclass(frozen=True)
class Outline:
    """A part's top view: the SVG of its silhouette and edges, and its extent in mm."""

    svg: str  # <path> elements, in mm with y pointing down (y_svg = -y_part)
    bounds: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max (part mm)
    source: str  # what it was drawn from (the mesh file)
    triangles: int


@dataclass(frozen=True)
class Mark:
    """A defect's place: its number (as the part page lists it) and x, y on the part (mm)."""

    number: int
    x_mm: float
    y_mm: float


def _path_of(contours: Sequence[np.ndarray], x0: float, y1: float, scale: float) -> str:
    parts = []
    for c in contours:
        pts = c.reshape(-1, 2)
        if len(pts) < 3:
            continue
        xs = x0 + (pts[:, 0] + 0.5) / scale
        ys = -(y1 - (pts[:, 1] + 0.5) / scale)  # raster row 0 is the part's y_max
        coords = " ".join(f"{x:.2f},{y:.2f}" for x, y in zip(xs, ys, strict=True))
        parts.append(f"M{coords}Z")
    return " ".join(parts)


def outline_of_mesh(vertices: np.ndarray, faces: np.ndarray, source: str = "") -> Outline:
    """The top view of a triangle mesh (vertices in mm)."""
    import cv2

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    x0, y0 = float(v[:, 0].min()), float(v[:, 1].min())
    x1, y1 = float(v[:, 0].max()), float(v[:, 1].max())
    span = max(x1 - x0, y1 - y0, 1e-6)
    scale = min(PX_PER_MM, MAX_RASTER_PX / span)
    w, h = int(np.ceil((x1 - x0) * scale)) + 1, int(np.ceil((y1 - y0) * scale)) + 1
    mask = np.zeros((h, w), np.uint8)
    tri = v[f][:, :, :2]
    px = np.empty(tri.shape, np.int32)
    px[..., 0] = np.round((tri[..., 0] - x0) * scale)
    px[..., 1] = np.round((y1 - tri[..., 1]) * scale)
    # One triangle at a time: fillPoly over a list fills by the even-odd rule, so the top and
    # bottom faces, which coincide in a top view, would cancel each other.
    for t in px:
        cv2.fillConvexPoly(mask, t, 255)
    # Rounding leaves pin-holes between neighbouring triangles: close them, and keep no contour
    # (outline or hole) smaller than a square millimetre.
    closed = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(closed, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    min_area = scale * scale
    contours = [cv2.approxPolyDP(c, 0.7, True) for c in contours if cv2.contourArea(c) >= min_area]
    body = _path_of(contours, x0, y1, scale)
    svg = [
        f'<path class="part" d="{body}" fill="#d2d2d2" stroke="#6e6e6e" '
        'stroke-width="0.5" fill-rule="evenodd"/>'
    ]
    edges = _feature_edges(v, f)
    if len(edges):
        seg = " ".join(f"M{a:.2f},{-b:.2f}L{c:.2f},{-d:.2f}" for a, b, c, d in edges)
        svg.append(
            f'<path class="edges" d="{seg}" fill="none" stroke="#8c8c8c" stroke-width="0.3"/>'
        )
    return Outline("".join(svg), (x0, y0, x1, y1), source, len(f))


def _feature_edges(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Edges where two faces meet at more than FEATURE_DEG and one of them faces up, as
    (x0, y0, x1, y1) rows."""
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=True)  # merged vertices: adjacency across seams
    if len(mesh.face_adjacency) == 0:
        return np.zeros((0, 4))
    n = mesh.face_normals
    fa = mesh.face_adjacency
    up = (n[fa[:, 0], 2] > 0.05) | (n[fa[:, 1], 2] > 0.05)
    sel = (mesh.face_adjacency_angles > np.radians(FEATURE_DEG)) & up
    e = mesh.face_adjacency_edges[sel]
    pv = mesh.vertices[:, :2]
    return np.hstack([pv[e[:, 0]], pv[e[:, 1]]])


class OutlineCache:
    """Outlines by mesh file, computed once (a changed file is drawn again)."""

    def __init__(self) -> None:
        self._by_key: dict[tuple[str, int, int], Outline] = {}
        self._lock = threading.Lock()

    def get(self, path: Path) -> Outline:
        st = path.stat()
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
        with self._lock:
            found = self._by_key.get(key)
        if found is not None:
            return found
        from cell.planning.parts import load_mesh

        mesh = load_mesh(path)
        outline = outline_of_mesh(mesh.vertices, mesh.faces, path.name)
        with self._lock:
            self._by_key[key] = outline
        return outline


def drawing_svg(
    outline: Outline | None, marks: Sequence[Mark], title: str, note: str = "", unplaced: int = 0
) -> str:
    """The whole SVG: the part (or a plain frame where there is none, with ``note`` saying
    why), each mark as a numbered ring, and a caption."""
    if outline is not None:
        x0, y0, x1, y1 = outline.bounds
    elif marks:
        xs, ys = [m.x_mm for m in marks], [m.y_mm for m in marks]
        x0, y0, x1, y1 = min(xs) - 10, min(ys) - 10, max(xs) + 10, max(ys) + 10
    else:
        x0, y0, x1, y1 = -50.0, -50.0, 50.0, 50.0
    for m in marks:  # a place off the mesh's extent (a locator's error) still shows
        x0, y0 = min(x0, m.x_mm), min(y0, m.y_mm)
        x1, y1 = max(x1, m.x_mm), max(y1, m.y_mm)
    span = max(x1 - x0, y1 - y0, 1.0)
    pad = 0.06 * span
    r = 0.03 * span
    font = 0.05 * span
    vb_x, vb_y = x0 - pad, -y1 - pad
    vb_w, vb_h = (x1 - x0) + 2 * pad, (y1 - y0) + 2 * pad + 1.5 * font
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{vb_x:.2f} {vb_y:.2f} '
        f'{vb_w:.2f} {vb_h:.2f}" font-family="DejaVu Sans, sans-serif">',
        f"<title>{escape(title)}</title>",
    ]
    if outline is not None:
        out.append(outline.svg)
    else:
        out.append(
            f'<rect x="{x0:.2f}" y="{-y1:.2f}" width="{x1 - x0:.2f}" height="{y1 - y0:.2f}" '
            f'fill="none" stroke="#8c8c8c" stroke-width="{0.004 * span:.2f}" '
            f'stroke-dasharray="{0.02 * span:.2f} {0.02 * span:.2f}"/>'
        )
    for m in marks:
        cx, cy = m.x_mm, -m.y_mm
        out.append(
            f'<g class="defect" data-n="{m.number}"><circle cx="{cx:.2f}" cy="{cy:.2f}" '
            f'r="{r:.2f}" fill="none" stroke="#d0021b" stroke-width="{0.3 * r:.2f}"/>'
            f'<text x="{cx + 1.2 * r:.2f}" y="{cy - 1.2 * r:.2f}" font-size="{font:.2f}" '
            f'fill="#d0021b" font-weight="bold">{m.number}</text></g>'
        )
    counts = f"{len(marks)} defect place(s)"
    if unplaced:
        counts += f" · {unplaced} not placed on the part"
    source = note or (f"top view of {outline.source}, x right, y up (mm)" if outline else "")
    for line, text in enumerate((counts, source)):
        y = vb_y + vb_h - (1.3 - line * 0.75) * font
        out.append(
            f'<text class="caption" x="{vb_x + pad / 2:.2f}" y="{y:.2f}" '
            f'font-size="{0.6 * font:.2f}" fill="#3c3c3c">{escape(text)}</text>'
        )
    out.append("</svg>")
    return "".join(out)
