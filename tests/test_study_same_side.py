"""Lighting on the camera's side (negative light_deg): the geometry of a cell whose projector
rides beside the camera. The engines agree there as on the study's opposite-side geometry, and the
study's sweep and exposure options take it."""

import numpy as np
import pytest

from sim.camera.gl_engine import GlEngine
from sim.camera.numpy_engine import NumpyEngine
from sim.camera.scene import DIELECTRIC, Defects, Lighting, Scene
from sim.camera.sensor import STUDY_EXPOSURE
from sim.study import sweep as sw

SAME_SIDE = {
    "metal-sameside-crater-15": Scene(
        view_deg=30, light_deg=-20, px_per_mm=15.0, defects=Defects("crater"),
        lighting=Lighting("interlaced-xy", 0.6, 20),
    ),
    "dielectric-sameside-crack-5": Scene(
        material=DIELECTRIC, view_deg=40, light_deg=-50, px_per_mm=5.0,
        defects=Defects("crack"), lighting=Lighting("interlaced-xy", 0.3, 40),
    ),
}  # fmt: skip


@pytest.fixture(scope="module")
def gl_draft():
    with GlEngine("draft") as eng:
        yield eng


@pytest.mark.parametrize("name", sorted(SAME_SIDE))
def test_same_side_images_match_numpy_reference(name, gl_draft):
    scene = SAME_SIDE[name]
    got = gl_draft.render(scene)
    ref = NumpyEngine("draft").render(scene)
    assert got.shape == ref.shape and np.isfinite(got).all()
    rel = np.sqrt(np.mean((got.astype(np.float64) - ref) ** 2)) / ref.mean()
    assert rel < 1e-3
    dn = lambda a: np.rint(np.clip(a, 0, 1) * 255).astype(int)  # noqa: E731
    assert np.abs(dn(got) - dn(ref)).max() <= 1


def test_same_side_light_is_off_the_mirror(gl_draft):
    """Camera at 30 deg: a light at +30 (opposite side) is the mirror, at -30 (beside the
    camera) retro-reflection, far from it: the metal's golden plate is much darker there."""
    mirror = gl_draft.render(Scene(view_deg=30, light_deg=30, px_per_mm=2.0)).mean()
    beside = gl_draft.render(Scene(view_deg=30, light_deg=-30, px_per_mm=2.0)).mean()
    assert beside < 0.2 * mirror


def test_sweep_takes_same_side_angles_and_an_exposure():
    s = sw.Sweep(
        materials=("metal",), patterns=("interlaced-xy",), rog_mm=(0.6,), scales=(15.0,),
        view_deg=(30.0,), light_deg=(-30.0, 30.0), exposure=4.17 * STUDY_EXPOSURE,
    )  # fmt: skip
    cases = list(s.cases())
    assert [c.light_deg for c in cases] == [-30.0, 30.0]
    assert all(c.scene().exposure == pytest.approx(4.17 * STUDY_EXPOSURE) for c in cases)
    with pytest.raises(ValueError, match="lighting angles"):
        sw.Sweep(light_deg=(-95.0,))
    with pytest.raises(ValueError, match="viewing angles"):
        sw.Sweep(view_deg=(-10.0,))
    with pytest.raises(ValueError, match="exposure"):
        sw.Sweep(exposure=0.0)
