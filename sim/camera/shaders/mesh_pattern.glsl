// The projector's image as the light it casts: texel (i, j) covers projector pixels
// [i, i + 1) x [j, j + 1) (row 0 at the top, OpenCV). Point look-ups, and exact box means over a
// footprint: boxes up to MESH_DIRECT x MESH_DIRECT texels are summed texel by texel; larger ones
// use a summed-area table of (image - mean), which keeps the table's values small so its
// four-corner difference does not cancel in float32. Outside the image there is no light (the
// box mean divides by the whole box, so a footprint half outside gets half the light).

const int MESH_DIRECT = 8;

uniform sampler2D u_image;      // RGBA32F (W, H)
uniform sampler2D u_image_sat;  // RGBA32F (W + 1, H + 1): sums of (image - mean) above-left
uniform vec3 u_image_mean;
uniform ivec2 u_image_size;

vec3 image_texel(ivec2 ij)
{
    return texelFetch(u_image, ij, 0).rgb;
}

vec3 image_point(vec2 uv)
{
    if (uv.x < 0.0 || uv.y < 0.0 || uv.x >= float(u_image_size.x) || uv.y >= float(u_image_size.y))
        return vec3(0.0);
    return image_texel(ivec2(floor(uv)));
}

vec3 sat_at(vec2 c)
{
    ivec2 i0 = min(ivec2(floor(c)), u_image_size - 1);
    vec2 f = c - vec2(i0);
    vec3 s00 = texelFetch(u_image_sat, i0, 0).rgb;
    vec3 s10 = texelFetch(u_image_sat, i0 + ivec2(1, 0), 0).rgb;
    vec3 s01 = texelFetch(u_image_sat, i0 + ivec2(0, 1), 0).rgb;
    vec3 s11 = texelFetch(u_image_sat, i0 + ivec2(1, 1), 0).rgb;
    return mix(mix(s00, s10, f.x), mix(s01, s11, f.x), f.y);
}

vec3 image_box(vec2 uv, vec2 hw)
{
    if (hw.x < 1e-6 || hw.y < 1e-6) return image_point(uv);
    vec2 lim = vec2(u_image_size);
    vec2 a = clamp(uv - hw, vec2(0.0), lim);
    vec2 b = clamp(uv + hw, vec2(0.0), lim);
    float area = 4.0 * hw.x * hw.y;
    vec2 ext = b - a;
    if (ext.x <= 0.0 || ext.y <= 0.0) return vec3(0.0);
    ivec2 ia = ivec2(floor(a));
    ivec2 ib = min(ivec2(ceil(b)) - 1, u_image_size - 1);
    if (ib.x - ia.x < MESH_DIRECT && ib.y - ia.y < MESH_DIRECT) {
        vec3 acc = vec3(0.0);
        for (int j = ia.y; j <= ib.y; ++j) {
            float wy = min(b.y, float(j + 1)) - max(a.y, float(j));
            for (int i = ia.x; i <= ib.x; ++i) {
                float wx = min(b.x, float(i + 1)) - max(a.x, float(i));
                acc += max(wx, 0.0) * max(wy, 0.0) * image_texel(ivec2(i, j));
            }
        }
        return acc / area;
    }
    vec3 s = sat_at(b) - sat_at(vec2(a.x, b.y)) - sat_at(vec2(b.x, a.y)) + sat_at(a);
    return max(s + u_image_mean * ext.x * ext.y, vec3(0.0)) / area;
}
