#version 420 core
// The camera twin's whole image in one fragment shader: each framebuffer pixel belongs to one
// tile (one scene of a batch), casts SS_N x SS_N stratified rays through its footprint,
// intersects them with the planar plate analytically, evaluates the defect height field and
// normals, lights the hit by the projector or the screen emitter and averages. Output: linear
// radiance x exposure (sensor units), float32, never NaN/Inf. Per-tile scene parameters come
// from the RGBA32F texture u_params (layout: sim/camera/gl/params.py).
//
// Compile-time constants (pyrender program-cache defines): SS_N (supersampling per axis),
// LOBE_N (screen lobe samples), MARCH_STEPS (height-field march), PREFILTER_ON, G_SMITH,
// BRDF_PROBE (test mode: shade given (N, L, V) per pixel instead of a scene).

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

struct Cam {
    vec3 pos; float focal;   // focal length [px]
    vec3 fwd; float cx;      // principal point [px from the left edge]
    vec3 right; float cy;    // [px from the top edge]
    vec3 up; float gain;     // irradiance x exposure
};

struct Light {
    vec3 dir;                // unit vector towards the emitter (the lighting direction)
    float distance;          // screen distance [mm]
    int emitter;             // 0 projector, 1 screen
    bool full;               // parallax path (ray-march the height field)
};

struct Mat {
    float n, k, m, s, albedo, defect_albedo;
};

vec4 P(int t, int i) { return texelFetch(u_params, ivec2(i, t), 0); }

// Low-discrepancy points: the Hammersley set, u1 = (i + 0.5) / N clamped below 1, u2 the base-2
// radical inverse of i.
float radical_inverse(uint i)
{
    i = (i << 16u) | (i >> 16u);
    i = ((i & 0x55555555u) << 1u) | ((i & 0xAAAAAAAAu) >> 1u);
    i = ((i & 0x33333333u) << 2u) | ((i & 0xCCCCCCCCu) >> 2u);
    i = ((i & 0x0F0F0F0Fu) << 4u) | ((i & 0xF0F0F0F0u) >> 4u);
    i = ((i & 0x00FF00FFu) << 8u) | ((i & 0xFF00FF00u) >> 8u);
    return float(i) * 2.3283064365386963e-10;
}

// An orthonormal frame around n (for lobe sampling).
void frame(vec3 n, out vec3 t, out vec3 b)
{
    vec3 a = abs(n.z) < 0.999 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0);
    t = normalize(cross(a, n));
    b = cross(n, t);
}

// Radiance the screen emits towards x along -w (w points from x to the screen); 0 off screen.
vec3 screen_radiance(vec3 x, vec3 w, Light lt, Pattern pt)
{
    float c = dot(w, lt.dir);
    if (c <= 1e-6) return vec3(0.0);
    vec3 centre = lt.distance * lt.dir;
    float t = dot(centre - x, lt.dir) / c;
    if (t <= 0.0) return vec3(0.0);
    vec3 q = x + t * w - centre;
    // screen axes: ex in the plane of incidence, ey = +y; both perpendicular to lt.dir
    vec3 ex = normalize(vec3(lt.dir.z, 0.0, -lt.dir.x));
    vec2 s = vec2(dot(q, ex), q.y);
    if (max(abs(s.x), abs(s.y)) >= pt.half_w) return vec3(0.0);
    return pattern_point(s, pt);
}

// Screen emitter: specular part by importance sampling the Beckmann lobe (H ~ D(H) NH), diffuse
// part by cosine-weighted directions, both from the same Hammersley points.
vec3 shade_screen(vec3 x, vec3 N, vec3 V, Mat mt, float albedo, Light lt, Pattern pt)
{
    float nv = dot(N, V);
    if (nv <= 0.0) return vec3(0.0);
    vec3 T, B;
    frame(N, T, B);
    vec3 spec = vec3(0.0), diff = vec3(0.0);
    float m2 = max(mt.m * mt.m, 1e-30);
    for (int i = 0; i < LOBE_N; ++i) {
        float u1 = min((float(i) + 0.5) / float(LOBE_N), 1.0 - 1e-7);
        float u2 = radical_inverse(uint(i));
        float phi = 2.0 * PI * u2;
        vec2 cs = vec2(cos(phi), sin(phi));
        // Beckmann half-vector: tan^2 = -m^2 ln(1 - u1)
        float tan2 = -m2 * log(1.0 - u1);
        float ch = inversesqrt(1.0 + tan2);
        float sh = sqrt(max(1.0 - ch * ch, 0.0));
        vec3 H = normalize(ch * N + sh * (cs.x * T + cs.y * B));
        float vh = dot(V, H);
        if (vh > 0.0) {
            vec3 L = 2.0 * vh * H - V;
            float nl = dot(N, L);
            float nh = dot(N, H);
            if (nl > 0.0 && nh > 0.0) {
                float F = fresnel_conductor(vh, mt.n, mt.k);
#ifdef G_SMITH
                float G = smith_g1_over_cos(nv, mt.m) * smith_g1_over_cos(nl, mt.m) * nv * nl;
#else
                float G = min(1.0, min(2.0 * nh * nv / vh, 2.0 * nh * nl / vh));
#endif
                // f NL / pdf(L) with pdf(L) = D NH / (4 VH): s F G VH / (NV NH)
                spec += screen_radiance(x, L, lt, pt) * (mt.s * F * G * vh / (nv * nh));
            }
        }
        // cosine-weighted direction for the diffuse term: f NL / pdf = (1 - s) albedo
        float r = sqrt(u1);
        vec3 Ld = normalize(r * (cs.x * T + cs.y * B) + sqrt(max(1.0 - u1, 0.0)) * N);
        diff += screen_radiance(x, Ld, lt, pt);
    }
    return (spec + (1.0 - mt.s) * albedo * diff) / float(LOBE_N);
}

vec3 shade_sample(vec2 uv, int t, Cam cam, Light lt, Mat mt, Defect df, Pattern pt, float plate)
{
    float u = uv.x - cam.cx;
    float v = cam.cy - uv.y;
    vec3 D = cam.fwd * cam.focal + cam.right * u + cam.up * v;
    float dl = length(D);
    vec3 d = D / dl;
    if (d.z >= -1e-7) return vec3(0.0);
    float t0 = -cam.pos.z / d.z;
    vec3 p = cam.pos + t0 * d;
    float half_plate = 0.5 * plate;
    if (abs(p.x) > half_plate || abs(p.y) > half_plate) return vec3(0.0);  // background

    bool colour;
    vec3 hg = height_grad(p.xy, df, plate, colour);
    vec3 x = p;
    if (lt.full && hg.x < 0.0) {
        x = march_height(p, d, df, plate);
        hg = height_grad(x.xy, df, plate, colour);
    }
    vec3 N = normal_from_grad(hg.yz);
    vec3 V = -d;
    float albedo = colour ? mt.defect_albedo : mt.albedo;

    if (lt.emitter == 1) return shade_screen(x, N, V, mt, albedo, lt, pt) * cam.gain;

    // projector: the pattern value where the light ray through x meets z = 0
    vec3 L = lt.dir;
    if (lt.full && shadowed(x, L, df, plate)) return vec3(0.0);
    vec2 q = x.xy;
    if (x.z < 0.0) q -= (x.z / max(L.z, 1e-4)) * L.xy;
    vec3 E;
#ifdef PREFILTER_ON
    // the sub-sample's footprint on the plane: the ray-plane hit's Jacobian times the half-size
    float tD = t0 / dl;
    vec3 dpdu = tD * (cam.right - D * (cam.right.z / D.z));
    vec3 dpdv = tD * (cam.up - D * (cam.up.z / D.z));
    float hs = 0.5 / float(SS_N);
    // (the small shear of off-axis pixels is left out, as in sim.camera.plate.footprint_mm)
    vec2 half_mm = hs * vec2(abs(dpdu.x), abs(dpdv.y));
    E = pattern_box(q, half_mm, pt);
#else
    E = pattern_point(q, pt);
#endif
    return brdf_cos(N, L, V, mt.n, mt.k, mt.m, mt.s, albedo) * E * cam.gain;
}

void main()
{
    ivec2 fc = ivec2(gl_FragCoord.xy);
    ivec2 tile = fc / u_tile;
    int t = tile.y * u_tiles_x + tile.x;
    if (t >= u_ntiles || tile.x >= u_tiles_x) { frag = vec4(0.0); return; }
    ivec2 px = fc - tile * u_tile;  // (col, row); row 0 is the image's top after read-back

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
    vec4 p0 = P(t, 0), p1 = P(t, 1), p2 = P(t, 2), p3 = P(t, 3), p4 = P(t, 4);
    Cam cam = Cam(p0.xyz, p0.w, p1.xyz, p1.w, p2.xyz, p2.w, p3.xyz, p3.w);
    Light lt = Light(p4.xyz, p4.w, int(p8.z), p8.w > 0.5);
    Defect df = Defect(int(p6.z), p6.w, p9.z, p9.w, P(t, 10).x, int(p7.x), int(p9.x), int(p9.y));
    float plate = p7.y;
    Pattern pt = Pattern(int(p7.w), int(p8.x), int(p8.y), p7.z, 0.5 * plate);
    for (int b = 0; b < SS_N; ++b) {
        for (int a = 0; a < SS_N; ++a) {
            vec2 uv = vec2(px) + (vec2(float(a), float(b)) + 0.5) / float(SS_N);
            c += shade_sample(uv, t, cam, lt, mt, df, pt, plate);
        }
    }
    c /= float(SS_N * SS_N);
#endif
    // no NaN or Inf may reach an image: NaN fails every comparison and becomes 0
    c = vec3(c.x >= 0.0 ? min(c.x, F32_BIG) : 0.0, c.y >= 0.0 ? min(c.y, F32_BIG) : 0.0,
             c.z >= 0.0 ? min(c.z, F32_BIG) : 0.0);
    frag = vec4(c, 1.0);
}
