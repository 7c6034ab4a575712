"""The numpy reference engine against the formulas it is built from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import optics
from sim.camera import plate
from sim.camera.numpy_engine import NumpyEngine, screen_side_mm
from sim.camera.quality import Quality
from sim.camera.scene import DIELECTRIC, METAL, Defects, Lighting, Material, Scene
from sim.camera.sensor import STUDY_EXPOSURE, Sensor

WHITE = Lighting("reference", rog_mm=0.1, levels=1)


def _brdf(scene: Scene, nrm, to_light, to_view):
    m = scene.material
    return optics.cook_torrance(nrm, to_light, to_view, n=m.n, k=m.k, m=m.m, s=m.s, albedo=m.albedo)


@pytest.mark.parametrize("mat", [METAL, DIELECTRIC], ids=["metal", "dielectric"])
@pytest.mark.parametrize(("view", "light"), [(0.0, 0.0), (30.0, 30.0), (20.0, 50.0)])
def test_flat_plate_pixel_is_brdf_times_irradiance(mat, view, light):
    scene = Scene(
        material=mat, lighting=WHITE, view_deg=view, light_deg=light, px_per_mm=2.0, irradiance=1.5
    )
    img = NumpyEngine(Quality("one", 1, True, 1)).render(scene.with_(exposure=0.5))
    assert img.dtype == np.float32 and img.shape == (*plate.image_size(scene)[::-1], 3)
    rays = plate.camera_rays(scene, sub=1)
    j, i = img.shape[0] // 2, img.shape[1] // 2
    d = rays.directions[j, i, 0]
    ell = plate.light_direction(scene)
    want = _brdf(scene, np.array([0, 0, 1.0]), ell, -d) * ell[2] * 1.5 * 0.5
    np.testing.assert_allclose(img[j, i], want, rtol=1e-5)
    assert np.all(np.isfinite(img)) and img.min() >= 0


def test_background_is_black_and_images_are_deterministic():
    scene = Scene(px_per_mm=2.0, margin_px=2, view_deg=10.0, light_deg=10.0)
    a = NumpyEngine("draft").render(scene)
    b = NumpyEngine("draft").render(scene)
    assert np.array_equal(a, b)
    assert np.all(a[:2] == 0) and np.all(a[:, :2] == 0) and np.all(a[-2:] == 0)


def test_prefiltered_pattern_matches_dense_point_sampling():
    scene = Scene(
        lighting=Lighting("interlaced-xy", rog_mm=0.1, levels=120),
        px_per_mm=3.0,
        view_deg=20.0,
        light_deg=35.0,
    )
    inner = (slice(2, -2), slice(2, -2))  # the plate's edge is geometry, not the pattern

    def render(sub: int, prefilter: bool) -> np.ndarray:
        return NumpyEngine(Quality("q", sub, prefilter, 1)).render(scene)[inner]

    ref = render(16, True)

    def err(x):
        return float(np.sqrt(np.mean((x - ref) ** 2)) / ref.mean())

    assert err(render(4, True)) < 1e-3
    assert err(render(1, True)) < 5e-3
    # Dense point sampling converges to the same image, slowly (it aliases the 0.1 mm regions).
    assert err(render(32, False)) < 0.03
    assert err(render(1, False)) > 0.5


def test_cheap_path_equals_full_path_where_it_is_chosen():
    for kind in ("crater", "crack"):
        scene = Scene(
            defects=Defects(kind),
            lighting=Lighting("interlaced-xy", rog_mm=0.1, levels=120),
            px_per_mm=15.0,
            view_deg=0.0,
            light_deg=0.2,
            camera_distance_mm=5000.0,  # near-telecentric: little perspective parallax
            exposure=0.3,
        )
        assert not plate.needs_parallax(scene)
        eng = NumpyEngine("standard")
        assert not eng.uses_full_path(scene)
        cheap = Sensor().expose(NumpyEngine("standard", path="cheap").render(scene)).astype(int)
        full = Sensor().expose(NumpyEngine("standard", path="full").render(scene)).astype(int)
        assert np.abs(cheap - full).max() <= 1
        # ...while the defects themselves do show.
        golden = Sensor().expose(eng.render(scene.with_(defects=Defects("none")))).astype(int)
        assert (np.abs(cheap - golden) > 1).any(axis=-1).sum() > 100


def test_full_path_matters_at_oblique_angles():
    for kind, view, light in (("crater", 60.0, 80.0), ("crack", 20.0, 60.0)):
        scene = Scene(
            defects=Defects(kind),
            lighting=Lighting("linear-x", rog_mm=0.1, levels=10),
            px_per_mm=10.0,
            view_deg=view,
            light_deg=light,
            exposure=STUDY_EXPOSURE,
        )
        assert NumpyEngine().uses_full_path(scene)
        cheap = Sensor().expose(NumpyEngine("standard", path="cheap").render(scene)).astype(int)
        full = Sensor().expose(NumpyEngine("standard", path="full").render(scene)).astype(int)
        golden = NumpyEngine("standard").render(scene.with_(defects=Defects("none")))
        changed = (np.abs(full - Sensor().expose(golden).astype(int)) >= 1).any(axis=-1).sum()
        # Parallax and shadows change many of the pixels where the defect shows.
        assert (np.abs(cheap - full) >= 1).any(axis=-1).sum() > 0.1 * changed > 0


def test_colour_defect_darkens_only_the_diffuse_term():
    scene = Scene(lighting=WHITE, px_per_mm=5.0, view_deg=40.0, light_deg=10.0)
    eng = NumpyEngine("draft")
    golden = eng.render(scene)
    colour = eng.render(scene.with_(defects=Defects("colour")))
    diff = golden - colour
    assert diff.min() >= -1e-7
    # Inside a patch the drop is (1 - s)(0.6 - 0.4)/pi x E cos(light).
    j, i = golden.shape[0] // 2, golden.shape[1] // 2
    drop = 0.25 * 0.2 / math.pi * math.cos(math.radians(10))
    assert diff[j, i, 0] == pytest.approx(drop, rel=1e-4)


def test_screen_lambertian_plate_sees_the_screens_solid_angle():
    # A purely diffuse plate (s = 0) under a white screen: radiance = albedo/pi x (E/pi) x the
    # projected solid angle of the screen, computed here by quadrature over the screen.
    lamb = Material("lambert", n=1.5, k=0.0, s=0.0, albedo=0.5)
    scene = Scene(material=lamb, lighting=WHITE, emitter="screen", px_per_mm=1.0)
    img = NumpyEngine(Quality("q", 1, True, 1024)).render(scene)
    side, dist = screen_side_mm(scene), scene.light_distance_mm
    g = (np.arange(800) + 0.5) / 800 * side - side / 2
    xx, yy = np.meshgrid(g, g)
    px = np.array([0.5, 0.5])  # the pixel centre (6, 6) sits at +-0.5 mm from the plate's centre
    r2 = (xx - px[0]) ** 2 + (yy - px[1]) ** 2 + dist**2
    proj = np.sum(dist**2 / r2**2) * (side / 800) ** 2  # integral of cos cos' / r^2 dA
    want = 0.5 / math.pi * (1 / math.pi) * proj
    assert img[5, 6, 0] == pytest.approx(want, rel=0.02)


def test_screen_lobe_integration_converges_and_blurs_the_pattern():
    scene = Scene(
        lighting=Lighting("linear-x", rog_mm=0.6, levels=10),
        emitter="screen",
        px_per_mm=2.0,
        view_deg=30.0,
        light_deg=30.0,
    )
    fine = NumpyEngine(Quality("f", 1, True, 512)).render(scene)
    coarse = NumpyEngine(Quality("c", 1, True, 64)).render(scene)
    inner = (slice(4, -4), slice(4, -4))
    rel = np.sqrt(np.mean((coarse[inner] - fine[inner]) ** 2)) / fine[inner].mean()
    assert rel < 0.05
    # 0.6 mm regions (1.2 px) blur away in the reflection: the image is far smoother than the
    # same pattern projected.
    proj = NumpyEngine("draft").render(scene.with_(emitter="projector"))
    assert np.std(np.diff(fine[inner], axis=1)) < 0.2 * np.std(np.diff(proj[inner], axis=1))


def test_smith_mode_and_extreme_angles_stay_finite():
    for view, light in ((90.0, 90.0), (89.0, 0.0), (0.0, 90.0), (85.0, 85.0)):
        for emitter in ("projector", "screen"):
            scene = Scene(
                defects=Defects("crack"),
                px_per_mm=1.0,
                view_deg=view,
                light_deg=light,
                emitter=emitter,  # type: ignore[arg-type]
            )
            img = NumpyEngine(Quality("q", 1, True, 8), g="smith").render(scene)
            assert np.all(np.isfinite(img)) and img.min() >= 0
