"""Cook-Torrance reflectance: the one reference the numpy engine, the GL shader and Mitsuba meet.

    f = s * F * D * G / (4 (N.L)(N.V)) + (1 - s) * albedo / pi        [1/sr]

- D: normalised Beckmann, exp(-tan^2 th_h / m^2) / (pi m^2 cos^4 th_h), with tan^2 th_h taken as
  |N x H|^2 / (N.H)^2 of the *unnormalised* half vector H = L + V (no 1 - cos^2 cancellation, so
  tiny half-angles stay exact) and 1 / cos^4 written as (1 + tan^2)^2.
- F: exact unpolarised Fresnel reflectance of n + ik at the angle V.H (k = 0: dielectric), in a
  form without cancellation or overflow up to k = 1e6 in float32.
- G: Torrance-Sparrow V-cavity min(1, 2(N.H)(N.V)/(V.H), 2(N.H)(N.L)/(V.H)) (default) or the
  separable Smith G of Beckmann with Walter et al.'s rational G1 (``g="smith"``, what Mitsuba 3
  evaluates).
- Zero unless N.L > 0 and N.V > 0 (light and viewer above the local surface).

Everything is vectorised over (..., 3) unit vectors and keeps the input's float dtype, so the
float32 path here is the one the GLSL shader reproduces. Every intermediate is bounded: grazing
cosines are floored at ``COS_FLOOR`` inside denominators only (below 1e-6 a float32 cosine of
unit vectors carries more than 6% rounding error, so nothing resolvable is lost), G / (N.L N.V)
is formed as a min() of bounded ratios, and no division ever sees a zero (no warnings, no NaN).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

GKind = Literal["v-cavity", "smith"]

# Smallest cosine used in a denominator (see the module docstring for why 1e-6).
COS_FLOOR = 1e-6
# tan^2 of a half vector at or below the horizon; large enough that D underflows to 0.
_TAN2_MAX = 1e30


def _float_dtype(*arrays: ArrayLike) -> np.dtype:
    dt = np.result_type(*[np.asarray(a) for a in arrays])
    return dt if np.issubdtype(dt, np.floating) else np.dtype(np.float64)


def _dot(a: NDArray, b: NDArray) -> NDArray:
    return np.sum(a * b, axis=-1)


def _safe_div(num: NDArray, den: NDArray, fill: float = 0.0) -> NDArray:
    """num / den where den > 0, ``fill`` elsewhere, without a floating-point warning."""
    num, den = np.broadcast_arrays(num, den)
    out = np.full(num.shape, fill, dtype=np.result_type(num, den))
    np.divide(num, den, out=out, where=den > 0)
    return out


def tan2_half(normal: ArrayLike, half: ArrayLike) -> NDArray:
    """tan^2 of the angle between N (unit) and H (any length) as |N x H|^2 / (N.H)^2.

    The ratio does not depend on |H|, so pass H = L + V unnormalised. A half vector on or below
    the horizon (N.H <= 0, or H = 0 when V = -L) gives a huge finite value (D is then 0).
    """
    n = np.asarray(normal)
    h = np.asarray(half)
    dt = _float_dtype(n, h)
    n, h = n.astype(dt, copy=False), h.astype(dt, copy=False)
    cross2 = np.sum(np.cross(n, h) ** 2, axis=-1)
    nh = _dot(n, h)
    nh2 = np.where(nh > 0, nh * nh, 0).astype(dt)
    t = _safe_div(cross2, nh2, fill=_TAN2_MAX)
    return np.minimum(t, dt.type(_TAN2_MAX))


def beckmann_d(n_dot_h: ArrayLike, tan2: ArrayLike, m: ArrayLike) -> NDArray:
    """Normalised Beckmann distribution exp(-tan^2/m^2) / (pi m^2 cos^4) [1/sr].

    ``tan2`` comes from :func:`tan2_half`; cos^4 is taken as 1 / (1 + tan2)^2 (the same angle,
    without the cancellation of 1 - cos^2). ``n_dot_h`` only decides the sign: 0 where N.H <= 0.
    Written as exp(-t/m^2 + 2 log1p(t)) so that neither factor overflows at large t.
    ``m`` must be > 0 (1e-6 is fine in float32: 1 / (pi m^2) = 3.2e11).
    """
    nh = np.asarray(n_dot_h)
    t = np.asarray(tan2)
    dt = _float_dtype(nh, t)
    t = t.astype(dt, copy=False)
    m2 = np.asarray(m, dtype=dt) ** 2
    if np.any(m2 <= 0):
        raise ValueError("Beckmann roughness m must be > 0")
    # t / m^2 capped at 1e4 (exact below the cap; above it D < exp(-9000), i.e. 0): no overflow.
    r = np.minimum(t, 1e4 * m2) / m2
    d = np.exp(-r + 2 * np.log1p(t)) / (np.pi * m2)
    return np.where(nh > 0, d, 0).astype(dt)


def fresnel_conductor(cos_theta: ArrayLike, n: ArrayLike, k: ArrayLike) -> NDArray:
    """Exact unpolarised Fresnel reflectance of the complex index n + ik (k = 0: dielectric).

    With a^2 - b^2 = n^2 - k^2 - sin^2 and a^2 + b^2 = |(n + ik)^2 - sin^2|:
    Rs = ((a - c)^2 + b^2) / ((a + c)^2 + b^2),
    Rp = Rs ((a c - sin^2)^2 + b^2 c^2) / ((a c + sin^2)^2 + b^2 c^2), F = (Rs + Rp) / 2.
    a^2 and b^2 each use whichever of the two equivalent forms has no cancellation, and the
    modulus is a hypot, so k = 1e6 in float32 neither overflows nor loses the small term.
    ``cos_theta`` is clipped to [0, 1].
    """
    c0 = np.asarray(cos_theta)
    dt = _float_dtype(c0)
    c = np.clip(c0.astype(dt, copy=False), 0, 1)
    n = np.asarray(n, dtype=dt)
    k = np.asarray(k, dtype=dt)
    sin2 = (1 - c) * (1 + c)
    # a^2 - b^2 = n^2 - k^2 - sin^2, summed as (n^2 - k^2 - 1) + cos^2 so that n = 1, k = 0
    # gives exactly cos^2 near grazing (1 - sin^2 would round it away).
    x = ((n - k) * (n + k) - 1) + c * c
    y = 2 * n * k  # 2ab
    mod = np.hypot(x, y)  # a^2 + b^2
    big = mod + np.abs(x)
    # y^2 / (mod + |x|) equals mod - |x| without its cancellation; y * (y / big) cannot overflow.
    small = y * _safe_div(y, big)
    a2 = 0.5 * np.where(x >= 0, big, small)
    b2 = 0.5 * np.where(x >= 0, small, big)
    a = np.sqrt(a2)
    rs = _safe_div((a - c) ** 2 + b2, (a + c) ** 2 + b2)
    ac = a * c
    b2c2 = b2 * c * c
    ratio = _safe_div((ac - sin2) ** 2 + b2c2, (ac + sin2) ** 2 + b2c2, fill=1.0)
    f = 0.5 * rs * (1 + ratio)
    return np.clip(f, 0, 1).astype(dt, copy=False)


def g_vcavity_over_cos(n_dot_h: NDArray, n_dot_v: NDArray, n_dot_l: NDArray, v_dot_h: NDArray):
    """G / ((N.L)(N.V)) of the V-cavity model as a min() of bounded ratios:
    min(1/(NL NV), 2 NH/(VH NL), 2 NH/(VH NV)); cosines floored at COS_FLOOR."""
    dt = n_dot_h.dtype
    fl = dt.type(COS_FLOOR)
    nv = np.maximum(n_dot_v, fl)
    nl = np.maximum(n_dot_l, fl)
    vh = np.maximum(v_dot_h, fl)
    nh = np.maximum(n_dot_h, 0)
    return np.minimum(1 / (nl * nv), np.minimum(2 * nh / (vh * nl), 2 * nh / (vh * nv)))


def g_vcavity(n_dot_h: ArrayLike, n_dot_v: ArrayLike, n_dot_l: ArrayLike, v_dot_h: ArrayLike):
    """Torrance-Sparrow V-cavity G = min(1, 2(N.H)(N.V)/(V.H), 2(N.H)(N.L)/(V.H)), in [0, 1]."""
    dt = _float_dtype(n_dot_h, n_dot_v, n_dot_l, v_dot_h)
    nh, nv, nl, vh = (np.asarray(a, dtype=dt) for a in (n_dot_h, n_dot_v, n_dot_l, v_dot_h))
    vh = np.maximum(vh, dt.type(COS_FLOOR))
    g = np.minimum(1, np.minimum(2 * nh * nv / vh, 2 * nh * nl / vh))
    return np.clip(g, 0, 1).astype(dt, copy=False)


def _smith_terms(cos_theta: ArrayLike, m: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    c0 = np.asarray(cos_theta)
    dt = _float_dtype(c0)
    c = np.clip(c0.astype(dt, copy=False), 0, 1)
    ms = np.asarray(m, dtype=dt) * np.sqrt((1 - c) * (1 + c))  # m sin(theta)
    a = np.minimum(_safe_div(c, ms, fill=1e30), dt.type(1.6))  # sin = 0: straight up, G1 = 1
    return c, ms, a


def smith_g1(cos_theta: ArrayLike, m: ArrayLike) -> NDArray:
    """Beckmann Smith masking G1 for a direction at cos_theta from the normal: Walter et al.'s
    (2007) rational fit of the erf form (error < 0.35%), as Mitsuba 3 evaluates it, with
    a = cos / (m sin); 1 for a >= 1.6, 0 at or below the horizon."""
    c, _, a = _smith_terms(cos_theta, m)
    g1 = (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a)
    return np.where(c > 0, np.where(a >= 1.6, 1, g1), 0).astype(c.dtype, copy=False)


def smith_g1_over_cos(cos_theta: ArrayLike, m: ArrayLike) -> NDArray:
    """G1 / cos without dividing by cos: (3.535 + 2.181 a) / (m sin (1 + 2.276 a + 2.577 a^2))
    for a < 1.6, else 1 / cos (then cos >= 1.6 m sin); bounded by about 3.5 / m at grazing."""
    c, ms, a = _smith_terms(cos_theta, m)
    fit = _safe_div(3.535 + 2.181 * a, ms * (1 + 2.276 * a + 2.577 * a * a))
    full = _safe_div(np.ones_like(c), c)
    return np.where(c > 0, np.where(a >= 1.6, full, fit), 0).astype(c.dtype, copy=False)


def g_smith(n_dot_v: ArrayLike, n_dot_l: ArrayLike, m: ArrayLike) -> NDArray:
    """Separable Smith G = G1(V) G1(L) of the Beckmann distribution (Mitsuba 3's form)."""
    return smith_g1(n_dot_v, m) * smith_g1(n_dot_l, m)


def cook_torrance(
    normal: ArrayLike,
    to_light: ArrayLike,
    to_view: ArrayLike,
    *,
    n: ArrayLike,
    k: ArrayLike,
    m: ArrayLike,
    s: ArrayLike,
    albedo: ArrayLike,
    g: GKind = "v-cavity",
) -> NDArray:
    """The Cook-Torrance BRDF [1/sr] for unit vectors shaped (..., 3); result shaped (...).

    ``n``, ``k``, ``m``, ``s``, ``albedo`` are scalars or arrays broadcasting against (...).
    Zero unless N.L > 0 and N.V > 0. Finite and non-negative for every input of unit vectors
    (including V = -L and back-facing normals) and m in [1e-6, 1]; keeps float32 as float32.
    """
    nrm, lgt, vw = (np.asarray(a) for a in (normal, to_light, to_view))
    dt = _float_dtype(nrm, lgt, vw)
    nrm, lgt, vw = (a.astype(dt, copy=False) for a in (nrm, lgt, vw))
    nl = _dot(nrm, lgt)
    nv = _dot(nrm, vw)
    h_un = lgt + vw  # unnormalised half vector
    h_len = np.sqrt(_dot(h_un, h_un))
    nh_un = _dot(nrm, h_un)
    nh = _safe_div(nh_un, h_len)
    vh = _safe_div(_dot(vw, h_un), h_len)  # = |L + V| / 2 for unit L, V
    t2 = tan2_half(nrm, h_un)
    d = beckmann_d(nh, t2, m)
    f = fresnel_conductor(vh, n, k)
    if g == "v-cavity":
        g_over = g_vcavity_over_cos(nh, nv, nl, vh)
    elif g == "smith":
        g_over = smith_g1_over_cos(nv, m) * smith_g1_over_cos(nl, m)
    else:
        raise ValueError(f"unknown G model {g!r}; expected 'v-cavity' or 'smith'")
    s_ = np.asarray(s, dtype=dt)
    spec = s_ * f * d * g_over / 4
    diff = (1 - s_) * np.asarray(albedo, dtype=dt) / dt.type(np.pi)
    out = np.where((nl > 0) & (nv > 0), spec + diff, 0)
    return np.asarray(out, dtype=dt)


def sample_beckmann(u1: ArrayLike, u2: ArrayLike, m: ArrayLike) -> NDArray:
    """Microfacet normals (..., 3) in the local frame (z = surface normal) distributed with
    density D(h) cos(th_h) per solid angle: tan^2 th_h = -m^2 ln(1 - u1), phi = 2 pi u2.

    ``u1`` is clamped to [0, 1 - eps] (u1 = 1 would give tan^2 = Inf). The reflected direction
    L = 2 (V.h) h - V then has pdf D cos(th_h) / (4 V.h).
    """
    a = np.asarray(u1)
    dt = _float_dtype(a, u2)
    eps = np.finfo(dt).eps
    a = np.clip(a.astype(dt, copy=False), 0, 1 - eps)
    phi = (2 * np.pi) * np.asarray(u2, dtype=dt)
    t2 = -(np.asarray(m, dtype=dt) ** 2) * np.log1p(-a)
    cos = 1 / np.sqrt(1 + t2)
    sin = np.sqrt(t2) * cos
    return np.stack(np.broadcast_arrays(sin * np.cos(phi), sin * np.sin(phi), cos), axis=-1).astype(
        dt, copy=False
    )
