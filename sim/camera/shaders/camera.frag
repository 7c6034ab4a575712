#version 420 core
// The camera twin's whole image in one fragment shader: each framebuffer pixel belongs to one
// tile (one scene of a batch), casts SS_N x SS_N stratified rays through its footprint,
// intersects them with the planar plate analytically, evaluates the defect height field and
// normals, lights the hit by the projector or the screen emitter and averages. Output: linear
// radiance x exposure (sensor units), float32, never NaN/Inf. Per-tile scene parameters come
// from the RGBA32F texture u_params (layout: sim/camera/gl/params.py).
//
// Compile-time constants (pyrender program-cache defines): SS_N (supersampling per axis),
// DEFECT_PITCH_MM (defect-footprint supersampling, Quality.defect_pitch_mm; absent when off),
// LOBE_N (screen lobe samples), MARCH_STEPS and MARCH_STEP_MM (height-field marches),
// PREFILTER_ON, G_SMITH, EMITTER_SCREEN and FULL_PATH (program variants per scene),
// BRDF_PROBE (test mode: shade given (N, L, V) per pixel instead of a scene).
// Defect passes (sim/camera/gl/split.py): NO_DEFECTS (a golden plate: the defect term is 0, so
// it is not compiled; llvmpipe runs code behind a false branch or a zero-trip loop anyway),
// PASS_FLAT (the sub-samples only) and PASS_DEFECTS (the defect term only, drawn over the
// pixels near a defect and added by blending). The two passes write raw sums; the engine
// applies the final clamp below to their sum on read-back, so the image equals one pass's.

#include "brdf.glsl"
#include "defects.glsl"
#include "pattern.glsl"

layout(binding = 0) uniform sampler2D u_params;
uniform ivec2 u_tile;     // tile size (width, height) px
uniform int u_tiles_x;    // tiles per framebuffer row
uniform int u_ntiles;
#ifdef BRDF_PROBE
layout(binding = 4) uniform sampler2D u_probe;  // N, L, V of pixel (i, j) at texels (3i .. 3i + 2, j); one tile
#endif

out vec4 frag;
float u_irradiance;  // the tile's irradiance (a global set once in main)

struct Cam {
    vec3 pos; float focal;   // focal length [px]
    vec3 fwd; float cx;      // principal point [px from the left edge]
    vec3 right; float cy;    // [px from the top edge]
    vec3 up; float exposure;
};

struct Light {
    vec3 dir;                // unit vector towards the emitter (the lighting direction)
    float distance;          // screen distance [mm]
    float angle;             // light_deg [rad]
};

struct Mat {
    float n, k, m, s, albedo, defect_albedo;
};

vec4 P(int t, int i) { return texelFetch(u_params, ivec2(i, t), 0); }

// Low-discrepancy points: the Hammersley set, u1 = (i + 0.5) / N, u2 the base-2 radical
// inverse of i; each sub-sample rotates them (Cranley-Patterson) by its own hashed offset, as
// the numpy reference does with its seeded generator (the two agree in distribution, not in
// the individual points).
float radical_inverse(uint i)
{
    i = (i << 16u) | (i >> 16u);
    i = ((i & 0x55555555u) << 1u) | ((i & 0xAAAAAAAAu) >> 1u);
    i = ((i & 0x33333333u) << 2u) | ((i & 0xCCCCCCCCu) >> 2u);
    i = ((i & 0x0F0F0F0Fu) << 4u) | ((i & 0xF0F0F0F0u) >> 4u);
    i = ((i & 0x00FF00FFu) << 8u) | ((i & 0xFF00FF00u) >> 8u);
    return float(i) * 2.3283064365386963e-10;
}

uint pcg(uint v)
{
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

vec4 rotations(ivec2 px, int sub, int tile)
{
    uint h = pcg(uint(px.x) + pcg(uint(px.y) + pcg(uint(sub) + pcg(uint(tile)))));
    uint h2 = pcg(h), h3 = pcg(h2), h4 = pcg(h3);
    return vec4(float(h), float(h2), float(h3), float(h4)) * 2.3283064365386963e-10;
}

// A unit frame (t, b, n) around n (Duff et al. 2017).
void frame(vec3 n, out vec3 t, out vec3 b)
{
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + sgn * n.x * n.x * a, sgn * c, -sgn * n.x);
    b = vec3(c, sgn + n.y * n.y * a, -n.y);
}

// Radiance reaching x from direction w (unit, towards the screen): irradiance x value / pi on
// the screen, 0 off it. With PREFILTER_ON the look-up is the pattern's mean over the sample's
// share of the screen, a square of area t^2 / (cos_screen K pdf) (pdf: the direction's density,
// K samples), as numpy_engine._screen_radiance. (A mip-chain look-up is 2.5x faster
// but biases the image by ~2% against the reference's exact box: not used.)
// `share`: the number of samples whose share of the screen one look-up covers (LOBE_N; the
// defect strata take fewer samples each but keep the preset's box, see defect_delta).
vec3 screen_radiance(vec3 x, vec3 w, float pdf, float share, Light lt, Pattern pt)
{
    float c = dot(w, lt.dir);
    if (c <= 1e-9) return vec3(0.0);
    vec3 centre = lt.distance * lt.dir;
    float t = dot(centre - x, lt.dir) / c;
    if (t <= 0.0) return vec3(0.0);
    vec3 q = x + t * w - centre;
    vec3 ex = vec3(cos(lt.angle), 0.0, -sin(lt.angle));
    vec2 s = vec2(dot(q, ex), q.y);
    if (max(abs(s.x), abs(s.y)) > pt.half_w) return vec3(0.0);
#ifdef PREFILTER_ON
    float side = 2.0 * pt.half_w;
    float area = pdf > 0.0 ? t * t / (max(c, 1e-9) * share * pdf) : side * side;
    float width = min(sqrt(area), side);
    return pattern_box(s, vec2(0.5 * width), pt) * (u_irradiance / PI);
#else
    return pattern_point(s, pt) * (u_irradiance / PI);
#endif
}

// Screen emitter: the specular lobe importance-sampled (microfacet normals h ~ D cos, weight
// s F G VH / (NV NH)), the diffuse term cosine-sampled (weight (1 - s) albedo), `count` each
// (LOBE_N for the pixel's sub-samples; fewer on defect strata, see defect_lobe_count).
vec3 shade_screen(vec3 x, vec3 N, vec3 V, Mat mt, float albedo, Light lt, Pattern pt, vec4 rot,
                  int count)
{
    float nv = dot(N, V);
    if (nv <= 0.0) return vec3(0.0);
    vec3 T, B;
    frame(N, T, B);
    vec3 spec = vec3(0.0), diff = vec3(0.0);
    float m2 = mt.m * mt.m;
    float share = float(LOBE_N);
    for (int i = 0; i < count; ++i) {
        vec2 u0 = vec2((float(i) + 0.5) / float(count), radical_inverse(uint(i)));
        vec2 u = fract(u0 + rot.xy);
        float u1 = min(u.x, 1.0 - 1.2e-7);  // u1 = 1 would give tan^2 = Inf
        float phi = 2.0 * PI * u.y;
        float tan2 = -m2 * log(1.0 - u1);
        float ch = inversesqrt(1.0 + tan2);
        float sh = sqrt(tan2) * ch;
        vec3 H = sh * cos(phi) * T + sh * sin(phi) * B + ch * N;
        float vh = dot(V, H);
        vec3 L = 2.0 * vh * H - V;
        float nl = dot(N, L);
        if (nl > 0.0 && vh > 0.0) {
            float F = fresnel_conductor(vh, mt.n, mt.k);
#ifdef G_SMITH
            float G = smith_g1_over_cos(nv, mt.m) * smith_g1_over_cos(nl, mt.m) * nv * nl;
#else
            float G = min(1.0, min(2.0 * ch * nv / max(vh, COS_FLOOR), 2.0 * ch * nl / max(vh, COS_FLOOR)));
#endif
            float D = beckmann_d(ch, tan2, mt.m);
            float pdf = D * ch / (4.0 * max(vh, COS_FLOOR));
            float wgt = mt.s * F * G * vh / (max(nv, COS_FLOOR) * ch);
            spec += wgt * screen_radiance(x, L, pdf, share, lt, pt);
        }
        vec2 ud = fract(u0 + rot.zw);
        float r = sqrt(ud.x);
        float phd = 2.0 * PI * ud.y;
        float cz = sqrt(max(1.0 - ud.x, 0.0));
        vec3 Ld = r * cos(phd) * T + r * sin(phd) * B + cz * N;
        diff += screen_radiance(x, Ld, cz / PI, share, lt, pt);
    }
    return (spec + (1.0 - mt.s) * albedo * diff) / float(count);
}

// The unit camera ray through image coordinates uv [px from the top-left]; D unnormalised.
vec3 ray_dir(vec2 uv, Cam cam, out vec3 D)
{
    float u = uv.x - cam.cx;
    float v = cam.cy - uv.y;
    D = cam.fwd * cam.focal + cam.right * u + cam.up * v;
    return D / length(D);
}

// One sample standing for a stratum of sub_px pixels (the pattern's box), centred at uv.
vec3 shade_sample(vec2 uv, vec2 sub_px, vec4 rot, int count, Cam cam, Light lt, Mat mt,
                  Defect df, Pattern pt, float plate)
{
    vec3 D;
    vec3 d = ray_dir(uv, cam, D);
    float dl = length(D);
    if (d.z >= -1e-7) return vec3(0.0);
    float t0 = -cam.pos.z / d.z;
    vec3 p = cam.pos + t0 * d;
    float half_plate = 0.5 * plate;
    if (abs(p.x) > half_plate || abs(p.y) > half_plate) return vec3(0.0);  // background

    bool colour;
    vec3 hg = height_grad(p.xy, df, plate, colour);
    vec3 x = p;
#ifdef FULL_PATH
    if (hg.x < 0.0) {
        x = march_height(p, d, df, plate);
        hg = height_grad(x.xy, df, plate, colour);
    }
#endif
    vec3 N = normal_from_grad(hg.yz);
    vec3 V = -d;
    float albedo = colour ? mt.defect_albedo : mt.albedo;

#ifdef EMITTER_SCREEN
    return shade_screen(x, N, V, mt, albedo, lt, pt, rot, count) * cam.exposure;
#else

    // projector: the pattern value where the light ray through x meets z = 0
    vec3 L = lt.dir;
#ifdef FULL_PATH
    if (shadowed(x, L, df, plate)) return vec3(0.0);
#endif
    vec2 q = x.xy;
    if (x.z < 0.0) q -= (x.z / max(L.z, 1e-12)) * L.xy;
    vec3 E;
#ifdef PREFILTER_ON
    // the sub-sample's footprint on the plane: the ray-plane hit's Jacobian times the half-size
    float tD = t0 / dl;
    vec3 dpdu = tD * (cam.right - D * (cam.right.z / D.z));
    vec3 dpdv = tD * (cam.up - D * (cam.up.z / D.z));
    // (the small shear of off-axis pixels is left out, as in sim.camera.plate.footprint_mm)
    vec2 half_mm = 0.5 * sub_px * vec2(abs(dpdu.x), abs(dpdv.y));
    E = pattern_box(q, half_mm, pt);
#else
    E = pattern_point(q, pt);
#endif
    return brdf_cos(N, L, V, mt.n, mt.k, mt.m, mt.s, albedo) * u_irradiance * E * cam.exposure;
#endif
}

#include "defect_strata.glsl"

void main()
{
    ivec2 fc = ivec2(gl_FragCoord.xy);
    ivec2 tile = fc / u_tile;
    int t = tile.y * u_tiles_x + tile.x;
    if (t >= u_ntiles || tile.x >= u_tiles_x) { frag = vec4(0.0); return; }
    ivec2 px = fc - tile * u_tile;  // (col, row); row 0 is the image's top after read-back
#ifndef BRDF_PROBE
    ivec2 image = ivec2(P(t, 12).xy);
    if (px.x >= image.x || px.y >= image.y) { frag = vec4(0.0); return; }  // tile padding
#endif

    vec4 p5 = P(t, 5), p6 = P(t, 6), p7 = P(t, 7), p8 = P(t, 8), p9 = P(t, 9);
    Mat mt = Mat(p5.x, p5.y, p5.z, p5.w, p6.x, p6.y);
    vec3 c = vec3(0.0);
#ifdef BRDF_PROBE
    int k = 3 * px.x;
    vec3 N = texelFetch(u_probe, ivec2(k, px.y), 0).xyz;
    vec3 L = texelFetch(u_probe, ivec2(k + 1, px.y), 0).xyz;
    vec3 V = texelFetch(u_probe, ivec2(k + 2, px.y), 0).xyz;
    c = vec3(brdf(N, L, V, mt.n, mt.k, mt.m, mt.s, mt.albedo));
#else
    vec4 p0 = P(t, 0), p1 = P(t, 1), p2 = P(t, 2), p3 = P(t, 3), p4 = P(t, 4), p10 = P(t, 10);
    Cam cam = Cam(p0.xyz, p0.w, p1.xyz, p1.w, p2.xyz, p2.w, p3.xyz, p3.w);
    Light lt = Light(p4.xyz, p4.w, p10.y);
    u_irradiance = p9.w;
    Defect df = Defect(int(p6.z), p6.w, p9.z, p10.x, p10.z, int(p7.x), int(p9.x), int(p9.y));
    float plate = p7.y;
    Pattern pt = Pattern(int(p7.w), int(p8.x), int(p8.y), p7.z, p8.w, P(t, 11).xyz);
#ifdef DEFECT_PITCH_MM
    Defect plain = df;
    plain.kind = KIND_NONE;  // the n x n sub-samples see the flat plate; defects come after
#else
    Defect plain = df;
#endif
#ifdef PASS_DEFECTS
    c = defect_term(px, t, cam, lt, mt, df, plain, pt, plate);
#else
    for (int b = 0; b < SS_N; ++b) {
        for (int a = 0; a < SS_N; ++a) {
            vec2 uv = vec2(px) + (vec2(float(a), float(b)) + 0.5) / float(SS_N);
#ifdef EMITTER_SCREEN
            vec4 rot = rotations(px, b * SS_N + a, t);
#else
            vec4 rot = vec4(0.0);
#endif
            c += shade_sample(uv, vec2(1.0 / float(SS_N)), rot, LOBE_N, cam, lt, mt, plain, pt,
                              plate);
        }
    }
    c /= float(SS_N * SS_N);
#ifdef DEFECT_PITCH_MM
#ifndef NO_DEFECTS
#ifndef PASS_FLAT
    c += defect_term(px, t, cam, lt, mt, df, plain, pt, plate);
#endif
#endif
#endif
#endif
#endif
#ifdef PASS_FLAT
    frag = vec4(c, 1.0);  // raw: the defect pass adds to it, the engine clamps the sum
#else
#ifdef PASS_DEFECTS
    frag = vec4(c, 1.0);
#else
    // no NaN or Inf may reach an image: NaN fails every comparison and becomes 0
    c = vec3(c.x >= 0.0 ? min(c.x, F32_BIG) : 0.0, c.y >= 0.0 ? min(c.y, F32_BIG) : 0.0,
             c.z >= 0.0 ? min(c.z, F32_BIG) : 0.0);
    frag = vec4(c, 1.0);
#endif
#endif
}
