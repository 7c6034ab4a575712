"""The procedural automobile-style emblem of the case study (paper section 6): a 100 mm metallic
badge made of an outer ring and a three-pointed star.

Geometry, in millimetres, in the part frame (origin at the centre of the base plane, which sits
on the fixture; z up; the star's first point along +y):

- Outer ring: inner radius 42.5, outer radius 50; steep flanks (about 80 deg) up to 2.2 mm on
  both sides and a curved (half-ellipse) crown 2.3 mm high above them, peaking at 4.5 mm.
- Three-pointed star: a hexagonal outline of three tips (radius 42.1, at 90, 210 and 330 deg)
  and three inner vertices (radius 7.5, half-way between the tips). Its top is faceted: six
  planar facets, each point with a ridge from the centre (8 mm high) to its tip (1.6 mm) and the
  facets falling to the outline (0.9 mm at the inner vertices), with valleys between points.
  Steep flanks (about 75 deg) drop from the outline to the base plane.
- Both bodies are closed shells with flat bottoms; bottoms face the fixture and are not
  inspectable (see :func:`cell.planning.parts.inspectable_mask`).

Everything is computed from the constants below (no randomness), so the mesh is identical on
every run and machine; the facets are subdivided so that faces stay near 1 mm^2 and partial
occlusion can be resolved face by face.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

DIAMETER_MM = 100.0
RING_INNER_MM = 42.5
RING_OUTER_MM = 50.0
RING_FLANK_TOP_MM = 2.2
RING_FLANK_INSET_MM = 0.4  # horizontal run of each ring flank: atan(2.2 / 0.4) = 80 deg
RING_CROWN_MM = 2.3
STAR_TIP_MM = 42.1
STAR_INNER_MM = 7.5
STAR_CENTRE_TOP_MM = 8.0
STAR_TIP_TOP_MM = 1.6
STAR_EDGE_TOP_MM = 0.9
STAR_FLANK_SLOPE_DEG = 75.0
STAR_FLANK_MAX_OFFSET_MM = 0.3  # caps the miter at the sharp tips so they clear the ring

RING_SEGMENTS = 160  # around the axis
RING_CROWN_STEPS = 12
RING_FLANK_STEPS = 2
FACET_STEPS = 12  # each star facet is split into FACET_STEPS^2 triangles
EDGE_STEPS = FACET_STEPS  # each outline edge of the star (matches the facets: no T-junctions)


def emblem_mesh() -> trimesh.Trimesh:
    """The emblem as one triangle mesh (mm), deterministic."""
    ring = _ring()
    star = _star()
    mesh = _concat([ring, star])
    mesh.metadata["name"] = "emblem"
    return mesh


def _concat(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    out = trimesh.util.concatenate(meshes)
    assert isinstance(out, trimesh.Trimesh)
    return out


# ------------------------------------------------------------------------------------ the ring


def _ring_profile() -> np.ndarray:
    """(r, z) from the outer bottom edge over the crown to the inner bottom edge."""
    pts: list[tuple[float, float]] = []
    r_out_top = RING_OUTER_MM - RING_FLANK_INSET_MM
    r_in_top = RING_INNER_MM + RING_FLANK_INSET_MM
    for i in range(RING_FLANK_STEPS):
        t = i / RING_FLANK_STEPS
        pts.append((RING_OUTER_MM + (r_out_top - RING_OUTER_MM) * t, RING_FLANK_TOP_MM * t))
    centre, half = (r_out_top + r_in_top) / 2, (r_out_top - r_in_top) / 2
    for i in range(RING_CROWN_STEPS + 1):
        t = math.pi * i / RING_CROWN_STEPS
        pts.append((centre + half * math.cos(t), RING_FLANK_TOP_MM + RING_CROWN_MM * math.sin(t)))
    for i in range(1, RING_FLANK_STEPS + 1):
        t = i / RING_FLANK_STEPS
        pts.append((r_in_top + (RING_INNER_MM - r_in_top) * t, RING_FLANK_TOP_MM * (1 - t)))
    return np.asarray(pts)


def _ring() -> trimesh.Trimesh:
    """The profile revolved about z; the profile's last point joins its first through the
    bottom annulus, so the shell is closed."""
    prof = _ring_profile()
    n_p, n_t = len(prof), RING_SEGMENTS
    theta = 2 * math.pi * np.arange(n_t) / n_t
    verts = np.empty((n_t, n_p, 3))
    verts[..., 0] = np.cos(theta)[:, None] * prof[None, :, 0]
    verts[..., 1] = np.sin(theta)[:, None] * prof[None, :, 0]
    verts[..., 2] = prof[None, :, 1]
    idx = np.arange(n_t * n_p).reshape(n_t, n_p)
    nxt = np.roll(idx, -1, axis=0)
    # the closing segment (inner bottom -> outer bottom) is the flat bottom
    a, b = idx, np.roll(idx, -1, axis=1)
    c, d = nxt, np.roll(nxt, -1, axis=1)
    # the profile runs outward-to-inward over the top, so (a, c, b) faces outward (up on top)
    faces = np.concatenate(
        [np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)]
    )
    return trimesh.Trimesh(verts.reshape(-1, 3), faces, process=True)


# ------------------------------------------------------------------------------------ the star


def _star_outline() -> tuple[np.ndarray, np.ndarray]:
    """The six outline vertices (x, y) and their top heights, counter-clockwise from the
    first tip: tip, inner vertex, tip, inner vertex, ..."""
    xy, z = [], []
    for k in range(3):
        tip = math.radians(90 + 120 * k)
        inner = tip + math.radians(60)
        xy.append((STAR_TIP_MM * math.cos(tip), STAR_TIP_MM * math.sin(tip)))
        z.append(STAR_TIP_TOP_MM)
        xy.append((STAR_INNER_MM * math.cos(inner), STAR_INNER_MM * math.sin(inner)))
        z.append(STAR_EDGE_TOP_MM)
    return np.asarray(xy), np.asarray(z)


def _facet(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, n: int) -> trimesh.Trimesh:
    """A planar triangle split into n^2 triangles on a barycentric grid, wound as given."""
    verts: list[np.ndarray] = []
    index: dict[tuple[int, int], int] = {}
    for i in range(n + 1):
        for j in range(n + 1 - i):
            index[(i, j)] = len(verts)
            verts.append(p0 + (p1 - p0) * (i / n) + (p2 - p0) * (j / n))
    faces = []
    for i in range(n):
        for j in range(n - i):
            faces.append((index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]))
            if i + j < n - 1:
                faces.append((index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]))
    return trimesh.Trimesh(np.asarray(verts), np.asarray(faces), process=False)


def _bottom_outline(xy: np.ndarray, top_z: np.ndarray) -> np.ndarray:
    """The outline at the base plane: each vertex pushed outward along its bisector so the
    flanks lean at STAR_FLANK_SLOPE_DEG, capped at the sharp tips."""
    n = len(xy)
    out = np.empty_like(xy)
    for i in range(n):
        prev_, next_ = xy[i - 1], xy[(i + 1) % n]
        e1 = xy[i] - prev_
        e2 = next_ - xy[i]
        # outward normals of a counter-clockwise polygon's edges
        n1 = np.array([e1[1], -e1[0]]) / np.linalg.norm(e1)
        n2 = np.array([e2[1], -e2[0]]) / np.linalg.norm(e2)
        bis = (n1 + n2) / np.linalg.norm(n1 + n2)
        run = top_z[i] / math.tan(math.radians(STAR_FLANK_SLOPE_DEG))
        miter = run / max(float(np.dot(bis, n1)), 1e-6)
        out[i] = xy[i] + bis * min(miter, STAR_FLANK_MAX_OFFSET_MM)
    return out


def _star() -> trimesh.Trimesh:
    xy, top = _star_outline()
    centre = np.array([0.0, 0.0, STAR_CENTRE_TOP_MM])
    outline = np.column_stack([xy, top])
    parts = []
    for i in range(6):
        a, b = outline[i], outline[(i + 1) % 6]
        parts.append(_facet(centre, a, b, FACET_STEPS))  # counter-clockwise seen from above
    bottom = np.column_stack([_bottom_outline(xy, top), np.zeros(6)])
    # flanks: per outline edge, EDGE_STEPS quads from the top edge down to the bottom edge
    for i in range(6):
        j = (i + 1) % 6
        s = np.linspace(0.0, 1.0, EDGE_STEPS + 1)[:, None]
        upper = outline[i] + (outline[j] - outline[i]) * s
        lower = bottom[i] + (bottom[j] - bottom[i]) * s
        verts = np.concatenate([upper, lower])
        k = np.arange(EDGE_STEPS)
        u0, u1, l0, l1 = k, k + 1, k + EDGE_STEPS + 1, k + EDGE_STEPS + 2
        faces = np.concatenate([np.stack([u0, l0, u1], -1), np.stack([u1, l0, l1], -1)])
        parts.append(trimesh.Trimesh(verts, faces, process=False))
        # the bottom: a fan from the centre of the base plane, facing down
        fan = np.concatenate([[[0.0, 0.0, 0.0]], lower])
        tri = np.stack([np.zeros(EDGE_STEPS, int), k + 2, k + 1], -1)
        parts.append(trimesh.Trimesh(fan, tri, process=False))
    star = _concat(parts)
    star.merge_vertices(digits_vertex=6)
    star.update_faces(star.nondegenerate_faces())
    star.remove_unreferenced_vertices()
    return star
