"""sim.camera.plate: the one camera model, the defect geometry and the pattern on the plate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera import plate
from sim.camera.scene import Defects, Lighting, Scene


def test_image_size_covers_the_plate_exactly_at_normal_view():
    s = Scene()
    assert plate.image_size(s) == (180, 180)
    assert plate.image_size(s.with_(px_per_mm=1.0)) == (12, 12)
    assert plate.image_size(s.with_(margin_px=3)) == (186, 186)
    w, h = plate.image_size(s.with_(view_deg=60.0))
    assert 90 <= w <= 94 and h >= 180  # foreshortened across, perspective enlarges the near edge
    w, h = plate.image_size(s.with_(view_deg=90.0))
    assert w >= 1 and h >= 1


@pytest.mark.parametrize("view", [0.0, 30.0, 70.0])
def test_camera_rays_scale_and_centre(view):
    s = Scene(view_deg=view, px_per_mm=5.0)
    cam = plate.camera(s)
    rays = plate.camera_rays(s, sub=1)
    assert rays.directions.shape == (cam.height_px, cam.width_px, 1, 3)
    np.testing.assert_allclose(np.linalg.norm(rays.directions, axis=-1), 1)
    p, hit = plate.intersect_plane(rays.origin_mm, rays.directions)
    assert hit.all()
    # Scale px_per_mm at the centre, along y (perpendicular to the axis for every view).
    j = cam.height_px // 2
    i = cam.width_px // 2
    dy = p[j - 1, i, 0, 1] - p[j, i, 0, 1]
    assert dy == pytest.approx(1 / 5.0, rel=1e-3)
    # The principal point (image centre) looks at the plate's centre.
    centre = p[j - 1 : j + 1, i - 1 : i + 1, 0].mean(axis=(0, 1))
    np.testing.assert_allclose(centre[:2], 0, atol=1e-2 / 5)
    # The pose and intrinsics express the same camera.
    pose = cam.pose()
    np.testing.assert_allclose(pose[:3, 3], rays.origin_mm)
    np.testing.assert_allclose(-pose[:3, 2], cam.forward)
    fx, fy, cx, cy = cam.intrinsics()
    assert fx == fy == pytest.approx(5.0 * s.camera_distance_mm)
    assert (cx, cy) == (cam.width_px / 2, cam.height_px / 2)


def test_supersamples_are_stratified_around_the_pixel_centre():
    s = Scene(px_per_mm=2.0, view_deg=20.0)
    one = plate.camera_rays(s, sub=1).directions[..., 0, :]
    four = plate.camera_rays(s, sub=4).directions
    assert four.shape[2] == 16
    np.testing.assert_allclose(four.mean(axis=2), one, atol=1e-6)
    part = plate.camera_rays(s, sub=2, rows=slice(3, 5))
    np.testing.assert_allclose(part.directions, plate.camera_rays(s, sub=2).directions[3:5])
    assert part.row0 == 3


def test_footprint_matches_finite_differences():
    s = Scene(px_per_mm=3.0, view_deg=50.0)
    rays = plate.camera_rays(s, sub=1)
    p, _ = plate.intersect_plane(rays.origin_mm, rays.directions)
    wx, wy = plate.footprint_mm(s, rays.directions, sub=1)
    j, i = 10, 10
    np.testing.assert_allclose(wx[j, i, 0], p[j, i + 1, 0, 0] - p[j, i, 0, 0], rtol=2e-2)
    np.testing.assert_allclose(wy[j, i, 0], p[j, i, 0, 1] - p[j + 1, i, 0, 1], rtol=2e-2)
    wx2, _ = plate.footprint_mm(s, rays.directions, sub=2)
    np.testing.assert_allclose(wx2, wx / 2)


def test_defect_areas():
    assert plate.defect_area_mm2("crater", 0.6) == pytest.approx(math.pi * 0.09)
    assert plate.defect_area_mm2("crack", 0.6) == pytest.approx(0.06)
    assert plate.defect_area_mm2("colour", 0.6) == pytest.approx(0.36)
    assert plate.defect_area_mm2("none", 0.6) == 0


def _fd_gradient(d, x, y, e=1e-6):
    gx = (plate.height(d, 12, x + e, y) - plate.height(d, 12, x - e, y)) / (2 * e)
    gy = (plate.height(d, 12, x, y + e) - plate.height(d, 12, x, y - e)) / (2 * e)
    return gx, gy


@pytest.mark.parametrize("kind", ["crater", "crack"])
def test_relief_gradient_is_the_derivative_of_the_height(kind):
    d = Defects(kind)
    rng = np.random.default_rng(0)
    c = d.centres_mm(12.0)[rng.integers(0, 25, 2000)]
    x = c[:, 0] + rng.uniform(-0.35, 0.35, 2000)
    y = c[:, 1] + rng.uniform(-0.35, 0.35, 2000)
    h, gx, gy = plate.height_and_gradient(d, 12, x, y)
    fx, fy = _fd_gradient(d, x, y)
    np.testing.assert_allclose(gx, fx, atol=2e-4)
    np.testing.assert_allclose(gy, fy, atol=2e-4)
    assert h.min() >= -plate.DEPTH_MM - 1e-12 and h.max() <= 0


def test_crater_geometry():
    d = Defects("crater")
    assert plate.height(d, 12, np.array(0.0), np.array(0.0)) == pytest.approx(-0.05)
    assert plate.height(d, 12, np.array(0.3), np.array(0.0)) == pytest.approx(0.0, abs=1e-15)
    r = np.linspace(0, 0.3, 3001)
    _, gx, _ = plate.height_and_gradient(d, 12, r, np.zeros_like(r))
    assert math.degrees(math.atan(np.abs(gx).max())) == pytest.approx(14.7, abs=0.1)
    # 25 craters on the 5 x 5 grid, none elsewhere.
    assert plate.height(d, 12, np.array(1.2), np.array(1.2)) == 0
    for cx, cy in d.centres_mm(12.0):
        assert plate.height(d, 12, np.array(cx), np.array(cy)) == pytest.approx(-0.05)


def test_crack_geometry_runs_along_y_and_tapers():
    d = Defects("crack")
    h = lambda x, y: float(plate.height(d, 12, np.array(x), np.array(y)))  # noqa: E731
    assert h(0.0, 0.0) == pytest.approx(-0.05)
    assert h(0.0, 0.25) == pytest.approx(-0.05)  # full depth until the taper
    assert h(0.0, 0.275) == pytest.approx(-0.025)  # halfway down the taper
    assert h(0.0, 0.3) == 0 and h(0.05, 0.0) == pytest.approx(0, abs=1e-15)
    assert h(0.025, 0.0) == pytest.approx(-0.025)
    nrm = plate.normal(d, 12, np.array([0.025]), np.array([0.0]))
    # The wall tilts in the plane of incidence (x-z), at the profile's steepest 57.5 deg.
    assert abs(nrm[0, 1]) < 1e-12
    assert math.degrees(math.acos(nrm[0, 2])) == pytest.approx(57.5, abs=0.1)


def test_colour_albedo_and_explicit_positions():
    s = Scene(defects=Defects("colour"))
    a = plate.albedo(s, np.array([0.0, 0.29, 0.31, 2.4]), np.array([0.0, 0.29, 0.0, 2.4]))
    np.testing.assert_allclose(a, [0.4, 0.4, 0.6, 0.4])
    moved = Defects("crater", positions_mm=((0.5, -0.5), (3.0, 3.0)))
    assert plate.height(moved, 12, np.array(0.5), np.array(-0.5)) == pytest.approx(-0.05)
    assert plate.height(moved, 12, np.array(0.0), np.array(0.0)) == 0
    flat = Defects("colour")
    h, gx, gy = plate.height_and_gradient(flat, 12, np.zeros(3), np.zeros(3))
    assert not h.any() and not gx.any() and not gy.any()


def test_needs_parallax_rule():
    base = Scene(defects=Defects("crater"), px_per_mm=15.0)
    assert not plate.needs_parallax(base.with_(defects=Defects("colour"), view_deg=80.0))
    assert not plate.needs_parallax(base.with_(defects=Defects("none"), light_deg=80.0))
    assert plate.needs_parallax(base.with_(view_deg=40.0))
    assert plate.needs_parallax(base.with_(light_deg=90.0))
    # At 300 mm the corner rays are 1.6 deg off the normal: 1.4 um of parallax, 2% of a pixel.
    assert plate.needs_parallax(base)
    # A distant (near-telecentric) camera: 0.05 mm x tan(0.2 deg) = 0.17 um, below 1/256 of a
    # 67 um pixel and of a 0.1 mm region.
    far = base.with_(camera_distance_mm=5000.0)
    assert plate.max_view_angle_deg(far) == pytest.approx(0.097, abs=1e-3)
    assert not plate.needs_parallax(far.with_(view_deg=0.1, light_deg=0.2))
    assert plate.needs_parallax(far.with_(view_deg=3.0, light_deg=3.0))


def test_pattern_regions_and_exact_box_means():
    s = Scene(lighting=Lighting("linear-x", rog_mm=0.6, levels=10))
    pat = plate.plate_pattern(s)
    assert pat.values.shape == (20, 20, 3)
    # Region (0, 0) is at the top-left of the plate; linear-x varies along x only.
    np.testing.assert_allclose(pat.lookup(np.array(-5.9), np.array(5.9)), pat.values[0, 0])
    np.testing.assert_allclose(pat.lookup(np.array(-5.1), np.array(-5.9)), pat.values[19, 1])
    # A box exactly on one region gives its value; any box gives the brute-force mean.
    np.testing.assert_allclose(
        pat.box_mean(np.array(-5.7), np.array(5.7), np.array(0.6), np.array(0.6)), pat.values[0, 0]
    )
    rng = np.random.default_rng(2)
    for _ in range(5):
        cx, cy = rng.uniform(-5, 5, 2)
        wx, wy = rng.uniform(0.05, 1.5, 2)
        xs = cx + (np.arange(400) + 0.5) / 400 * wx - wx / 2
        ys = cy + (np.arange(400) + 0.5) / 400 * wy - wy / 2
        brute = pat.lookup(xs[None, :], ys[:, None]).mean(axis=(0, 1))
        got = pat.box_mean(np.array(cx), np.array(cy), np.array(wx), np.array(wy))
        np.testing.assert_allclose(got, brute, atol=2e-3)
    # Far outside (a grazing light's shifted look-up) the edge region extends, finite.
    far = pat.box_mean(np.array(1e15), np.array(0.0), np.array(0.1), np.array(0.1))
    np.testing.assert_allclose(far, pat.values[9, 19], atol=1e-6)


def test_reference_and_grey_patterns():
    ref = plate.plate_pattern(Scene(lighting=Lighting("reference", rog_mm=0.1, levels=1)))
    assert np.all(ref.values == 1)
    grey = plate.plate_pattern(Scene(lighting=Lighting("linear-x", 0.3, 10, colour=False)))
    assert np.all(grey.values[..., 0] == grey.values[..., 2])


def test_view_ray_march_lands_on_the_relief():
    d = Defects("crater")
    p0 = np.array([[0.0, 0.0, 0.0], [0.1, 0.05, 0.0], [1.0, 1.0, 0.0]])
    for ang in (0.0, 45.0, 85.0):
        a = math.radians(ang)
        dirs = np.tile([math.sin(a), 0.0, -math.cos(a)], (3, 1))
        hit = plate.march_view_rays(d, 12, p0, dirs)
        np.testing.assert_allclose(hit[:, 2], plate.height(d, 12, hit[:, 0], hit[:, 1]), atol=1e-8)
        np.testing.assert_allclose(hit[2], p0[2])  # outside the crater: the plane itself
    vertical = plate.march_view_rays(d, 12, p0[:1], np.array([[0.0, 0.0, -1.0]]))
    assert vertical[0, 2] == pytest.approx(-0.05, abs=1e-8)


def test_shadows_and_shifted_pattern_point():
    d = Defects("crack")
    p = np.array([[-0.02, 0.0, float(plate.height(d, 12, np.array(-0.02), np.array(0.0)))]])
    low = np.array([math.sin(math.radians(80)), 0, math.cos(math.radians(80))])
    assert plate.shadowed(d, 12, p, low)[0]  # the +x wall blocks a low light from +x
    assert not plate.shadowed(d, 12, p, np.array([0.0, 0.0, 1.0]))[0]
    assert not plate.shadowed(d, 12, np.array([[1.0, 1.0, 0.0]]), low)[0]
    q = plate.pattern_point(np.array([0.0, 0.0, -0.05]), low)
    assert q[0] == pytest.approx(0.05 * math.tan(math.radians(80)))
