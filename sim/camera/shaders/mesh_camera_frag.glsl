#version 330 core
// The cell camera twin: Cook-Torrance radiance of a mesh part lit by a projector, per fragment.
// One fragment is one sub-sample (the renderer draws at supersample x the sensor resolution and
// box-averages). Steps: shading normal perturbed by the defects (mesh_defects.glsl); the
// projector pixel hit by the light through this point, and the footprint of the sub-sample on
// the surface's tangent plane mapped into the projector image (box mean, mesh_pattern.glsl);
// shadowing by the projector's distance map; the BRDF of brdf.glsl (shared with the plate
// engine). Output: linear radiance x exposure (sensor units), float32, never NaN or Inf.
// Defines: MESH_MAX_DEFECTS, MESH_PREFILTER (box footprint), MESH_FACEID (write face id + 1
// instead of radiance), G_SMITH (brdf.glsl's Smith G).

#include "brdf.glsl"
#include "mesh_defects.glsl"
#include "mesh_pattern.glsl"

in vec3 v_pos;
in vec3 v_normal;
flat in vec3 v_fnormal;

uniform vec3 u_cam_pos;      // camera centre [mm]
uniform mat3 u_cam_rot;      // camera axes (OpenCV) in the part frame, as columns
uniform mat3 u_cam_rot_t;    // its transpose (part frame to camera axes), set once per draw
uniform vec4 u_cam_k;        // focal [px], cx, cy, half a sub-sample [px]
uniform vec3 u_proj_pos;
uniform mat3 u_proj_rot_t;   // part frame to projector axes (the transposed pose rotation)
uniform vec3 u_proj_k;       // focal [px], cx, cy (at the image's resolution)
uniform sampler2D u_shadow;  // R32F distance map of the projector
uniform vec3 u_shadow_k;     // focal, cx, cy of the distance map
uniform ivec2 u_shadow_size;
uniform float u_gain;        // irradiance x brightness x exposure x reference^2
uniform vec4 u_mat;          // n, k, m, s
uniform vec2 u_albedo;       // albedo, defect albedo

layout(location = 0) out vec4 frag;

// Projector pixel coordinates of a point (z <= 0: behind the projector).
vec3 to_projector(vec3 p)
{
    vec3 q = u_proj_rot_t * (p - u_proj_pos);
    return vec3(u_proj_k.x * q.xy / max(q.z, 1e-9) + u_proj_k.yz, q.z);
}

// Where the camera ray through image point ij meets the plane (p0, n); false if it does not.
bool plane_hit(vec2 ij, vec3 p0, vec3 n, out vec3 hit)
{
    vec3 d = u_cam_rot * vec3((ij - u_cam_k.yz) / u_cam_k.x, 1.0);
    float dn = dot(d, n);
    hit = p0;
    if (abs(dn) < 1e-9) return false;
    float t = dot(p0 - u_cam_pos, n) / dn;
    if (t <= 0.0) return false;
    hit = u_cam_pos + t * d;
    return true;
}

bool lit_by_projector(vec3 p, vec3 ng, vec3 to_l, float dist)
{
    vec3 q = u_proj_rot_t * (p - u_proj_pos);
    if (q.z <= 0.0) return false;
    vec2 s = u_shadow_k.x * q.xy / q.z + u_shadow_k.yz;
    if (s.x < 0.0 || s.y < 0.0 || s.x >= float(u_shadow_size.x) || s.y >= float(u_shadow_size.y))
        return false;
    float stored = texelFetch(u_shadow, ivec2(floor(s)), 0).r;
    // slope-scaled bias: a texel of the map spans dist / f mm, more along a tilted surface
    float texel_mm = dist / u_shadow_k.x;
    float c = max(dot(ng, to_l), 0.05);
    float bias = texel_mm * (1.5 + 2.0 * sqrt(max(1.0 - c * c, 0.0)) / c) + 1e-3;
    return dist <= stored + bias;
}

void main()
{
#ifdef MESH_FACEID
    frag = vec4(float(gl_PrimitiveID + 1), 0.0, 0.0, 1.0);
    return;
#else
    vec3 p = v_pos;
    vec3 ng = normalize(v_fnormal);
    vec3 ns = normalize(v_normal);
    vec3 V = normalize(u_cam_pos - p);
    vec3 to_p = u_proj_pos - p;
    float dist = length(to_p);
    vec3 L = to_p / max(dist, 1e-9);
    vec3 rad = vec3(0.0);
    if (dot(ng, V) > 0.0 && dot(ng, L) > 0.0 && lit_by_projector(p, ng, L, dist)) {
        bool colour;
        vec3 N = perturbed_normal(p, ng, ns, colour);
        float albedo = colour ? u_albedo.y : u_albedo.x;
        vec3 uvz = to_projector(p);
        vec3 light;
#ifdef MESH_PREFILTER
        // the sub-sample's footprint: its four edge midpoints on the tangent plane, in the
        // projector image; the box is the axis-aligned hull of that parallelogram
        vec3 q = u_cam_rot_t * (p - u_cam_pos);
        vec2 ij = u_cam_k.x * q.xy / q.z + u_cam_k.yz;
        float h = u_cam_k.w;
        vec3 a0, a1, b0, b1;
        bool ok = plane_hit(ij - vec2(h, 0.0), p, ng, a0) && plane_hit(ij + vec2(h, 0.0), p, ng, a1)
            && plane_hit(ij - vec2(0.0, h), p, ng, b0) && plane_hit(ij + vec2(0.0, h), p, ng, b1);
        if (ok) {
            vec2 dx = to_projector(a1).xy - to_projector(a0).xy;
            vec2 dy = to_projector(b1).xy - to_projector(b0).xy;
            vec2 hw = 0.5 * (abs(dx) + abs(dy));
            light = image_box(uvz.xy, hw);
        } else {
            light = image_point(uvz.xy);
        }
#else
        light = image_point(uvz.xy);
#endif
        float f_cos = brdf_cos(N, L, V, u_mat.x, u_mat.y, u_mat.z, u_mat.w, albedo);
        rad = u_gain / max(dist * dist, 1e-9) * f_cos * light;
    }
    frag = vec4(clamp(rad, vec3(0.0), vec3(1e30)), 1.0);
#endif
}
