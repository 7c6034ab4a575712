"""sim/admissibility.py against the camera twin's own renders (the numpy mesh reference), and the
sensor facts it rests on."""

import math
from dataclasses import replace

import numpy as np
import pytest

from cell.geometry.frames import DEFAULT_PROJECTOR_OFFSET
from cell.planning.rig import planner_pose_fn
from sim import admissibility as adm
from sim.camera.mesh_part import MeshDefect, load_part
from sim.camera.mesh_reference import NumpyMeshRenderer
from sim.camera.mesh_scene import Intrinsics, MeshScene, Projector, uniform_image
from sim.camera.scene import METAL
from sim.camera.sensor import STUDY_EXPOSURE, Sensor

EXPOSURE = STUDY_EXPOSURE * 4.17  # the shipped recipes' 41.7 ms
FOCAL = 15.0 * 300.0
P = 0.5  # a uniform pattern value: one region, so rendered and predicted meet pixel for pixel


@pytest.fixture(scope="module")
def emblem():
    return load_part("recipes/parts/emblem.ply")


def _rendered(part, face, cam, kind, direction):
    """The study's success of one defect at the centroid of ``face``, by the reference."""
    mesh = part.mesh
    c = mesh.triangles[face].mean(axis=0)
    proj = cam @ DEFAULT_PROJECTOR_OFFSET
    q = np.linalg.inv(cam) @ np.append(c, 1.0)
    u, v = FOCAL * q[0] / q[2] + 1224, FOCAL * q[1] / q[2] + 1024
    w = 40
    intr = Intrinsics(w, w, FOCAL, 1224 - (u - w / 2), 1024 - (v - w / 2))
    scene = MeshScene(
        part, intr, cam, Projector(proj, uniform_image(8, 8, P), 1.875), 1.0, EXPOSURE, 300.0
    )
    rend, sensor = NumpyMeshRenderer("fine"), Sensor()
    golden = sensor.expose(rend.render(scene)).astype(int)
    d = part.with_defects([MeshDefect(kind, tuple(c), face, 0.45, tuple(direction))])
    img = sensor.expose(rend.render(scene.with_(part=d))).astype(int)
    changed = int((np.abs(img - golden) >= 6).any(axis=-1).sum())
    return min(changed / (adm.plate.defect_area_mm2(kind, 0.45) * (FOCAL / q[2]) ** 2), 1.0)


# (face, yaw, pitch): near the mirror, half-lit, dim and oblique faces of the emblem
CASES = [(5532, 10.0, 0.0), (6093, -20.0, 20.0), (3420, -10.0, 30.0), (1756, -40.0, 0.0)]


@pytest.mark.parametrize(("face", "yaw", "pitch"), CASES)
def test_the_physics_predicts_what_the_camera_twin_renders(emblem, face, yaw, pitch):
    cam = planner_pose_fn()(yaw, pitch, 300.0)
    mesh = emblem.mesh
    c, n = mesh.triangles[face].mean(axis=0), np.asarray(mesh.face_normals[face])
    light = (cam @ DEFAULT_PROJECTOR_OFFSET)[:3, 3]
    ph = adm.Physics(
        METAL, EXPOSURE, adm.PatternStats(np.array([[P, P, P]])), band_dn=6.0, prune=False
    )
    got = adm.evaluate(ph, c[None], n[None], cam[None], FOCAL, light[None])
    # the crack at the orientations the physics averages (0, 60, 120 deg from the image's x
    # projected on the face), the colour patch's side along it
    t1, _ = adm._frames(n[None], cam[None, :3, 0])
    t1, t2 = t1[0], np.cross(n, t1[0])
    for kind in ("colour", "crack", "crater"):
        turns = (0.0, 60.0, 120.0) if kind == "crack" else (0.0,)
        dirs = [math.cos(math.radians(a)) * t1 + math.sin(math.radians(a)) * t2 for a in turns]
        rendered = np.mean([_rendered(emblem, face, cam, kind, d) for d in dirs])
        assert got.success[kind][0] == pytest.approx(rendered, abs=0.12), kind


def test_a_saturated_golden_shows_no_brighter_defect():
    pattern = adm.PatternStats(np.array([[1.0, 1.0, 1.0]]))
    # flat level 1.2 of full scale (saturated): 1.5 stays saturated, 0.9 falls by 77 DN
    lo, hi = 3.5 / 255 / 0.3, (1 - 5.5 / 255) / 1.2
    assert pattern.share(np.array([lo]), np.array([hi]))[0] == 0.0
    lo, hi = 5.5 / 255 / 0.3, (1 - 5.5 / 255) / 0.9
    assert pattern.share(np.array([lo]), np.array([hi]))[0] == 1.0


def test_pattern_share_counts_regions_with_a_channel_in_the_interval():
    vals = np.array([[0.2, 0.0, 0.0], [0.0, 0.6, 0.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.5]])
    s = adm.PatternStats(vals, bins=101)
    assert s.share(np.array([0.15]), np.array([0.25]))[0] == pytest.approx(0.25)
    assert s.share(np.array([0.45]), np.array([0.65]))[0] == pytest.approx(0.5)
    assert s.share(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(1.0)
    assert s.share(np.array([0.7]), np.array([0.6]))[0] == 0.0  # an empty interval


def test_the_recipe_pattern_is_the_screens_codes_times_brightness():
    s = adm.pattern_stats("interlaced-xy", 20, True, 0.8)
    assert s.values.shape == (400, 3)
    assert s.values.max() <= 0.8 + 1e-12
    assert np.allclose(np.round(s.values / 0.8 * 255), s.values / 0.8 * 255)


def test_a_face_the_light_does_not_reach_is_never_admissible():
    ph = adm.physics_for("metal", 41700, "interlaced-xy", 20, True, 80)
    cam = planner_pose_fn()(0.0, 0.0, 300.0)
    c = np.zeros((1, 3))
    n = np.array([[0.0, 0.0, 1.0]])
    below = np.array([[0.0, 0.0, -300.0]])  # the light under the face's plane
    got = adm.evaluate(ph, c, n, cam[None], FOCAL, below)
    assert got.combined[0] == 0.0 and not got.admissible[0]


def test_pruning_kinds_that_cannot_change_the_decision_changes_no_decision(emblem):
    mesh = emblem.mesh
    rng = np.random.default_rng(3)
    faces = rng.choice(np.flatnonzero(mesh.face_normals[:, 2] > 0.2), 300)
    cams = np.stack(
        [planner_pose_fn()(float(y), 0.0, 300.0) for y in rng.choice([-20, 0, 20], 300)]
    )
    c, n = mesh.triangles[faces].mean(axis=1), np.asarray(mesh.face_normals[faces])
    lights = np.einsum("nij,j->ni", cams, DEFAULT_PROJECTOR_OFFSET[:, 3])[:, :3]
    for agg in ("mean", "min"):
        ph = adm.physics_for("metal", 41700, "interlaced-xy", 20, True, 80, aggregate=agg)
        pruned = adm.evaluate(ph, c, n, cams, FOCAL, lights)
        full = adm.evaluate(replace(ph, prune=False), c, n, cams, FOCAL, lights)
        assert pruned.admissible.tolist() == full.admissible.tolist()
        assert 0 < full.admissible.sum() < len(faces)  # both kinds of answer occur
