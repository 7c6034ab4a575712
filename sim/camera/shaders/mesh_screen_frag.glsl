#version 330 core
// The cell camera twin under a pattern screen seen in reflection: a float32 port of
// sim.screen_prefilter.prefiltered_radiance, step for step (its docstring has the method and
// where it departs from the reference integral). Per fragment (one sub-sample): the shading
// normal perturbed by the defects (mesh_defects.glsl), the mirrored view ray's hit on the
// screen and its Jacobian with respect to the microfacet slope (so the lobe's footprint on the
// screen, anisotropic), up to SCR_TAPS look-ups of the screen's blur stack (a 3D texture:
// Gaussian blurs half an octave apart, dark beyond the screen) along the footprint's major axis,
// each tap a microfacet slope traced to the screen,
// the taps giving the pattern's mean over the screen's part of the lobe (the stack's rgb over its
// alpha, the screen's coverage blurred alike) and the lobe's share on the screen computed in slope
// space (mesh_screen_share.glsl) its amount,
// times the lobe's directional albedo A(N.V) from a table; plus the diffuse term from the exact
// form factors of SCR_GRID x SCR_GRID cells of the screen (their vector irradiance formed at the
// vertices and interpolated, N . vector here) times their mean radiance.
// Output: linear radiance x exposure (sensor units), float32, never NaN or Inf.
// Defines: MESH_MAX_DEFECTS, SCR_TAPS, SCR_GRID, SCR_BINS (the albedo table's bins).

#include "brdf.glsl"
#include "mesh_defects.glsl"

centroid in vec3 v_pos;
centroid in vec3 v_normal;
flat in vec3 v_fnormal;
centroid in vec3 v_phi[SCR_GRID * SCR_GRID];  // the cells' vector irradiance (mesh_screen_vert.glsl)

uniform vec3 u_cam_pos;
uniform vec4 u_mat;          // n, k, m, s
uniform vec2 u_albedo;       // albedo, defect albedo
uniform vec3 u_scr_pos;      // the screen's centre [mm, part frame]
uniform vec3 u_scr_x;        // its axes: image right, image up, the emitting side
uniform vec3 u_scr_y;
uniform vec3 u_scr_z;
uniform vec2 u_scr_size;     // w, h [mm]
uniform vec2 u_scr_tpm;      // the stack's base texels per mm along x and y
uniform vec2 u_scr_tex;      // the stack's base size in texels (padding included)
uniform float u_scr_layers;  // layers in the stack
uniform float u_scr_sigma0;  // blur of layer 0 [texels]; each next layer sqrt(2) x more
uniform sampler3D u_scr_stack;
uniform float u_scr_gain;    // radiance of a white pixel x exposure
uniform float u_scr_table[SCR_BINS];
uniform vec3 u_scr_means[SCR_GRID * SCR_GRID];

layout(location = 0) out vec4 frag;

#include "mesh_screen_share.glsl"

const float SHARE_KAPPA = 1e-3;  // the centroid look-up's weight beside the taps'

const float TAP_GAP = 1.5;
const float JACOBIAN_STEP = 0.5;

// Screen-plane coordinates [mm] of the ray p + t d and t; false unless it meets the emitting side.
bool ray_screen_t(vec3 p, vec3 d, out vec2 xy, out float t)
{
    float den = dot(d, u_scr_z);
    float num = dot(u_scr_pos - p, u_scr_z);
    xy = vec2(0.0);
    t = 0.0;
    if (!(den < -1e-12 && num < 0.0)) return false;
    t = num / den;
    vec3 x = p + t * d - u_scr_pos;
    xy = vec2(dot(x, u_scr_x), dot(x, u_scr_y));
    return true;
}

bool ray_screen(vec3 p, vec3 d, out vec2 xy)
{
    float t;
    return ray_screen_t(p, d, xy, t);
}

vec3 mirror_dir(vec3 n, vec3 v) { return 2.0 * dot(n, v) * n - v; }

// Duff et al.'s tangents, as sim.screen_reflection.tangent_frame.
void tangent_frame(vec3 n, out vec3 t1, out vec3 t2)
{
    float sg = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sg + n.z);
    float b = n.x * n.y * a;
    t1 = vec3(1.0 + sg * n.x * n.x * a, sg * b, -sg * n.x);
    t2 = vec3(b, sg + n.y * n.y * a, -n.y);
}

float albedo_table(float mu)
{
    float x = clamp(mu * float(SCR_BINS) - 0.5, 0.0, float(SCR_BINS - 1));
    int i0 = min(int(floor(x)), SCR_BINS - 2);
    float f = x - float(i0);
    return mix(u_scr_table[i0], u_scr_table[i0 + 1], f);
}

// The fractional layer whose blur has variance var [texels^2] (variance-matched blend).
float layer_for(float var)
{
    float r = max(var / (u_scr_sigma0 * u_scr_sigma0), 1.0);
    float k = floor(log(r) / log(2.0) + 1e-6);
    float f = clamp((r / exp2(k) - 1.0), 0.0, 1.0);
    return clamp(k + f, 0.0, u_scr_layers - 1.0);
}

// rgb: the image's blur, a: the screen's coverage under the same blur
vec4 stack_at(vec2 tuv, float layer)
{
    return texture(u_scr_stack, vec3(tuv, (layer + 0.5) / u_scr_layers));
}

vec2 stack_uv(vec2 xy)
{
    vec2 uv = vec2(xy.x / u_scr_size.x + 0.5, 0.5 - xy.y / u_scr_size.y);
    return (uv + 0.5) / 2.0;  // the image fills the middle half of the stack
}

// The screen's radiance (white = 1) under the specular lobe and the taps' own coverage (alpha)
// (sim.screen_prefilter.traced_lookup): j1, j2 are the mirror hit's derivatives [mm] along the
// slopes of t1, t2.
vec4 traced(vec3 p, vec3 N, vec3 V, vec3 t1, vec3 t2, vec2 xy0, float dist0, vec2 j1, vec2 j2)
{
    vec2 sc = vec2(u_scr_tpm.x, -u_scr_tpm.y);  // mm -> texels (v runs down)
    vec2 c1 = j1 * sc, c2 = j2 * sc;
    float a = dot(c1, c1), b = dot(c1, c2), c = dot(c2, c2);
    float tr = 0.5 * (a + c), df = 0.5 * (a - c);
    float r = sqrt(df * df + b * b);
    float h = 0.5 * u_mat.z * u_mat.z;
    float l1s = tr + r;
    float l1 = h * l1s, l2 = h * max(tr - r, 0.0);
    float ang = 0.5 * atan(2.0 * b, a - c);
    vec2 s1 = vec2(cos(ang), sin(ang));  // the major axis, in slope space
    float s0 = u_scr_sigma0 * u_scr_sigma0;
    float s2 = sqrt(max(l2, s0));
    float spread = sqrt(max(l1 - s2 * s2, 0.0));
    int count = spread <= 0.1 * s2 ? 1 : int(clamp(1.0 + ceil(4.0 * spread / (TAP_GAP * s2)),
                                                   1.0, float(SCR_TAPS)));
    float spacing = count > 1 ? 4.0 * spread / float(count - 1) : 0.0;
    float st = max(s2, spacing / TAP_GAP);
    float sp = sqrt(max(l1 - st * st, 0.0));
    if (count == 1 || sp < 1e-6) return stack_at(stack_uv(xy0), layer_for(st * st));
    float g1 = sqrt(max(l1s, 1e-30));  // texels per unit slope along s1
    float wsum = 0.0, var = 0.0;
    for (int i = 0; i < count; ++i) {
        float t = (float(i) - 0.5 * float(count - 1)) * spacing;
        float w = exp(-0.5 * (t / sp) * (t / sp));
        wsum += w;
        var += w * t * t;
    }
    float scale = sp / sqrt(max(var / wsum, 1e-30));
    vec4 acc = vec4(0.0);
    for (int i = 0; i < count; ++i) {
        float t = (float(i) - 0.5 * float(count - 1)) * spacing;
        float w = exp(-0.5 * (t / sp) * (t / sp));
        vec2 slope = (t * scale / g1) * s1;
        vec3 hn = normalize(N + slope.x * t1 + slope.y * t2);
        vec2 xy;
        float dj;
        if (ray_screen_t(p, mirror_dir(hn, V), xy, dj)) {
            float blur = st * dj / max(dist0, 1e-9);
            acc += w * stack_at(stack_uv(xy), layer_for(blur * blur));
        }
    }
    return acc / wsum;
}

// The stack where the lobe's centroid on the screen mirrors the view (kept on the screen),
// blurred as the lobe at normal incidence (sim.screen_prefilter._centroid_lookup).
vec4 centroid_lookup(vec3 p, vec3 N, vec3 V, vec3 t1, vec3 t2, vec2 slope)
{
    vec3 h = normalize(N + slope.x * t1 + slope.y * t2);
    vec2 xy;
    float dist;
    if (!ray_screen_t(p, mirror_dir(h, V), xy, dist)) {
        xy = vec2(0.0);
        dist = length(p - u_scr_pos);
    }
    xy = clamp(xy, -0.5 * u_scr_size, 0.5 * u_scr_size);
    float blur = 1.4142135623730951 * u_mat.z * dist * 0.5 * (u_scr_tpm.x + u_scr_tpm.y);
    return stack_at(stack_uv(xy), layer_for(blur * blur));
}

// Irradiance from the screen (white = 1): sum over cells of max(0, N . the cell's vector
// irradiance, interpolated from the vertices) x the cell's mean.
vec3 diffuse_irradiance(vec3 n)
{
    vec3 e = vec3(0.0);
    for (int c = 0; c < SCR_GRID * SCR_GRID; ++c) e += max(dot(n, v_phi[c]), 0.0) * u_scr_means[c];
    return e;
}

void main()
{
    vec3 p = v_pos;
    vec3 ng = normalize(v_fnormal);
    vec3 ns = normalize(v_normal);
    vec3 V = normalize(u_cam_pos - p);
    vec3 rad = vec3(0.0);
    if (dot(ng, V) > 0.0) {
        bool colour;
        vec3 N = perturbed_normal(p, ng, ns, colour);
        float albedo = colour ? u_albedo.y : u_albedo.x;
        float nv = dot(N, V);
        if (nv > 0.0) {
            vec2 xy0;
            float dist0;
            bool hit0 = ray_screen_t(p, mirror_dir(N, V), xy0, dist0);
            bool front = hit0;
            vec3 t1, t2;
            tangent_frame(N, t1, t2);
            float eps = JACOBIAN_STEP * u_mat.z;
            vec2 xa, xb, ya, yb;
            front = front && ray_screen(p, mirror_dir(normalize(N + eps * t1), V), xa);
            front = front && ray_screen(p, mirror_dir(normalize(N - eps * t1), V), xb);
            front = front && ray_screen(p, mirror_dir(normalize(N + eps * t2), V), ya);
            front = front && ray_screen(p, mirror_dir(normalize(N - eps * t2), V), yb);
            vec3 spec = vec3(0.0);
            vec2 lobe_mid;  // the lobe's centroid on the screen, in slope
            float share = lobe_share(p, N, V, t1, t2, u_mat.z, hit0, xy0, lobe_mid);
            if (share > 0.0) {
                vec4 taps = vec4(0.0);
                if (front) {
                    vec2 j1 = (xa - xb) / (2.0 * eps);
                    vec2 j2 = (ya - yb) / (2.0 * eps);
                    taps = traced(p, N, V, t1, t2, xy0, dist0, j1, j2);
                }
                vec4 sum = taps + SHARE_KAPPA * centroid_lookup(p, N, V, t1, t2, lobe_mid);
                spec = albedo_table(clamp(nv, 0.0, 1.0)) * share * sum.rgb / max(sum.a, 1e-12);
            }
            vec3 diff = (1.0 - u_mat.w) * albedo / PI * diffuse_irradiance(N);
            rad = u_scr_gain * (spec + diff);
        }
    }
    frag = vec4(clamp(rad, vec3(0.0), vec3(1e30)), 1.0);
}
