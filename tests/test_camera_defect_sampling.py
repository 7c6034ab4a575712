"""Defect-footprint supersampling (Quality.defect_pitch_mm, sim.camera.defect_sampling): the
numpy reference's split (flat plate at n x n + defect strata at a pitch), its invariants, its
convergence, and the GL shader's port of it against the reference."""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera import defect_sampling as ds
from sim.camera import plate
from sim.camera.gl_engine import GlEngine
from sim.camera.numpy_engine import NumpyEngine
from sim.camera.quality import PRESETS, Quality
from sim.camera.scene import DIELECTRIC, Defects, Lighting, Scene
from sim.study.tradeoff import part_mask


def _dn(img: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(img, 0, 1) * 255).astype(int)


def _rel(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    if mask is not None:
        a, b = a[mask], b[mask]
    return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)) / max(float(b.mean()), 1e-12))


LIT = Lighting("interlaced-xy", 0.3, 40)
SCENES = {
    "crater-off-1": Scene(view_deg=30, light_deg=60, px_per_mm=1.0, defects=Defects("crater"),
                          lighting=LIT),
    "crack-bright-1": Scene(view_deg=30, light_deg=30, px_per_mm=1.0, defects=Defects("crack"),
                            lighting=LIT),
    "colour-70-2": Scene(material=DIELECTRIC, view_deg=70, light_deg=20, px_per_mm=2.0,
                         defects=Defects("colour"), lighting=Lighting("linear-x", 0.1, 10)),
    "crater-grazing-3": Scene(view_deg=80, light_deg=85, px_per_mm=3.0, defects=Defects("crater"),
                              lighting=Lighting("linear-xy", 0.2, 10)),
    "explicit-1.5": Scene(view_deg=30, light_deg=60, px_per_mm=1.5, lighting=LIT,
                          defects=Defects("crater", positions_mm=((0.1, 0.2), (3.3, -2.0)))),
}  # fmt: skip


def test_quality_refuses_a_negative_pitch_and_presets_get_finer() -> None:
    with pytest.raises(ValueError, match="defect_pitch_mm"):
        Quality("bad", 1, True, 1, defect_pitch_mm=-0.1)
    pitches = [PRESETS[p].defect_pitch_mm for p in ("draft", "standard", "fine")]
    assert all(p > 0 for p in pitches) and pitches == sorted(pitches, reverse=True)
    assert Quality("old", 2, True, 1).defect_pitch_mm == 0.0  # off unless asked for


def test_strata_tile_each_defects_image_rectangle() -> None:
    scene = SCENES["crater-off-1"]
    st = ds.strata(scene, 2, 0.05)
    assert len(st) > 0
    hx, hy = ds.box_half_extent_mm(scene.defects)
    for c in scene.defects.centres_mm(scene.plate_mm):
        corners = np.array(
            [[c[0] + sx * hx, c[1] + sy * hy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
        )
        u, v = ds.project(scene, corners)
        mine = np.all(st.centre == c, axis=1)
        area = (u.max() - u.min()) * (v.max() - v.min())  # inside the image here
        assert st.area[mine].sum() == pytest.approx(area, rel=1e-9)
        # never coarser than the pitch on the plate (to the perspective across one overlap)
        mx, my = ds.mm_per_px(scene, st.u[mine], st.v[mine])
        assert np.all(st.su[mine] * mx <= 0.051) and np.all(st.sv[mine] * my <= 0.051)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_golden_and_pixels_away_from_defects_are_unchanged(name: str) -> None:
    scene = SCENES[name]
    off, on = Quality("off", 2, True, 1), Quality("on", 2, True, 1, defect_pitch_mm=0.05)
    golden = scene.with_(defects=Defects("none"))
    assert np.array_equal(NumpyEngine(off).render(golden), NumpyEngine(on).render(golden))
    a, b = NumpyEngine(off).render(scene), NumpyEngine(on).render(scene)
    st = ds.strata(scene, 2, 0.05)
    near = np.zeros(a.shape[:2], bool)
    near[st.row, st.col] = True
    # equal up to float rounding (the full path's plane hits carry ~1e-14 mm of z)
    assert np.allclose(a[~near], b[~near], rtol=1e-6, atol=1e-9)
    assert not np.allclose(a[near], b[near], rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("name", ["crater-off-1", "crack-bright-1"])
def test_the_pitch_converges_where_supersampling_per_pixel_does_not(name: str) -> None:
    """At 1 px/mm 2 x 2 sub-samples alias the defects; at a 0.05 mm pitch the image is within a
    few % of a 32 x 32 render (itself a 0.03 mm grid), and the pitch's own refinement moves it
    less than that."""
    scene = SCENES[name]
    mask = part_mask(scene)
    ref = NumpyEngine(Quality("ss32", 32, True, 1)).render(scene)
    per_pixel = NumpyEngine(Quality("ss2", 2, True, 1)).render(scene)
    pitched = NumpyEngine(Quality("p", 2, True, 1, defect_pitch_mm=0.05)).render(scene)
    finer = NumpyEngine(Quality("p", 2, True, 1, defect_pitch_mm=0.0125)).render(scene)
    assert _rel(pitched, ref, mask) < 0.03
    assert _rel(pitched, ref, mask) < 0.5 * _rel(per_pixel, ref, mask)
    assert _rel(pitched, finer, mask) < 0.03


@pytest.fixture(scope="module")
def gl_std():
    with GlEngine("standard") as eng:
        yield eng


@pytest.mark.parametrize("name", sorted(SCENES))
def test_gl_defect_strata_match_the_numpy_reference(name: str, gl_std) -> None:
    scene = SCENES[name]
    assert gl_std.quality.defect_pitch_mm > 0
    got = gl_std.render(scene)
    ref = NumpyEngine("standard").render(scene)
    assert got.shape == ref.shape and np.isfinite(got).all()
    assert _rel(got, ref) < 1e-3
    assert np.abs(_dn(got) - _dn(ref)).max() <= 1
    assert plate.has_relief(scene.defects) or scene.defects.kind == "colour"


def test_gl_screen_defect_strata_match_statistically() -> None:
    q = Quality("s", 2, True, 64, defect_pitch_mm=0.1)
    scene = Scene(view_deg=20, light_deg=20, px_per_mm=2.0, emitter="screen",
                  defects=Defects("crater"), lighting=Lighting("linear-x", 0.6, 10))  # fmt: skip
    with GlEngine(q) as eng:
        got = eng.render(scene)
    ref = NumpyEngine(q).render(scene)
    assert abs(float(got.mean()) / float(ref.mean()) - 1) < 0.01
    assert _rel(got, ref) < 0.05
