"""The cell camera twin's GL mesh renderer against its numpy/embree reference, on small images.

Agreement is checked as a relative RMSE over the image and as the share of pixels that differ
by more than a small tolerance (float32 GL against float64 numpy differ where a ray grazes a
face edge or a texel boundary, so a few pixels may disagree; the means must not).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from cell import patterns
from sim.camera import mesh_renderer
from sim.camera.mesh_reference import NumpyMeshRenderer
from sim.camera.mesh_renderer import MeshRenderer
from sim.camera.mesh_scene import (
    Intrinsics,
    MeshPart,
    MeshScene,
    Projector,
    look_at,
    plate_defect,
    plate_part,
    uniform_image,
)

SIZE = 48
INTR = Intrinsics(SIZE, SIZE, SIZE / 14.0 * 300.0, SIZE / 2, SIZE / 2)  # 14 mm across at 300 mm


def _pattern() -> np.ndarray:
    rgb = patterns.rgb_grid("interlaced-xy", 40, 40, 40).astype(np.float32)
    return np.repeat(np.repeat(rgb, 2, 0), 2, 1)  # 80 x 80 projector pixels, 2 x 2 per region


def _in_plane(angle_deg: float, side: float, distance: float = 300.0) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([side * distance * math.sin(a), 0.0, distance * math.cos(a)])


def scene_for(part: MeshPart, view_deg: float, light_deg: float, image=None) -> MeshScene:
    cam = look_at(_in_plane(view_deg, -1), (0, 0, 0))
    proj = Projector(
        look_at(_in_plane(light_deg, +1), (0, 0, 0)),
        _pattern() if image is None else image,
        throw=300.0 / 16.0,
    )
    return MeshScene(part, INTR, cam, proj, exposure=1.0)


@pytest.fixture(scope="module")
def gl():
    renderers = {q: MeshRenderer(q) for q in ("draft", "standard")}
    yield renderers
    for r in renderers.values():
        r.close()


def assert_close(a: np.ndarray, b: np.ndarray, rel_rmse: float = 2e-3, frac: float = 0.02):
    assert a.shape == b.shape and a.dtype == np.float32
    assert np.all(np.isfinite(a)) and a.min() >= 0
    scale = float(b.mean())
    assert scale > 0, "reference image is black: the scene is wrong"
    err = float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2))) / scale
    off = np.abs(a - b) > 1e-3 * scale + 1e-4 * np.abs(b)
    assert err < rel_rmse, f"relative RMSE {err:.2e}"
    assert off.mean() < frac, f"{off.mean():.1%} of pixels differ"


@pytest.mark.parametrize("material", ["metal", "dielectric"])
@pytest.mark.parametrize(("view", "light"), [(30.0, 30.0), (20.0, 50.0)])
def test_flat_plate_matches_reference(gl, material, view, light):
    quality = "standard"
    scene = scene_for(plate_part(material), view, light)
    assert_close(gl[quality].render(scene), NumpyMeshRenderer(quality).render(scene))


def test_bright_field_is_brighter_than_off_specular(gl):
    bright = gl["draft"].render(scene_for(plate_part("metal"), 30, 30))
    off = gl["draft"].render(scene_for(plate_part("metal"), 20, 50))
    assert bright.mean() > 10 * off.mean()


@pytest.mark.parametrize("kind", ["crater", "crack", "colour"])
def test_each_defect_kind_matches_reference_and_shows(gl, kind):
    golden = plate_part("dielectric")
    # off the pixel grid: a 0.1 mm groove between sub-samples would be missed (point-sampled relief)
    part = golden.with_defects([plate_defect(kind, 0.1, 0.1, size_mm=2.0)])
    scene = scene_for(part, 20, 20, image=uniform_image(80, 80))
    img = gl["standard"].render(scene)
    assert_close(img, NumpyMeshRenderer("standard").render(scene))
    base = gl["standard"].render(scene_for(golden, 20, 20, image=uniform_image(80, 80)))
    changed = np.abs(img - base).max(axis=-1) > 1e-3 * base.mean()
    c = SIZE // 2
    assert changed[c - 4 : c + 4, c - 4 : c + 4].any(), "defect not visible at the centre"
    assert not changed[:6].any(), "defect leaks far from its centre"


def test_defect_on_a_tilted_face_follows_the_surface(gl):
    # the same crater on a plate rotated 25 deg about y: the defect moves with the surface
    rot = trimesh.transformations.rotation_matrix(math.radians(25), [0, 1, 0])
    golden = plate_part("metal")
    mesh = trimesh.Trimesh(golden.vertices_mm, golden.faces, process=False)
    mesh.apply_transform(rot)
    tilted = MeshPart.from_trimesh("tilted", mesh, golden.material)
    part = tilted.with_defects([tilted.defect_at("crater", rot[:3, :3] @ [1.0, 1.0, 0.0], 1.5)])
    scene = scene_for(part, 0, 40, image=uniform_image(80, 80))
    assert_close(gl["standard"].render(scene), NumpyMeshRenderer("standard").render(scene))


def _blocked_plate() -> MeshPart:
    plate = plate_part("dielectric")
    block = trimesh.creation.box((2.0, 8.0, 3.0))
    block.apply_translation((0.0, 0.0, 1.5))
    mesh = trimesh.util.concatenate(
        [trimesh.Trimesh(plate.vertices_mm, plate.faces, process=False), block]
    )
    return MeshPart.from_trimesh("plate+block", mesh, plate.material)


def test_shadowed_face_is_dark_in_both(gl):
    part = _blocked_plate()
    scene = scene_for(part, 0, 45, image=uniform_image(80, 80))
    img = gl["draft"].render(scene)
    ref = NumpyMeshRenderer("draft").render(scene)
    assert_close(img, ref, rel_rmse=0.05, frac=0.03)  # shadow-map edges vs shadow rays
    # the block's shadow falls on the -x side of it (the light comes from +x): x in -4..-1 mm
    ids = NumpyMeshRenderer("draft").face_ids(scene)
    top = np.isin(ids, [0, 1])
    px_per_mm = INTR.focal_px / 300.0
    col = lambda x: int(SIZE / 2 + x * px_per_mm)  # noqa: E731
    rows = slice(SIZE // 2 - 3, SIZE // 2 + 3)
    shadow = (slice(None), slice(col(-3.5), col(-1.5)))
    lit = (slice(None), slice(col(-6.0), col(-5.0)))
    assert top[rows][shadow].all() and top[rows][lit].all()
    for im in (img, ref):
        assert im[rows][shadow].max() == 0.0, "a shadowed face is lit"
        assert im[rows][lit].min() > 0.0, "a lit face is dark"


def test_face_ids_match_ray_casting(gl):
    part = _blocked_plate()
    scene = scene_for(part, 35, 45)
    ids = gl["draft"].face_ids(scene)
    ref = NumpyMeshRenderer("draft").face_ids(scene)
    assert ids.dtype == np.int32 and ids.shape == (SIZE, SIZE)
    assert (ids == ref).mean() > 0.98
    assert set(np.unique(ids)) >= {-1, 0, 1}


# pyrender's 8-bit read-back calls numpy's deprecated tostring() inside PyOpenGL 3.1.0
@pytest.mark.filterwarnings("ignore:tostring:DeprecationWarning")
def test_face_ids_agree_with_the_planners_renderer(gl):
    faceid = pytest.importorskip("sim.camera.faceid")
    part = _blocked_plate()
    scene = scene_for(part, 35, 45)
    ours = gl["draft"].face_ids(scene)
    with faceid.FaceIdRenderer(part.mesh, SIZE, SIZE, INTR.focal_px) as theirs:
        other = theirs.render(scene.camera_pose)
    known = other >= 0  # theirs marks multisampled border pixels -1
    assert known.mean() > 0.5
    assert (ours[known] == other[known]).mean() > 0.98


def test_tiled_render_equals_one_tile(gl, monkeypatch):
    scene = scene_for(plate_part("metal").with_defects([plate_defect("crack", 1, 1)]), 25, 25)
    whole = gl["standard"].render(scene)
    monkeypatch.setattr(mesh_renderer, "MAX_TILE_PX", 20)
    with MeshRenderer("standard") as small_tiles:
        tiled = small_tiles.render(scene)
    # the same fragments through a shifted projection: equal up to float32 rounding
    np.testing.assert_allclose(tiled, whole, rtol=1e-3, atol=1e-3 * float(whole.mean()))


def test_grazing_view_is_finite(gl):
    scene = scene_for(plate_part("metal"), 89.9, 89.0)
    img = gl["draft"].render(scene)
    assert np.all(np.isfinite(img)) and img.min() >= 0


def test_scene_json_round_trip_keeps_the_hash():
    part = plate_part("metal").with_defects([plate_defect("crater", 1.0, -2.0)])
    scene = scene_for(part, 10, 30)
    back = MeshScene.from_json(scene.to_json())
    assert back.scene_hash() == scene.scene_hash()
    assert back.part.defects == part.defects
    np.testing.assert_array_equal(back.projector.image, scene.projector.image)


@pytest.mark.parametrize("smooth", [False, True])
def test_emblem_mesh_matches_reference(gl, smooth):
    emblem = pytest.importorskip("cell.planning.emblem")
    from sim.camera.scene import METAL

    part = MeshPart.from_trimesh("emblem", emblem.emblem_mesh(), METAL, smooth=smooth)
    part = part.with_defects([part.defect_at("crater", (0.0, 20.0, 10.0), 1.5)])
    intr = Intrinsics.from_fov(64, 64, 2 * math.degrees(math.atan(60 / 300)))
    scene = MeshScene(
        part,
        intr,
        look_at(_in_plane(20, -1), (0, 0, 0)),
        Projector(look_at(_in_plane(20, +1), (0, 0, 0)), uniform_image(128, 128), throw=1.5),
    )
    img = gl["draft"].render(scene)
    ref = NumpyMeshRenderer("draft").render(scene)
    # a glint on a facet can flip where GL and embree pick different faces at an edge pixel,
    # so the check is the share of differing pixels, not the RMSE
    off = np.abs(img - ref) > 1e-3 * float(ref.mean()) + 1e-4 * np.abs(ref)
    assert off.mean() < 0.01
    assert (gl["draft"].face_ids(scene) == NumpyMeshRenderer("draft").face_ids(scene)).mean() > 0.99


def test_emblem_file_keeps_the_planners_face_order(gl):
    from pathlib import Path

    from sim.camera.mesh_scene import load_part

    path = Path(__file__).resolve().parent.parent / "recipes" / "parts" / "emblem.ply"
    if not path.is_file():
        pytest.skip("recipes/parts/emblem.ply not there")
    planner = pytest.importorskip("cell.planning.parts")
    part = load_part(str(path), "metal")
    theirs = planner.load_mesh(path)
    np.testing.assert_array_equal(part.faces, np.asarray(theirs.faces))
    np.testing.assert_allclose(part.vertices_mm, np.asarray(theirs.vertices))


def test_smith_g_and_point_sampling_match_reference():
    from sim.camera.quality import Quality

    point = Quality("point", supersample=2, prefilter=False, lobe_samples=1)
    scene = scene_for(plate_part("metal"), 82, 82).with_(g="smith")  # G models differ near grazing
    with MeshRenderer(point) as r:
        img = r.render(scene)
    assert_close(img, NumpyMeshRenderer(point).render(scene))
    v_cavity = NumpyMeshRenderer(point).render(scene.with_(g="v-cavity"))
    assert not np.allclose(img, v_cavity, rtol=1e-3)  # the define took effect


@pytest.mark.parametrize(
    ("material", "kind", "view", "light", "tol"),
    [
        ("metal", "none", 30, 30, 1e-3),
        ("dielectric", "none", 20, 50, 1e-3),
        ("dielectric", "colour", 10, 30, 1e-3),
        ("metal", "crack", 25, 25, 1e-3),
        # the plate engine takes its parallax path here; the mesh twin has normals only
        ("metal", "crater", 30, 30, 1e-2),
    ],
)
def test_plate_agrees_with_the_study_plate_engine(gl, material, kind, view, light, tol):
    """The cell twin on a (thin) plate under a distant projector is the study's plate scene:
    same camera, same irradiance and exposure, same BRDF and defects."""
    from sim.camera import plate
    from sim.camera.numpy_engine import NumpyEngine
    from sim.camera.quality import Quality
    from sim.camera.scene import MATERIALS, Defects, Lighting, Scene

    study = Scene(
        material=MATERIALS[material],
        lighting=Lighting(kind="reference", rog_mm=0.3, levels=1),
        defects=Defects(kind=kind),
        view_deg=view,
        light_deg=light,
        px_per_mm=5.0,
    )
    # The twin samples the relief per sub-sample (2 x 2 at standard); so does this reference
    # (the plate preset's defect-pitch strata are not in the mesh twin).
    ref = NumpyEngine(quality=Quality("standard-2x2", 2, True, 64)).render(study)
    cam = plate.camera(study)
    w, h = cam.width_px, cam.height_px
    far = 1e5  # a projector this far is collimated over the plate to 6e-5 rad
    centres = study.defects.centres_mm(study.plate_mm) if kind != "none" else []
    part = plate_part(
        material, thickness_mm=1e-3, defects=[plate_defect(kind, x, y) for x, y in centres]
    )
    scene = MeshScene(
        part,
        Intrinsics(w, h, cam.focal_px, w / 2, h / 2),
        look_at(cam.origin_mm, (0, 0, 0)),
        Projector(look_at(_in_plane(light, +1, far), (0, 0, 0)), uniform_image(32, 32), far / 20),
        exposure=study.exposure,
        reference_mm=far,
    )
    img = gl["standard"].render(scene)
    inner = (slice(2, h - 2), slice(2, w - 2))  # the plate's edge pixels see its 1 um side
    assert_close(img[inner], ref[inner], rel_rmse=tol, frac=0.1)
