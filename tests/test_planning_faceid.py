"""The face-id renderer that checks the planner's coverage: coding, geometry, occlusion."""

from __future__ import annotations

import os

import numpy as np
import trimesh
from planning_fixtures import pose_above

from cell.planning.visibility import Rig, project
from sim.camera.faceid import FaceIdRenderer, decode_ids, encode_ids


def test_codes_round_trip_and_mixtures_decode_as_no_face():
    colours = encode_ids(6000)
    ids = decode_ids(colours[None, :, :], 6000)
    assert np.array_equal(ids[0], np.arange(6000))
    a, b = colours[:-1].astype(int), colours[1:].astype(int)
    for w in (1, 2, 3):  # 4x MSAA mixes of two neighbouring faces
        mix = ((w * a + (4 - w) * b + 2) // 4).astype(np.uint8)
        assert (decode_ids(mix[None], 6000) == -1).mean() > 0.99
    assert decode_ids(np.zeros((1, 1, 3), np.uint8), 10)[0, 0] == -1


def test_rendered_ids_match_the_pinhole_model_and_occlusion():
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    plate = trimesh.creation.box(extents=(20.0, 20.0, 1.0)).subdivide().subdivide().subdivide()
    plate.apply_translation((0, 0, -0.5))
    cube = trimesh.creation.box(extents=(8.0, 8.0, 4.0))
    cube.apply_translation((0, 0, 2.0))
    mesh = trimesh.util.concatenate([plate, cube])
    rig = Rig(sensor_px=(480, 400))
    with FaceIdRenderer(mesh, *rig.sensor_px, rig.focal_px, rig.principal_px) as r:
        ids = r.render(pose_above(0.0, 0.0, 300.0))
    assert ids.shape == (400, 480)
    centres = project(rig, pose_above(0.0, 0.0, 300.0), mesh.triangles_center)
    up = mesh.face_normals[:, 2] > 0.99
    top_of_cube = up & (mesh.triangles_center[:, 2] > 3.9)
    plate_top = up & (np.abs(mesh.triangles_center[:, 2]) < 1e-6)
    inside = np.abs(mesh.triangles[:, :, :2]).max(axis=(1, 2)) <= 4.0 + 1e-9
    hidden = plate_top & inside  # wholly under the cube
    seen = np.bincount(ids[ids >= 0], minlength=len(mesh.faces)) > 0
    assert seen[top_of_cube].all()
    assert hidden.any() and not seen[hidden].any()  # under the cube
    for f in np.flatnonzero(top_of_cube):
        u, v, _ = centres[f]
        assert ids[int(v), int(u)] == f
