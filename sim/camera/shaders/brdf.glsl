// Cook-Torrance BRDF [1/sr], a float32 port of sim.optics.cook_torrance (issue 3 section 2):
//   f = s F D G / (4 NL NV) + (1 - s) albedo / pi
// Same forms as the reference, step for step, so the float32 results agree to rounding:
// tan^2 of the half-angle as |N x H|^2 / (N.H)^2 of the unnormalised H, Beckmann D as
// exp(-t/m^2 + 2 log(1 + t)) / (pi m^2), the cancellation-free exact Fresnel of n + ik,
// G / (NL NV) as a min() of bounded ratios with cosines floored at COS_FLOOR. Zero unless
// N.L > 0 and N.V > 0; finite for every input of unit vectors and m in [1e-6, 1].

const float PI = 3.14159265358979;
const float F32_BIG = 1e30;
const float COS_FLOOR = 1e-6;
const float TAN2_MAX = 1e30;

float safe_div(float num, float den, float fill) { return den > 0.0 ? num / den : fill; }

float hypot2(float x, float y)
{
    float big = max(abs(x), abs(y));
    if (big == 0.0) return 0.0;
    float a = x / big, b = y / big;
    return big * sqrt(a * a + b * b);
}

// Exact unpolarised Fresnel reflectance of n + ik (k = 0: dielectric) at cos(incidence) c.
float fresnel_conductor(float c, float n, float k)
{
    c = clamp(c, 0.0, 1.0);
    float sin2 = (1.0 - c) * (1.0 + c);
    float x = ((n - k) * (n + k) - 1.0) + c * c;  // a^2 - b^2
    float y = 2.0 * n * k;                         // 2ab
    float mod = hypot2(x, y);                      // a^2 + b^2
    float big = mod + abs(x);
    float small = y * safe_div(y, big, 0.0);       // mod - |x| without its cancellation
    float a2 = 0.5 * (x >= 0.0 ? big : small);
    float b2 = 0.5 * (x >= 0.0 ? small : big);
    float a = sqrt(a2);
    float rs = safe_div((a - c) * (a - c) + b2, (a + c) * (a + c) + b2, 0.0);
    float ac = a * c;
    float b2c2 = b2 * c * c;
    float ratio = safe_div((ac - sin2) * (ac - sin2) + b2c2, (ac + sin2) * (ac + sin2) + b2c2, 1.0);
    return clamp(0.5 * rs * (1.0 + ratio), 0.0, 1.0);
}

// Normalised Beckmann D; tan2 from |N x H|^2 / (N.H)^2, 1/cos^4 as (1 + tan2)^2.
float beckmann_d(float nh, float tan2, float m)
{
    if (nh <= 0.0) return 0.0;
    float m2 = m * m;
    float r = min(tan2, 1e4 * m2) / m2;  // capped: above it D < exp(-9000) = 0
    return exp(-r + 2.0 * log(1.0 + tan2)) / (PI * m2);
}

// G1 / cos of Beckmann Smith (Walter et al. 2007 rational fit), bounded at grazing.
float smith_g1_over_cos(float c, float m)
{
    c = clamp(c, 0.0, 1.0);
    if (c <= 0.0) return 0.0;
    float ms = m * sqrt((1.0 - c) * (1.0 + c));
    float a = min(safe_div(c, ms, 1e30), 1.6);
    if (a >= 1.6) return 1.0 / c;
    return safe_div(3.535 + 2.181 * a, ms * (1.0 + 2.276 * a + 2.577 * a * a), 0.0);
}

float brdf(vec3 N, vec3 L, vec3 V, float n, float k, float m, float s, float albedo)
{
    float nl = dot(N, L);
    float nv = dot(N, V);
    if (nl <= 0.0 || nv <= 0.0) return 0.0;
    vec3 hu = L + V;  // unnormalised half vector
    float hlen = length(hu);
    float nhu = dot(N, hu);
    float nh = safe_div(nhu, hlen, 0.0);
    float vh = safe_div(dot(V, hu), hlen, 0.0);
    vec3 cr = cross(N, hu);
    float tan2 = nhu > 0.0 ? min(safe_div(dot(cr, cr), nhu * nhu, TAN2_MAX), TAN2_MAX) : TAN2_MAX;
    float D = beckmann_d(nh, tan2, m);
    float F = fresnel_conductor(vh, n, k);
#ifdef G_SMITH
    float g_over = smith_g1_over_cos(nv, m) * smith_g1_over_cos(nl, m);
#else
    float fnv = max(nv, COS_FLOOR), fnl = max(nl, COS_FLOOR), fvh = max(vh, COS_FLOOR);
    float fnh = max(nh, 0.0);
    float g_over = min(1.0 / (fnl * fnv), min(2.0 * fnh / (fvh * fnl), 2.0 * fnh / (fvh * fnv)));
#endif
    float spec = s * F * D * g_over / 4.0;
    return min(spec + (1.0 - s) * albedo / PI, F32_BIG);
}

// f(N, L, V) max(N.L, 0): the factor that turns irradiance into radiance.
float brdf_cos(vec3 N, vec3 L, vec3 V, float n, float k, float m, float s, float albedo)
{
    return brdf(N, L, V, n, k, m, s, albedo) * max(dot(N, L), 0.0);
}
