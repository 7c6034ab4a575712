"""Mitsuba 3 and the numpy reference render the same scenes to the same numbers.

Compared over pixels whose whole footprint lies on the plate (at the plate's edge the fast
engines' n x n sub-samples quantise partial coverage, a sampling question the trade-off bench
measures, not a physics one). Mitsuba uses Smith G, so the numpy engine runs with g="smith".
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera import plate
from sim.camera.numpy_engine import NumpyEngine
from sim.camera.quality import Quality
from sim.camera.scene import DIELECTRIC, METAL, Defects, Lighting, Scene

mitsuba_engine = pytest.importorskip("sim.camera.mitsuba_engine")
pytest.importorskip("mitsuba")


def interior(scene: Scene) -> np.ndarray:
    """Pixels whose neighbours' sub-samples (8 x 8 each) all land on the plate too, so that
    the pixel's whole box is on the part."""
    rays = plate.camera_rays(scene, sub=8)
    p, hit = plate.intersect_plane(rays.origin_mm, rays.directions)
    full = (hit & plate.on_plate(scene, p[..., 0], p[..., 1])).all(axis=-1)
    out = full.copy()
    out[1:] &= full[:-1]
    out[:-1] &= full[1:]
    out[:, 1:] &= full[:, :-1]
    out[:, :-1] &= full[:, 1:]
    out[0], out[-1], out[:, 0], out[:, -1] = False, False, False, False
    return out


def rel_rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a[mask] - b[mask]) ** 2)) / b[mask].mean())


@pytest.fixture(scope="module")
def mitsuba():
    return mitsuba_engine.MitsubaEngine(spp=1024)


SCENES = {
    # bright field (mirror) and off-specular, both materials, patterns with sharp regions
    "metal-bright": Scene(METAL, Lighting("linear-x", 0.6, 10), view_deg=30.0, light_deg=30.0),
    "metal-off": Scene(METAL, Lighting("interlaced-xy", 0.3, 40), view_deg=20.0, light_deg=50.0),
    "dielectric-bright": Scene(
        DIELECTRIC, Lighting("interlaced-x", 0.3, 40), view_deg=40.0, light_deg=40.0
    ),
    "dielectric-off": Scene(
        DIELECTRIC, Lighting("linear-xy", 0.6, 10), view_deg=10.0, light_deg=60.0
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENES))
def test_projector_scenes_agree(mitsuba, name):
    scene = SCENES[name].with_(px_per_mm=2.0)
    m = mitsuba.render(scene)
    n = NumpyEngine("fine", g="smith").render(scene)
    assert m.shape == n.shape and m.dtype == np.float32
    mask = interior(scene)
    assert mask.sum() > 100
    # Inside the part both integrate the same pixel box; what is left is Mitsuba's noise.
    assert rel_rmse(m, n, mask) < 0.01
    assert m[mask].mean() == pytest.approx(n[mask].mean(), rel=2e-3)


@pytest.mark.slow
def test_uniform_light_agrees_to_float_precision(mitsuba):
    scene = Scene(METAL, Lighting("reference", 0.1, 1), view_deg=30.0, light_deg=30.0)
    scene = scene.with_(px_per_mm=1.0)
    m = mitsuba.render(scene)
    n = NumpyEngine(Quality("q", 2, True, 1), g="smith").render(scene)
    assert rel_rmse(m, n, interior(scene)) < 1e-4


@pytest.mark.slow
def test_crater_normal_map_agrees(mitsuba):
    scene = Scene(
        METAL,
        Lighting("reference", 0.1, 1),
        Defects("crater"),
        view_deg=20.0,
        light_deg=25.0,
        px_per_mm=4.0,
    )
    m = mitsuba.render(scene)
    n = NumpyEngine("fine", g="smith", path="cheap").render(scene)
    mask = interior(scene)
    assert rel_rmse(m, n, mask) < 0.01
    golden = NumpyEngine("fine", g="smith").render(scene.with_(defects=Defects("none")))
    # The craters show, in the same pixels, in both engines.
    dm = np.abs(m - golden).max(axis=-1) > 0.05
    dn = np.abs(n - golden).max(axis=-1) > 0.05
    assert dn.sum() > 50 and (dm & dn).sum() > 0.9 * dn.sum()


@pytest.mark.slow
def test_screen_scene_agrees():
    scene = Scene(
        METAL,
        Lighting("reference", 0.6, 1),
        view_deg=30.0,
        light_deg=30.0,
        px_per_mm=1.0,
        emitter="screen",
    )
    m = mitsuba_engine.MitsubaEngine(spp=1024).render(scene)
    n = NumpyEngine(Quality("q", 2, True, 256), g="smith").render(scene)
    mask = interior(scene)
    assert m[mask].mean() == pytest.approx(n[mask].mean(), rel=0.01)
    assert rel_rmse(m, n, mask) < 0.03


def test_construction_imports_nothing_and_checks_spp():
    eng = mitsuba_engine.MitsubaEngine(spp=4)
    assert eng.variant_used is None
    with pytest.raises(ValueError):
        mitsuba_engine.MitsubaEngine(spp=0)
