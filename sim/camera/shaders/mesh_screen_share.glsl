// The Beckmann lobe's share on the pattern screen, in slope space: a float32 port of
// sim.screen_prefilter.lobe_share (its docstrings have the derivation). The lobe is the standard
// normal in z = slope / (m / sqrt 2); each screen edge is a conic there (L . e = 0), linearised
// at its point nearest the lobe's centre (Newton steps alternated with the tangent line's foot);
// the share is 1 - sum P(beyond an edge) + sum over adjacent edges P(beyond both).
// Needs the screen's uniforms (u_scr_pos, u_scr_x/y/z, u_scr_size) declared before it.

const int SHARE_ITERS = 1;  // as sim.screen_prefilter.SHARE_ITERS
const float SHARE_FAR = 6.0;  // an edge this many sigma inside (to first order) stays first order
const float SHARE_RHO_MAX = 0.95;

// Numerical Recipes' Chebyshev erfc (relative error < 1.2e-7): the normal CDF at x.
float ndtr(float x)
{
    float z = abs(x) * 0.70710678118654752;
    float t = 1.0 / (1.0 + 0.5 * z);
    float poly = 0.17087277;
    poly = -0.82215223 + t * poly;
    poly = 1.48851587 + t * poly;
    poly = -1.13520398 + t * poly;
    poly = 0.27886807 + t * poly;
    poly = -0.18628806 + t * poly;
    poly = 0.09678418 + t * poly;
    poly = 0.37409196 + t * poly;
    poly = 1.00002368 + t * poly;
    poly = -1.26551223 + t * poly;
    float half_erfc = 0.5 * t * exp(-z * z + poly);
    return x >= 0.0 ? 1.0 - half_erfc : half_erfc;
}

// P(X < a, Y < b), correlation rho (Drezner-Wesolowsky over the correlation, 8 Gauss-Legendre
// nodes), as sim.screen_prefilter.bivariate_below.
float bivariate_below(float a, float b, float rho)
{
    const float GX[8] = float[8](-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                 -0.1834346424956498, 0.1834346424956498, 0.5255324099163290,
                                 0.7966664774136267, 0.9602898564975363);
    const float GW[8] = float[8](0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                 0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                 0.2223810344533745, 0.1012285362903763);
    rho = clamp(rho, -SHARE_RHO_MAX, SHARE_RHO_MAX);
    float acc = 0.0;
    for (int i = 0; i < 8; ++i) {
        float r = 0.5 * rho * (GX[i] + 1.0);
        float q = 1.0 - r * r;
        acc += GW[i] * exp(-(a * a - 2.0 * r * a * b + b * b) / (2.0 * q)) / sqrt(q);
    }
    return ndtr(a) * ndtr(b) + 0.5 * rho * acc / (2.0 * PI);
}

// g = L . e for the view mirrored about the microfacet of slope s, and its gradient in slope.
float edge_cos(vec2 s, vec3 n, vec3 v, vec3 t1, vec3 t2, vec3 e, out vec2 grad)
{
    vec3 h = n + s.x * t1 + s.y * t2;
    float hl = length(h);
    vec3 hh = h / hl;
    float vh = dot(v, hh), eh = dot(e, hh);
    vec3 d1 = (t1 - hh * dot(hh, t1)) / hl;
    vec3 d2 = (t2 - hh * dot(hh, t2)) / hl;
    grad = vec2(2.0 * dot(v, d1) * eh + 2.0 * vh * dot(e, d1),
                2.0 * dot(v, d2) * eh + 2.0 * vh * dot(e, d2));
    return 2.0 * vh * eh - dot(v, e);
}

// The edge's half-plane nu . z > -c in the standardised slope, linearised at the point of the
// edge's branch nearest the lobe's centre (sim.screen_prefilter.edge_bounds): from the slope that
// mirrors the view onto target (the edge's point beside the mirror hit), steps to the tangent
// line's foot and back onto the curve.
void edge_bound(vec3 p, vec3 n, vec3 v, vec3 t1, vec3 t2, vec3 e, vec3 target, float sig,
                out vec2 nu, out float c)
{
    vec2 zero = vec2(0.0), gr, gr0;
    float g0 = edge_cos(zero, n, v, t1, t2, e, gr0);
    float gn0 = max(length(gr0), 1e-30);
    float c0 = g0 / gn0 / sig;  // the first-order distance
    nu = gr0 / gn0;
    c = clamp(c0, -40.0, 40.0);
    if (c0 > SHARE_FAR) return;
    vec3 hh = normalize(normalize(target - p) + v);
    float hn = dot(hh, n);
    if (!(hn > 1e-6 && dot(hh, v) > 0.0)) {  // the lobe cannot mirror onto the edge
        c = g0 > 0.0 ? 40.0 : -40.0;
        return;
    }
    vec2 s0 = vec2(dot(hh, t1), dot(hh, t2)) / hn;
    vec2 s = s0;
    for (int k = 0; k < SHARE_ITERS; ++k) {
        edge_cos(s, n, v, t1, t2, e, gr);
        vec2 u = gr / max(length(gr), 1e-30);
        s = dot(u, s) * u;
        float g = edge_cos(s, n, v, t1, t2, e, gr);
        s -= (g / max(dot(gr, gr), 1e-30)) * gr;
    }
    vec3 hs = normalize(n + s.x * t1 + s.y * t2);
    if (!(dot(2.0 * dot(hs, v) * hs - v, u_scr_z) < 0.0)) s = s0;  // keep the edge's branch
    float g = edge_cos(s, n, v, t1, t2, e, gr);
    float gn = max(length(gr), 1e-30);
    nu = gr / gn;
    float cn = (g / gn - dot(nu, s)) / sig;
    c = clamp(isnan(cn) ? -40.0 : cn, -40.0, 40.0);
}

// The share of the lobe on the screen, and its centroid in slope (along t1, t2); xy0 is the
// mirror hit on the screen's plane when hit0.
float lobe_share(vec3 p, vec3 n, vec3 v, vec3 t1, vec3 t2, float m, bool hit0, vec2 xy0,
                 out vec2 lobe_mid)
{
    lobe_mid = vec2(0.0);
    vec3 q = p - u_scr_pos;
    float pz = dot(q, u_scr_z), px = dot(q, u_scr_x), py = dot(q, u_scr_y);
    if (!(pz > 0.0)) return 0.0;
    vec2 hf = 0.5 * u_scr_size;
    vec3 es[4] = vec3[4](normalize(-pz * u_scr_x - (hf.x - px) * u_scr_z),
                         normalize(pz * u_scr_x - (hf.x + px) * u_scr_z),
                         normalize(-pz * u_scr_y - (hf.y - py) * u_scr_z),
                         normalize(pz * u_scr_y - (hf.y + py) * u_scr_z));
    vec2 anchor = clamp(hit0 ? xy0 : vec2(px, py), -hf, hf);
    vec2 tg[4] = vec2[4](vec2(hf.x, anchor.y), vec2(-hf.x, anchor.y),
                         vec2(anchor.x, hf.y), vec2(anchor.x, -hf.y));
    float sig = m * 0.70710678118654752;
    vec2 nus[4];
    float cs[4];
    float share = 1.0;
    for (int i = 0; i < 4; ++i) {
        vec3 target = u_scr_pos + tg[i].x * u_scr_x + tg[i].y * u_scr_y;
        edge_bound(p, n, v, t1, t2, es[i], target, sig, nus[i], cs[i]);
        share -= ndtr(-cs[i]);
        float mills = exp(-0.5 * cs[i] * cs[i]) * 0.3989422804014327 / max(ndtr(cs[i]), 1e-30);
        lobe_mid += min(mills, 40.0) * nus[i];
    }
    // beyond two opposite edges at once: the mirrored ray points away from the screen
    if ((cs[0] < 0.0 && cs[1] < 0.0) || (cs[2] < 0.0 && cs[3] < 0.0)) return 0.0;
    for (int i = 0; i < 2; ++i)
        for (int j = 2; j < 4; ++j)
            share += bivariate_below(-cs[i], -cs[j], dot(nus[i], nus[j]));
    lobe_mid *= sig;
    return clamp(share, 0.0, 1.0);
}
