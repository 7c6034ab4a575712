"""The mesh renderers under a pattern screen seen in reflection: the GL port against the numpy
fast method (the same numbers in float32) and against the reference integral (a stated
tolerance), defects acting on the mirrored ray, and the scene's serialisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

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
from sim.camera.scene import METAL
from sim.screen_reflection import ScreenSource

SIZE = 40
INTR = Intrinsics(SIZE, SIZE, SIZE / 14.0 * 300.0, SIZE / 2, SIZE / 2)  # 14 mm at 300 mm


def screen_pose(centre, towards_part, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    z = np.asarray(towards_part, float)
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(up, float), z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, centre
    return pose


def pattern(period_px: int = 40) -> np.ndarray:
    yy, xx = np.mgrid[0:200, 0:300]
    half = period_px // 2
    return np.stack([(xx // half) % 2, (yy // half) % 2, np.full_like(xx, 1) * 0.5], -1).astype(
        np.float32
    )


def screen(image=None, height_mm: float = 150.0) -> ScreenSource:
    """A 300 x 200 mm screen above the part, facing it (a tool-mounted head's geometry)."""
    img = pattern() if image is None else image
    return ScreenSource(screen_pose([0, 0, height_mm], [0, 0, -1]), (300.0, 200.0), img, 1.0)


def sphere_part() -> MeshPart:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=6.0)
    return MeshPart.from_trimesh("sphere", mesh, METAL, (), True)


def scene_of(part: MeshPart, scr: ScreenSource | None = None, view_deg: float = 4.0) -> MeshScene:
    a = math.radians(view_deg)
    cam = look_at([300 * math.sin(a), 0, 300 * math.cos(a)], [0, 0, 0])
    return MeshScene(part, INTR, cam, None, screen=screen() if scr is None else scr)


def rel_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


@pytest.fixture(scope="module")
def gl():
    r = MeshRenderer("draft")
    yield r
    r.close()


def test_a_scene_has_one_light():
    part = plate_part()
    cam = look_at([0, 0, 300], [0, 0, 0])
    proj = Projector(look_at([60, 0, 300], [0, 0, 0]), uniform_image())
    with pytest.raises(ValueError, match="one light"):
        MeshScene(part, INTR, cam, None)
    with pytest.raises(ValueError, match="one light"):
        MeshScene(part, INTR, cam, proj, screen=screen())
    assert MeshScene(part, INTR, cam, proj).screen is None


def test_a_projector_scene_serialises_as_before():
    """No ``screen`` key in a projector scene: its JSON and hash are what they were."""
    part = plate_part()
    proj = Projector(look_at([60, 0, 300], [0, 0, 0]), uniform_image())
    s = MeshScene(part, INTR, look_at([0, 0, 300], [0, 0, 0]), proj)
    assert "screen" not in s.to_dict(arrays=False)
    assert MeshScene.from_json(s.to_json()).scene_hash() == s.scene_hash()


def test_a_screen_scene_round_trips_and_hashes_its_light():
    s = scene_of(plate_part())
    back = MeshScene.from_json(s.to_json())
    assert back.scene_hash() == s.scene_hash()
    np.testing.assert_array_equal(back.screen.image, s.screen.image)
    moved = scene_of(plate_part(), screen(height_mm=160.0))
    other = scene_of(plate_part(), screen(pattern(60)))
    assert len({s.scene_hash(), moved.scene_hash(), other.scene_hash()}) == 3


def test_gl_is_the_numpy_fast_method_in_float32(gl):
    scene = scene_of(sphere_part())
    img = gl.render(scene)
    fast = NumpyMeshRenderer("draft", screen_method="fast").render(scene)
    assert img.max() > 0.1
    assert rel_rmse(img, fast) < 1e-4  # measured 7e-7


def test_gl_agrees_with_the_reference_integral(gl):
    """Stated tolerance: 3 % relative RMSE on a sphere that reflects the whole screen and its
    surroundings (measured 1.7 % with 1024 reference samples, part of it their noise)."""
    scene = scene_of(sphere_part())
    img = gl.render(scene)
    ref = NumpyMeshRenderer("draft", screen_samples=512).render(scene)
    assert rel_rmse(img, ref) < 0.03


def test_a_crater_changes_the_reflected_pattern(gl):
    """The crater's walls bend the mirrored ray across the stripes: the image changes there by
    a large share of the stripes' contrast, and nowhere away from it."""
    part = plate_part()
    crater = part.with_defects([plate_defect("crater", 0.0, 0.0, 1.2)])
    scr = screen(pattern(60), height_mm=120.0)
    plain = gl.render(scene_of(part, scr, view_deg=0.0))
    with_crater = gl.render(scene_of(crater, scr, view_deg=0.0))
    diff = np.abs(with_crater - plain).max(axis=-1)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    near = np.hypot(xx - SIZE / 2 + 0.5, yy - SIZE / 2 + 0.5) < 3
    assert diff[near].max() > 0.2 * plain.max()
    assert diff[~near].max() < 1e-6
    ref = NumpyMeshRenderer("draft", screen_method="fast").render(scene_of(crater, scr, 0.0))
    assert rel_rmse(with_crater, ref) < 1e-3


async def test_the_camera_twin_renders_a_tool_mounted_screen():
    """SimCamera with a screen light: the screen rides on the tool at the mount, readable from
    the part, its framebuffer the pattern source's image; the frame shows its reflection."""
    from cell.clock import ManualClock
    from sim.camera.twin import ProjectorView, SimCamera

    cam_pose = look_at((0.0, 0.0, 300.0), (0.0, 0.0, 0.0))
    white = ProjectorView(np.ones((108, 192, 3), np.float32), 1.0, 1)

    async def pose():
        return cam_pose

    async def pattern():
        return white

    mount = np.eye(4)
    mount[2, 3] = -20.0  # 20 mm behind the camera centre, facing the part
    twin = SimCamera(
        plate_part("metal"), INTR, pose, pattern, engine="gl", quality="draft",
        clock=ManualClock(0.0), projector_offset=mount, screen_size_mm=(345.6, 194.4), ideal=True,
    )  # fmt: skip
    await twin.connect()
    try:
        scene = twin.scene(cam_pose, white)
        assert scene.projector is None and scene.screen is not None
        # readable from the part: the image's right is the camera's left, its up the camera's up
        np.testing.assert_allclose(scene.screen.axes[0], -cam_pose[:3, 0], atol=1e-12)
        np.testing.assert_allclose(scene.screen.axes[1], -cam_pose[:3, 1], atol=1e-12)
        np.testing.assert_allclose(scene.screen.centre, [0, 0, 320.0], atol=1e-9)
        frame = await twin.capture()
        assert frame.metadata["scene_hash"] == scene.scene_hash()
        assert np.asarray(frame.image).mean() > 5  # the plate mirrors the white screen
    finally:
        await twin.close()


def test_msaa_antialiases_the_screen_pass_edges_only():
    """screen_msaa=4 samples coverage 4 times a pixel: where one face covers a pixel and its
    neighbours the image is the same; along the silhouette it comes closer to a finely
    supersampled one."""
    from sim.camera.quality import Quality

    plate = scene_of(plate_part(), view_deg=10.0)
    with MeshRenderer("draft", screen_msaa=4) as r:
        ms = r.render(plate)
    with MeshRenderer("draft") as r:
        plain = r.render(plate)
        ids = r.face_ids(plate)
    one_face = ids >= 0
    for axis in (0, 1):
        for shift in (1, -1):
            one_face &= np.roll(ids, shift, axis) == ids
    assert one_face.sum() > 0.5 * SIZE * SIZE
    np.testing.assert_allclose(ms[one_face], plain[one_face], rtol=1e-4, atol=1e-6)
    # along the plate's silhouette (a few large faces) the coverage is sampled better (the rest
    # of the error is the pattern varying inside pixels, which MSAA does not sample); where
    # faces are smaller than pixels (a fine sphere) MSAA's coverage-weighted shading at face
    # centroids is worse than the pixel centre (measured 3.5 % against 1.0 %): for large faces
    with MeshRenderer(Quality("8x8", 8, True, 16)) as r:
        fine = r.render(plate)
    assert rel_rmse(ms, fine) < 0.9 * rel_rmse(plain, fine)  # measured 3.5 % against 4.2 %
    with pytest.raises(ValueError, match="screen_msaa"):
        MeshRenderer(screen_msaa=8)
