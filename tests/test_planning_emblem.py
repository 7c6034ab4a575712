"""The emblem mesh: size, face count, closed shells, symmetry, steep flanks, determinism."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cell.planning.emblem import emblem_mesh
from cell.planning.parts import inspectable_mask, load_mesh, load_part

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def mesh():
    return emblem_mesh()


def test_diameter_and_face_count(mesh):
    lo, hi = mesh.bounds
    assert hi[0] - lo[0] == pytest.approx(100.0)
    assert hi[1] - lo[1] == pytest.approx(100.0)
    assert lo[2] == pytest.approx(0.0)
    assert 3000 <= len(mesh.faces) <= 10000


def test_ring_and_star_are_closed_consistently_wound_shells(mesh):
    bodies = mesh.split(only_watertight=False)
    assert len(bodies) == 2
    for body in bodies:
        assert body.is_watertight
        assert body.is_winding_consistent
        assert body.volume > 0  # outward normals


def test_three_fold_symmetry(mesh):
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    a = mesh.vertices[mesh.vertices[:, 2] > 4.6]  # the star above the ring
    b = a @ rot.T
    dist = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min(axis=1)
    assert len(a) > 100
    assert dist.max() < 1e-9


def test_curved_faceted_and_steep_surfaces(mesh):
    n = mesh.face_normals
    tilt = np.degrees(np.arccos(np.clip(n[:, 2], -1, 1)))
    up = inspectable_mask(mesh)
    assert (up & (tilt > 70) & (tilt < 90)).sum() > 500  # steep flanks
    distinct = np.unique(np.round(n[up], 3), axis=0)
    assert len(distinct) > 1000  # the crown's curvature gives many orientations


def test_deterministic_and_committed_file_matches(mesh):
    again = emblem_mesh()
    assert np.array_equal(mesh.faces, again.faces)
    assert np.array_equal(mesh.vertices, again.vertices)
    stored = load_mesh(ROOT / "recipes" / "parts" / "emblem.ply")
    assert np.array_equal(stored.faces, mesh.faces)
    assert np.abs(stored.vertices - mesh.vertices).max() < 1e-5  # float32 in the file


def test_inspectable_area_excludes_bottoms():
    part = load_part("emblem")
    bottoms = part.mesh.face_normals[:, 2] < -0.99
    assert not part.inspectable[bottoms].any()
    assert part.inspectable_area_mm2 == pytest.approx(5358.36, abs=0.01)  # docs/planning.md
