"""What GlEngine keeps between render() calls (pattern textures, uniform locations, each scene's
size and program variant) changes no image: a cached render equals a fresh engine's bit for bit,
whatever was rendered before it. And the screen's defect strata split the preset's lobe samples
(sim.camera.defect_sampling.lobe_count) without moving the defect term's expectation."""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera import defect_sampling as ds
from sim.camera.gl_engine import GlEngine
from sim.camera.numpy_engine import NumpyEngine, _Context
from sim.camera.quality import Quality
from sim.camera.scene import DIELECTRIC, METAL, Defects, Lighting, Scene

LIT = Lighting("interlaced-xy", 0.3, 40)
PROJECTOR = Scene(view_deg=30, light_deg=60, px_per_mm=1.0, defects=Defects("crater"), lighting=LIT)
OTHERS = [
    Scene(material=DIELECTRIC, view_deg=30, light_deg=30, px_per_mm=2.0, defects=Defects("crack"),
          lighting=Lighting("linear-x", 0.1, 10)),
    Scene(view_deg=20, light_deg=40, px_per_mm=1.0, defects=Defects("colour"), lighting=LIT),
]  # fmt: skip
SCREEN = Scene(view_deg=30, light_deg=30, px_per_mm=1.0, emitter="screen",
               defects=Defects("crater"), lighting=LIT)  # fmt: skip


def _fresh(quality: str, scene: Scene) -> np.ndarray:
    with GlEngine(quality) as eng:
        return eng.render(scene)


@pytest.mark.parametrize("scene", [PROJECTOR, SCREEN], ids=["projector", "screen"])
def test_a_cached_render_equals_a_fresh_one_bit_for_bit(scene: Scene) -> None:
    quality = "draft"
    fresh = _fresh(quality, scene)
    with GlEngine(quality) as eng:
        first = eng.render(scene)
        # other patterns, sizes and variants in between: the cached textures must be replaced
        for other in OTHERS:
            eng.render(other)
        # the BRDF probe overwrites the parameter texture without a key
        eng.brdf(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]),
                 np.array([0.0, 0.0, 1.0]), METAL)  # fmt: skip
        again = eng.render(scene)
        twice = eng.render(scene)  # the textures are not uploaded again here
        batch = eng.render_batch([OTHERS[0], scene])[1]
    for img in (first, again, twice, batch):
        assert img.dtype == fresh.dtype and img.shape == fresh.shape
        assert np.array_equal(img, fresh)


def test_the_pattern_upload_is_skipped_only_for_the_same_patterns() -> None:
    with GlEngine("draft") as eng:
        eng.render(PROJECTOR)
        ctx = eng.context
        key = ctx._keys["u_pattern"]
        assert key == ((PROJECTOR.lighting, PROJECTOR.plate_mm),)
        eng.render(OTHERS[0])
        assert ctx._keys["u_pattern"] == ((OTHERS[0].lighting, OTHERS[0].plate_mm),)
        assert "u_params" not in ctx._keys  # per-scene parameters are always uploaded


def test_lobe_count_splits_the_pixels_budget_over_the_strata() -> None:
    n = np.array([1, 4, 5, 16, 36, 144, 576, 100000])
    got = ds.lobe_count(64, 2, n)  # budget 64 x 2 x 2 = 256 per pixel
    assert got.tolist() == [64, 64, 52, 16, 8, 2, 1, 1]
    assert (ds.lobe_count(16, 1, n) >= 1).all() and (ds.lobe_count(16, 1, n) <= 16).all()


def test_strata_carry_their_density_per_square_pixel() -> None:
    st = ds.strata(PROJECTOR, 2, 0.05)  # 1 px/mm: about 1.15 x 1 mm per pixel at 30 deg
    assert len(st) == st.density.size > 0
    # strata per px^2 from the pitch, the same for every overlap of the image to a few percent
    assert st.density.min() >= 0.9 * 23 * 20 and st.density.max() <= 1.1 * 23 * 20
    fine = ds.strata(PROJECTOR.with_(px_per_mm=15.0), 4, 0.1)
    assert np.all(fine.density == 16.0)  # never coarser than the 4 x 4 sub-samples


def test_fewer_lobe_samples_on_strata_keep_the_defect_terms_expectation() -> None:
    """Draft at 1 px/mm gives each crater stratum 1 lobe sample (a pixel holds ~115 strata at
    0.1 mm, the pixel's budget is 16); 10 x 10 sub-samples give the same strata 14 each, with the
    same look-up boxes. The defect term's mean over seeds agrees within its Monte Carlo error."""
    scene = Scene(view_deg=30, light_deg=30, px_per_mm=1.0, emitter="screen", lighting=LIT,
                  defects=Defects("crater", positions_mm=((0.3, -0.2), (-2.9, 3.1))))  # fmt: skip
    low = Quality("low", 1, True, 16, defect_pitch_mm=0.1)
    full = Quality("full", 10, True, 16, defect_pitch_mm=0.1)
    st_low, st_full = ds.strata(scene, 1, 0.1), ds.strata(scene, 10, 0.1)
    assert np.array_equal(st_low.u, st_full.u) and np.array_equal(st_low.v, st_full.v)
    assert (ds.lobe_count(16, 1, st_low.density) == 1).all()
    assert (ds.lobe_count(16, 10, st_full.density) >= 12).all()

    def terms(q: Quality, seeds: range) -> np.ndarray:
        out = []
        for seed in seeds:
            eng = NumpyEngine(q, g="smith", path="cheap", seed=seed)
            flat = _Context(scene.with_(defects=Defects("none")), eng, False)
            out.append(eng._defect_term(scene, flat).sum(axis=(0, 1)))
        return np.array(out)

    a, b = terms(low, range(64)), terms(full, range(6))
    se = np.sqrt(a.var(axis=0) / len(a) + b.var(axis=0) / len(b))
    assert np.abs(a.mean(axis=0)).min() > 0  # the craters change the image
    assert (np.abs(a.mean(axis=0) - b.mean(axis=0)) <= 4 * se + 1e-9).all()


def test_strata_sum_their_boxes_directly_where_the_pitch_is_under_a_region() -> None:
    # 1 px/mm: the pixel's sub-samples span several 0.3 mm regions (summed-area table), the
    # 0.05 mm strata never more than one (their 2 x 2 overlaps, exact)
    # (the cheap path: the full path's strata shade with and without the defect separately)
    with GlEngine("standard", full_path=False) as eng:
        assert eng._variant(PROJECTOR) == ("BOX_SAT", "STRATA_DIRECT")
        coarse = PROJECTOR.with_(lighting=Lighting("linear-x", 0.1, 10))
        assert "STRATA_DIRECT" not in GlEngine("draft", full_path=False)._variant(coarse)
        got = eng.render(PROJECTOR)
    ref = NumpyEngine("standard", path="cheap").render(PROJECTOR)
    rel = float(np.sqrt(np.mean((got.astype(np.float64) - ref) ** 2)) / ref.mean())
    assert rel < 2e-4
