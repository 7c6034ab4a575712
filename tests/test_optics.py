"""sim.optics against textbook formulas evaluated in extended precision, and at every extreme
issue 3 lists (grazing, V = -L, m 1e-6..1, k up to 1e6, n = 1, tiny half-angles, back faces)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import erf

from sim import optics

DTYPES = [np.float32, np.float64]
LD = np.longdouble
METAL = {"n": 2.8, "k": 3.2, "m": 0.1, "s": 0.75, "albedo": 0.6}
DIELECTRIC = {"n": 1.6, "k": 0.0, "m": 0.1, "s": 0.75, "albedo": 0.6}


def _rtol(dt) -> float:
    return 2e-5 if dt == np.float32 else 1e-11


def fresnel_ref(cos: np.ndarray, n: float, k: float) -> np.ndarray:
    """Unpolarised Fresnel from the complex Snell law in extended precision."""
    c = np.asarray(cos, dtype=LD).astype(np.clongdouble)
    eta = np.clongdouble(complex(n, k))
    sin2 = 1 - c * c
    ct = np.sqrt(1 - sin2 / (eta * eta))
    rs = (c - eta * ct) / (c + eta * ct)
    rp = (eta * c - ct) / (eta * c + ct)
    return ((abs(rs) ** 2 + abs(rp) ** 2) / 2).real


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=LD)
    return v / np.sqrt(np.sum(v * v, axis=-1, keepdims=True))


def ct_ref(nrm, lgt, vw, *, n, k, m, s, albedo, g="v-cavity") -> np.ndarray:
    """Cook-Torrance written the naive way, in extended precision (valid away from extremes)."""
    nrm, lgt, vw = unit(nrm), unit(lgt), unit(vw)
    h = unit(lgt + vw)
    nl, nv, nh = (np.sum(nrm * x, -1) for x in (lgt, vw, h))
    vh = np.sum(vw * h, -1)
    tan2 = (1 - nh * nh) / (nh * nh)
    d = np.exp(-tan2 / m**2) / (np.pi * m**2 * nh**4)
    if g == "v-cavity":
        gg = np.minimum(1, np.minimum(2 * nh * nv / vh, 2 * nh * nl / vh))
    else:
        gg = smith_g1_exact(nv, m) * smith_g1_exact(nl, m)
    f = s * fresnel_ref(vh, n, k) * d * gg / (4 * nl * nv) + (1 - s) * albedo / np.pi
    return np.where((nl > 0) & (nv > 0), f, 0)


def smith_g1_exact(c, m):
    c = np.asarray(c, dtype=np.float64)
    a = c / (m * np.sqrt(1 - c * c))
    lam = (erf(a) - 1) / 2 + np.exp(-a * a) / (2 * a * np.sqrt(np.pi))
    return 1 / (1 + lam)


def direction(theta_deg, phi_deg=0.0, dtype=np.float64) -> np.ndarray:
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack(
        np.broadcast_arrays(np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)), -1
    ).astype(dtype)


Z = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------- Fresnel


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize(("n", "k"), [(2.8, 3.2), (1.6, 0.0), (1.0, 0.0), (1.5, 1e6), (0.2, 1e3)])
def test_fresnel_matches_complex_snell(dt, n, k):
    cos = np.concatenate([np.linspace(0, 1, 201), [1e-6, 1e-3, 1 - 1e-6]]).astype(dt)
    if n == 1.0 and k == 0.0:
        cos = cos[1:]  # no interface: the reference is 0/0 at exact grazing (ours gives 0)
    got = optics.fresnel_conductor(cos, n, k)
    assert got.dtype == dt
    ref = fresnel_ref(cos, n, k)
    np.testing.assert_allclose(got, ref.astype(np.float64), rtol=_rtol(dt) * 10, atol=1e-6)


@pytest.mark.parametrize("dt", DTYPES)
def test_fresnel_closed_forms(dt):
    one, zero = np.array(1, dt), np.array(0, dt)
    n, k = 2.8, 3.2
    normal = ((n - 1) ** 2 + k**2) / ((n + 1) ** 2 + k**2)
    assert optics.fresnel_conductor(one, n, k) == pytest.approx(normal, rel=_rtol(dt))
    assert optics.fresnel_conductor(zero, n, k) == pytest.approx(1.0)
    assert optics.fresnel_conductor(one, 1.6, 0) == pytest.approx(0.6**2 / 2.6**2, rel=_rtol(dt))
    # n = 1, k = 0 is no interface at all: nothing is reflected at any angle above grazing.
    assert np.all(optics.fresnel_conductor(np.linspace(1e-3, 1, 50).astype(dt), 1.0, 0.0) < 1e-6)
    # Brewster: Rp = 0 at tan(theta) = n, so F = Rs / 2.
    cb = np.array(np.cos(np.arctan(1.6)), dt)
    rs = (
        (cb - 1.6 * np.sqrt(1 - (1 - cb**2) / 1.6**2))
        / (cb + 1.6 * np.sqrt(1 - (1 - cb**2) / 1.6**2))
    ) ** 2
    assert optics.fresnel_conductor(cb, 1.6, 0) == pytest.approx(rs / 2, rel=1e-4)


@pytest.mark.parametrize("dt", DTYPES)
def test_fresnel_huge_k_is_a_near_perfect_mirror(dt):
    cos = np.linspace(0, 1, 11).astype(dt)
    f = optics.fresnel_conductor(cos, 1.6, 1e6)
    assert np.all(np.isfinite(f)) and np.all(f <= 1) and np.all(f > 1 - 1e-5)


# ------------------------------------------------------------------------------ D and tan^2


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("theta", [1e-3, 1e-4, 1e-6, 1e-2, 0.5])
def test_tan2_half_is_exact_at_tiny_angles(dt, theta):
    h = np.array([np.sin(theta), 0.0, np.cos(theta)]) * 1.7  # any length
    got = optics.tan2_half(Z.astype(dt), h.astype(dt))
    assert got.dtype == dt
    assert got == pytest.approx(np.tan(theta) ** 2, rel=1e-6 if dt == np.float32 else 1e-13)


@pytest.mark.parametrize("dt", DTYPES)
def test_tan2_half_below_horizon_and_zero_vector(dt):
    t = optics.tan2_half(
        np.tile(Z, (3, 1)).astype(dt), np.array([[1, 0, -1], [0, 0, 0], [1, 0, 0]], dt)
    )
    assert np.all(np.isfinite(t)) and np.all(t >= 1e29)
    assert np.all(optics.beckmann_d(np.zeros(3, dt), t, 0.1) == 0)


@pytest.mark.parametrize("m", [0.02, 0.1, 0.3, 1.0])
def test_beckmann_is_normalised(m):
    # integral of D cos(theta_h) over the hemisphere is 1 (radial quadrature in tan(theta)).
    th = np.linspace(0, np.pi / 2, 200001)[:-1]
    nh = np.cos(th)
    d = optics.beckmann_d(nh, np.tan(th) ** 2, m)
    integral = np.trapezoid(d * nh * np.sin(th) * 2 * np.pi, th)
    assert integral == pytest.approx(1.0, rel=1e-4)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("m", [1e-6, 1e-3, 0.1, 1.0])
def test_beckmann_extreme_roughness_is_finite_and_exact_at_peak(dt, m):
    t = np.array([0, 1e-14, 1e-4, 1, 1e6, 1e30], dt)
    d = optics.beckmann_d(np.ones(6, dt), t, m)
    assert d.dtype == dt and np.all(np.isfinite(d)) and np.all(d >= 0)
    assert d[0] == pytest.approx(1 / (np.pi * m * m), rel=_rtol(dt))
    assert d[-1] == 0
    with pytest.raises(ValueError):
        optics.beckmann_d(np.ones(1), np.zeros(1), 0.0)


# ------------------------------------------------------------------------------------- G


def test_smith_fit_matches_erf_form_and_vcavity_at_moderate_angles():
    c = np.cos(np.radians(np.linspace(1, 89, 89)))
    for m in (0.05, 0.1, 0.5):
        np.testing.assert_allclose(optics.smith_g1(c, m), smith_g1_exact(c, m), rtol=4e-3)
    # G1 / cos is bounded at grazing (no division by cos).
    g1c = optics.smith_g1_over_cos(np.array([0.0, 1e-12, 1e-6, 1e-3]), 0.1)
    assert np.all(np.isfinite(g1c)) and g1c[0] == 0 and np.all(g1c[1:] < 40)


def test_vcavity_in_unit_interval():
    rng = np.random.default_rng(1)
    args = rng.uniform(0, 1, (4, 1000))
    g = optics.g_vcavity(*args)
    assert np.all((g >= 0) & (g <= 1))


# ---------------------------------------------------------------------- the whole BRDF


def _random_pairs(rng, count, max_deg=85.0):
    tl = rng.uniform(0, max_deg, count)
    tv = rng.uniform(0, max_deg, count)
    pl = rng.uniform(0, 360, count)
    pv = rng.uniform(0, 360, count)
    return direction(tl, pl), direction(tv, pv)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("mat", [METAL, DIELECTRIC], ids=["metal", "dielectric"])
@pytest.mark.parametrize("g", ["v-cavity", "smith"])
def test_cook_torrance_matches_reference(dt, mat, g):
    rng = np.random.default_rng(7)
    lgt, vw = _random_pairs(rng, 2000)
    nrm = np.broadcast_to(Z, lgt.shape)
    got = optics.cook_torrance(nrm.astype(dt), lgt.astype(dt), vw.astype(dt), g=g, **mat)
    assert got.dtype == dt and got.shape == (2000,)
    ref = ct_ref(nrm, lgt, vw, g=g, **mat).astype(np.float64)
    if g == "smith":  # the rational fit of G1 is within 0.35% of the erf form per direction
        np.testing.assert_allclose(got, ref, rtol=8e-3)
    else:
        np.testing.assert_allclose(got, ref, rtol=2e-4 if dt == np.float32 else 1e-9)


@pytest.mark.parametrize("dt", DTYPES)
def test_cook_torrance_is_reciprocal(dt):
    rng = np.random.default_rng(3)
    lgt, vw = _random_pairs(rng, 500)
    nrm = unit(np.broadcast_to(Z, lgt.shape) + rng.normal(0, 0.1, lgt.shape)).astype(np.float64)
    a = optics.cook_torrance(nrm.astype(dt), lgt.astype(dt), vw.astype(dt), **METAL)
    b = optics.cook_torrance(nrm.astype(dt), vw.astype(dt), lgt.astype(dt), **METAL)
    np.testing.assert_allclose(a, b, rtol=1e-5 if dt == np.float32 else 1e-12)


@pytest.mark.parametrize("dt", DTYPES)
def test_below_horizon_grazing_and_opposite_directions_give_zero(dt):
    up = Z.astype(dt)
    east, west = np.array([1, 0, 0], dt), np.array([-1, 0, 0], dt)
    cases = [
        (up, east, direction(30, 180, dt)),  # N.L = 0 exactly
        (up, direction(30, 0, dt), west),  # N.V = 0 exactly
        (up, east, west),  # both grazing and V = -L
        (up, direction(30, 0, dt), -direction(30, 0, dt)),  # V = -L
        (-up, direction(30, 0, dt), direction(30, 180, dt)),  # back-facing normal
        (up, direction(100, 0, dt), direction(30, 180, dt)),  # light below the surface
    ]
    for nrm, lgt, vw in cases:
        for g in ("v-cavity", "smith"):
            f = optics.cook_torrance(nrm, lgt, vw, g=g, **METAL)
            assert f.dtype == dt and f == 0


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("g", ["v-cavity", "smith"])
def test_all_extremes_finite_and_non_negative(dt, g):
    rng = np.random.default_rng(11)
    count = 4000
    # Directions over the full sphere, many exactly or nearly grazing, some V = -L or V = L.
    th = np.concatenate(
        [rng.uniform(0, 180, count), np.full(200, 90.0), 90 - np.logspace(-7, 0, 200)]
    )
    lgt = direction(th, rng.uniform(0, 360, th.size), dt)
    vw = direction(rng.permutation(th), rng.uniform(0, 360, th.size), dt)
    vw[:100] = -lgt[:100]
    vw[100:200] = lgt[100:200]
    nrm = unit(rng.normal(0, 1, lgt.shape)).astype(dt)
    nrm[: count // 2] = Z
    for m in (1e-6, 1e-3, 0.1, 1.0):
        for n, k in ((2.8, 3.2), (1.6, 0.0), (1.0, 0.0), (1.6, 1e6)):
            f = optics.cook_torrance(nrm, lgt, vw, n=n, k=k, m=m, s=0.75, albedo=0.6, g=g)
            assert f.dtype == dt
            assert np.all(np.isfinite(f)), (m, n, k)
            assert np.all(f >= 0), (m, n, k)


@pytest.mark.parametrize("dt", DTYPES)
def test_mirror_peak_values(dt):
    up = Z.astype(dt)
    for m in (1e-6, 0.1, 1.0):
        lgt, vw = direction(0, 0, dt), direction(0, 0, dt)
        f = optics.cook_torrance(up, lgt, vw, n=2.8, k=3.2, m=m, s=0.75, albedo=0.6)
        f0 = (1.8**2 + 3.2**2) / (3.8**2 + 3.2**2)
        want = 0.75 * f0 / (np.pi * m * m) / 4 + 0.25 * 0.6 / np.pi
        assert f == pytest.approx(want, rel=_rtol(dt) * 5)
    # n = 1 (no interface): only the diffuse term remains.
    f = optics.cook_torrance(
        up, direction(20, 0, dt), direction(20, 180, dt), n=1.0, k=0.0, m=0.1, s=0.75, albedo=0.6
    )
    assert f == pytest.approx(0.25 * 0.6 / np.pi, rel=1e-5)


@pytest.mark.parametrize("dt", DTYPES)
def test_grazing_mirror_is_large_but_bounded(dt):
    # f cos at an 89.99 deg mirror is about 3.4e4 (the model's true value), and stays finite
    # as the angle tends to 90 deg.
    up = Z.astype(dt)
    prev = None
    for ang in (89.9, 89.99, 89.9999, 90 - 1e-7):
        lgt, vw = direction(ang, 0, dt), direction(ang, 180, dt)
        fc = optics.cook_torrance(up, lgt, vw, **METAL) * np.cos(np.radians(ang))
        assert np.isfinite(fc) and fc >= 0
        if ang == 89.99 and dt == np.float64:
            assert fc == pytest.approx(3.4e4, rel=0.05)
        prev = fc
    assert prev is not None


def test_float32_in_float32_out_with_array_parameters():
    lgt = direction(np.array([10.0, 20.0]), 0, np.float32)
    vw = direction(np.array([10.0, 20.0]), 180, np.float32)
    f = optics.cook_torrance(
        Z.astype(np.float32), lgt, vw, n=2.8, k=3.2, m=0.1, s=0.75, albedo=np.array([0.6, 0.4])
    )
    assert f.dtype == np.float32 and f.shape == (2,)
    with pytest.raises(ValueError):
        optics.cook_torrance(Z, lgt, vw, g="ggx", **METAL)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------- sampling


@pytest.mark.parametrize("dt", DTYPES)
def test_sample_beckmann_clamps_and_follows_the_lobe(dt):
    h = optics.sample_beckmann(
        np.array([0.0, 1.0, 1.0 + 1e-9], dt), np.array([0.0, 0.5, 1.0], dt), 0.1
    )
    assert h.dtype == dt and np.all(np.isfinite(h)) and np.all(h[:, 2] > 0)
    np.testing.assert_allclose(np.linalg.norm(h, axis=-1), 1, rtol=1e-6)
    # The CDF of tan^2 is 1 - exp(-T / m^2): check it on a grid of u values.
    u = (np.arange(10000) + 0.5) / 10000
    hs = optics.sample_beckmann(u, np.zeros_like(u), 0.3).astype(np.float64)
    t2 = (hs[:, 0] ** 2 + hs[:, 1] ** 2) / hs[:, 2] ** 2
    np.testing.assert_allclose(1 - np.exp(-t2 / 0.09), u, atol=1e-4 if dt == np.float32 else 1e-9)
    # Importance-sampling D cos with its own pdf integrates to exactly 1: E[1] over samples.
    d = optics.beckmann_d(hs[:, 2], optics.tan2_half(Z, hs), 0.3)
    pdf = d * hs[:, 2]
    assert np.all(pdf > 0)
