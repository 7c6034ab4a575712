"""The GL camera engine (sim.camera.gl_engine) against the numpy reference and sim.optics.

Tolerances: the shader ports the reference's float64 formulas to float32 step for step, so
projector images agree to about 1e-4 relative RMSE (float32 rounding of 300 mm camera rays) and
within 1 DN at 8 bits; we assert 1e-3 and 1 DN. The screen emitter is Monte Carlo with different
(decorrelated) rotations of the same low-discrepancy points, so only its statistics agree: mean
within 1 %, RMSE within 5 % of the mean at 64 lobe samples. The BRDF probe agrees to 1e-4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import optics
from sim.camera import plate
from sim.camera.gl import context as glctx
from sim.camera.gl_engine import GlEngine
from sim.camera.numpy_engine import NumpyEngine
from sim.camera.quality import Quality
from sim.camera.scene import DIELECTRIC, METAL, Defects, Lighting, Material, Scene


@pytest.fixture(scope="module")
def gl_draft():
    with GlEngine("draft") as eng:
        yield eng


@pytest.fixture(scope="module")
def gl_standard():
    with GlEngine("standard") as eng:
        yield eng


def _dn(img: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(img, 0, 1) * 255).astype(int)


def _rel_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)) / max(float(b.mean()), 1e-12))


# ------------------------------------------------------------------ the pyrender trick


def test_shader_is_installed_through_pyrenders_program_cache(gl_draft):
    import pyrender
    from pyrender.shader_program import ShaderProgramCache

    gl_draft.render(Scene(px_per_mm=1.0))
    cache = gl_draft.context.program_cache
    assert pyrender.__version__ == glctx.PYRENDER_VERSION
    # our cache sits in the private slot of pyrender's renderer and holds our compiled program
    assert cache is gl_draft.context._offscreen._renderer._program_cache
    assert isinstance(cache, ShaderProgramCache)
    keys = list(cache._program_cache)
    assert any(("camera.frag", 1) in k and ("SS_N", 1) in k for k in keys)
    assert all(p._in_context() for p in cache._program_cache.values())


def test_other_pyrender_versions_are_refused(monkeypatch):
    import pyrender

    monkeypatch.setattr(pyrender, "__version__", "0.1.46")
    with pytest.raises(RuntimeError, match=r"0\.1\.45"):
        glctx.check_pyrender()


def test_includes_and_defines_are_expanded():
    text = glctx.preprocess(glctx.SHADER_DIR / "camera.frag", {"SS_N": 3, "LOBE_N": 8})
    assert "#include" not in text
    assert "float fresnel_conductor" in text  # brdf.glsl pulled in
    assert "SS_N" not in text and "float(3)" in text


def test_close_frees_and_a_later_render_reopens():
    a = GlEngine("draft")
    b = GlEngine("draft")
    scene = Scene(px_per_mm=1.0, view_deg=20, light_deg=20)
    first = a.render(scene)
    b.render(scene)
    b.close()  # must not take a's context down with it (one EGL display per process)
    assert np.array_equal(a.render(scene), first)
    a.close()
    assert not a.context.is_open
    assert np.array_equal(a.render(scene), first)
    a.close()


# ------------------------------------------------------------------ BRDF, pixel by pixel


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _probe_vectors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    n = _unit(rng.normal(size=(4000, 3)) * [0.4, 0.4, 1.0] + [0.0, 0.0, 1.5])
    lgt = _unit(rng.normal(size=(4000, 3)))
    vw = _unit(rng.normal(size=(4000, 3)))
    # bright-field and grazing mirror pairs, 0-89.99 deg, on a flat normal
    ang = np.radians(np.concatenate([np.linspace(0, 80, 40), np.linspace(80, 89.99, 40)]))
    z = np.zeros_like(ang)
    mirror_l = np.stack([np.sin(ang), z, np.cos(ang)], -1)
    mirror_v = np.stack([-np.sin(ang), z, np.cos(ang)], -1)
    up = np.tile([0.0, 0.0, 1.0], (len(ang), 1))
    # exact grazing, V = -L, back-facing normal
    odd_n = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0]])
    odd_l = np.array([[1.0, 0, 0], [0.6, 0, 0.8], [0.6, 0, 0.8], [0.6, 0, 0.8]])
    odd_v = np.array([[-0.6, 0, 0.8], [-0.6, 0, -0.8], [-0.6, 0, 0.8], [1.0, 0, 0]])
    return (
        np.concatenate([n, up, odd_n]).astype(np.float32),
        np.concatenate([lgt, mirror_l, odd_l]).astype(np.float32),
        np.concatenate([vw, mirror_v, odd_v]).astype(np.float32),
    )


MATERIAL_CASES = [
    METAL,
    DIELECTRIC,
    Material("tiny-m", n=2.8, k=3.2, m=1e-3),
    Material("rough", n=1.6, k=0.0, m=1.0),
    Material("huge-k", n=2.8, k=1e6),
    Material("n1", n=1.0, k=0.0),
]


@pytest.mark.parametrize("g", ["v-cavity", "smith"])
@pytest.mark.parametrize("mat", MATERIAL_CASES, ids=lambda m: m.name)
def test_shader_brdf_matches_sim_optics(mat, g):
    nrm, lgt, vw = _probe_vectors()
    with GlEngine("draft", g=g) as eng:
        got = eng.brdf(nrm, lgt, vw, mat)
    ref = optics.cook_torrance(
        nrm.astype(np.float64), lgt.astype(np.float64), vw.astype(np.float64),
        n=mat.n, k=mat.k, m=mat.m, s=mat.s, albedo=mat.albedo, g=g,
    )  # fmt: skip
    assert got.dtype == np.float32 and np.isfinite(got).all() and (got >= 0).all()
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-6 * float(ref.max()))
    assert got[-4:].tolist() == [0.0, 0.0, 0.0, 0.0]  # grazing L, V = -L, back-facing, grazing V


def test_shader_brdf_at_m_1e_minus_6_exact_mirror(gl_draft):
    mat = Material("mirror", n=2.8, k=3.2, m=1e-6)
    ang = np.radians([0.0, 30.0, 60.0, 85.0])
    z = np.zeros_like(ang)
    n = np.tile([0.0, 0.0, 1.0], (4, 1)).astype(np.float32)
    lgt = np.stack([np.sin(ang), z, np.cos(ang)], -1).astype(np.float32)
    vw = (lgt * [-1, 1, 1]).astype(np.float32)
    got = gl_draft.brdf(n, lgt, vw, mat)
    ref = optics.cook_torrance(n, lgt, vw, n=mat.n, k=mat.k, m=mat.m, s=mat.s, albedo=mat.albedo)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, rtol=1e-4)


def test_flat_plate_pixels_are_the_brdf_of_their_ray(gl_draft):
    """A uniform pattern on the golden plate, one sample per pixel: every pixel's value is
    cook_torrance(N=z, L, V of its centre ray) x irradiance x N.L x exposure."""
    scene = Scene(
        lighting=Lighting("reference", 0.6, 1), view_deg=35, light_deg=40, px_per_mm=4.0,
        exposure=0.5,
    )  # fmt: skip
    img = gl_draft.render(scene)
    rays = plate.camera_rays(scene, sub=1)
    d = rays.directions[:, :, 0]
    p, hit = plate.intersect_plane(rays.origin_mm, d)
    on = hit & plate.on_plate(scene, p[..., 0], p[..., 1])
    ell = plate.light_direction(scene)
    m = scene.material
    f = optics.cook_torrance(
        np.array([0.0, 0.0, 1.0]), ell, -d, n=m.n, k=m.k, m=m.m, s=m.s, albedo=m.albedo
    )
    want = np.where(on, f * ell[2] * scene.exposure, 0.0)
    inner = on & np.roll(on, 1, 0) & np.roll(on, -1, 0) & np.roll(on, 1, 1) & np.roll(on, -1, 1)
    np.testing.assert_allclose(img[..., 0][inner], want[inner], rtol=2e-4)
    assert np.allclose(img[..., 0], img[..., 2])  # white light: grey image


# ------------------------------------------------------------------ images vs the numpy engine

PROJECTOR_SCENES = {
    "metal-brightfield-crater-15": Scene(
        view_deg=30, light_deg=30, px_per_mm=15.0, defects=Defects("crater"),
        lighting=Lighting("interlaced-xy", 0.3, 40),
    ),
    "dielectric-offspecular-crack-5": Scene(
        material=DIELECTRIC, view_deg=20, light_deg=60, px_per_mm=5.0,
        defects=Defects("crack"), lighting=Lighting("linear-x", 0.1, 10),
    ),
    "metal-colour-1": Scene(
        view_deg=40, light_deg=40, px_per_mm=1.0, defects=Defects("colour"),
        lighting=Lighting("interlaced-x", 0.1, 120),
    ),
    "metal-grazing-crater-10": Scene(
        view_deg=80, light_deg=85, px_per_mm=10.0, defects=Defects("crater"),
        lighting=Lighting("linear-xy", 0.2, 10),
    ),
    "dielectric-grazing-crack-8": Scene(
        material=DIELECTRIC, view_deg=85, light_deg=80, px_per_mm=8.0,
        defects=Defects("crack"), lighting=Lighting("interlaced-xy", 0.6, 20, colour=False),
    ),
    "metal-offspecular-golden-2": Scene(
        view_deg=10, light_deg=70, px_per_mm=2.0, lighting=Lighting("linear-xy", 0.6, 10),
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(PROJECTOR_SCENES))
def test_projector_images_match_numpy_reference(name, gl_draft):
    scene = PROJECTOR_SCENES[name]
    got = gl_draft.render(scene)
    ref = NumpyEngine("draft").render(scene)
    assert got.shape == ref.shape == (*plate.image_size(scene)[::-1], 3)
    assert got.dtype == np.float32 and np.isfinite(got).all()
    assert _rel_rmse(got, ref) < 1e-3
    assert np.abs(_dn(got) - _dn(ref)).max() <= 1


def test_standard_preset_matches_numpy_reference(gl_standard):
    scene = PROJECTOR_SCENES["metal-brightfield-crater-15"].with_(px_per_mm=6.0)
    got = gl_standard.render(scene)
    ref = NumpyEngine("standard").render(scene)
    assert _rel_rmse(got, ref) < 1e-3
    assert np.abs(_dn(got) - _dn(ref)).max() <= 1


@pytest.mark.parametrize("mat", [METAL, DIELECTRIC], ids=lambda m: m.name)
def test_screen_images_match_numpy_reference_statistically(mat):
    q = Quality("test", supersample=2, prefilter=True, lobe_samples=64)
    scene = Scene(
        material=mat, view_deg=30, light_deg=30, px_per_mm=4.0, emitter="screen",
        defects=Defects("crater"), lighting=Lighting("linear-x", 0.6, 10),
    )  # fmt: skip
    with GlEngine(q) as eng:
        got = eng.render(scene)
    ref = NumpyEngine(q).render(scene)
    assert np.isfinite(got).all()
    assert abs(float(got.mean()) / float(ref.mean()) - 1) < 0.01
    assert _rel_rmse(got, ref) < 0.05


# ------------------------------------------------------------------ cheap and full paths

# The cheap path is chosen only where the relief's parallax (shift and warp of the walls,
# plate.needs_parallax) is below 1/256: a near-telecentric camera (5000 mm) at normal view.
CHEAP_SCENES = [
    Scene(view_deg=0, light_deg=0, px_per_mm=1.0, defects=Defects("crater"),
          lighting=Lighting("linear-x", 0.6, 10), camera_distance_mm=5000.0),
    Scene(view_deg=0, light_deg=0.1, px_per_mm=1.0, defects=Defects("crack"),
          lighting=Lighting("interlaced-xy", 0.6, 20), camera_distance_mm=5000.0),
    Scene(view_deg=0.05, light_deg=1, px_per_mm=1.0, defects=Defects("crater"), emitter="screen",
          lighting=Lighting("linear-x", 0.6, 10), camera_distance_mm=5000.0),
]  # fmt: skip


@pytest.mark.parametrize("idx", range(len(CHEAP_SCENES)))
def test_cheap_path_equals_full_path_where_chosen(idx):
    scene = CHEAP_SCENES[idx]
    assert not plate.needs_parallax(scene)  # the engines choose the cheap path here
    with GlEngine("draft", full_path=False) as cheap, GlEngine("draft", full_path=True) as full:
        a, b = cheap.render(scene), full.render(scene)
        auto = GlEngine("draft")
        assert np.array_equal(auto.render(scene), a)
        auto.close()
    assert np.abs(_dn(a) - _dn(b)).max() <= 1
    assert _rel_rmse(a, b) < 2e-3


def test_full_path_differs_where_parallax_matters(gl_draft):
    scene = PROJECTOR_SCENES["metal-grazing-crater-10"]
    assert plate.needs_parallax(scene)
    with GlEngine("draft", full_path=False) as cheap:
        a = cheap.render(scene)
    assert np.abs(_dn(a) - _dn(gl_draft.render(scene))).max() > 1


# ------------------------------------------------------------------ batching and extremes


def test_batch_equals_single_renders_in_order():
    scenes = [
        PROJECTOR_SCENES["metal-colour-1"],
        Scene(px_per_mm=3.0, view_deg=50, light_deg=50, defects=Defects("crack")),
        PROJECTOR_SCENES["metal-colour-1"].with_(view_deg=41, material=DIELECTRIC),
        Scene(px_per_mm=3.0, view_deg=50, light_deg=20, emitter="screen"),
        Scene(px_per_mm=3.0, view_deg=50, light_deg=50, defects=Defects("crater")),
        PROJECTOR_SCENES["metal-colour-1"].with_(defects=Defects("none")),
    ]
    # a narrow framebuffer forces several rows of tiles and several draws
    with GlEngine("draft", width_limit=40, max_pixels=2000) as eng:
        batch = eng.render_batch(scenes)
        singles = [eng.render(s) for s in scenes]
    assert len(batch) == len(scenes)
    for b, s in zip(batch, singles, strict=True):
        assert b.shape == s.shape
        assert np.array_equal(b, s)


EXTREMES = [
    Scene(view_deg=90, light_deg=0, px_per_mm=2.0),
    Scene(view_deg=0, light_deg=90, px_per_mm=2.0, defects=Defects("crater")),
    Scene(view_deg=89.9, light_deg=89.9, px_per_mm=2.0, defects=Defects("crack")),
    Scene(view_deg=30, light_deg=30, px_per_mm=2.0, material=Material("m", 2.8, 3.2, m=1e-6)),
    Scene(view_deg=45, light_deg=45, px_per_mm=2.0, material=Material("k", 2.8, 1e6)),
    Scene(view_deg=85, light_deg=85, px_per_mm=2.0, emitter="screen", defects=Defects("crater"),
          material=Material("m", 1.6, 0.0, m=1e-6)),
    Scene(view_deg=60, light_deg=60, px_per_mm=2.0, defects=Defects(
        "crater", positions_mm=((0.0, 0.0), (3.3, -2.1)))),
]  # fmt: skip


@pytest.mark.parametrize("idx", range(len(EXTREMES)))
def test_extreme_scenes_give_finite_float32_images(idx, gl_draft):
    scene = EXTREMES[idx]
    img = gl_draft.render(scene)
    w, h = plate.image_size(scene)
    assert img.shape == (h, w, 3) and img.dtype == np.float32
    assert np.isfinite(img).all() and (img >= 0).all()


def test_explicit_defect_positions_match_numpy_reference(gl_draft):
    scene = EXTREMES[-1].with_(px_per_mm=6.0)
    got = gl_draft.render(scene)
    ref = NumpyEngine("draft").render(scene)
    assert _rel_rmse(got, ref) < 1e-3
    golden = gl_draft.render(scene.with_(defects=Defects("none")))
    changed = np.abs(_dn(got) - _dn(golden)).max(axis=-1) > 0
    assert 0 < changed.sum() < 2 * 2 * math.pi * (0.3 * 6.0 + 1) ** 2  # two craters, no more


def test_engine_recovers_when_another_renderer_terminates_egl():
    import pyrender

    scene = Scene(px_per_mm=1.0, view_deg=20, light_deg=20)
    with GlEngine("draft") as eng:
        first = eng.render(scene)
        other = pyrender.OffscreenRenderer(1, 1)
        other.delete()  # eglTerminate: every context of the process's display ends
        assert np.array_equal(eng.render(scene), first)
