// The piecewise-constant pattern on the plate's plane (projector) or on the screen: region
// (col, row) covers x in [-W/2 + col*rog, ...+rog), y in [+H/2 - (row+1)*rog, +H/2 - row*rog),
// row 0 at the top (+y). Values are linear RGB per region (texture layer `layer`); a summed-area
// table of the same layer gives exact box integrals. Only texelFetch: no filtering, no
// anisotropy surprises (llvmpipe ignores nearest-neighbour magnification when anisotropy > 1).

layout(binding = 1) uniform sampler2DArray u_pattern;  // RGBA32F, (cols, rows) per layer
layout(binding = 2) uniform sampler2DArray u_sat;     // RGBA32F, (cols + 1, rows + 1): sum of regions above-left

struct Pattern {
    int layer;
    int cols;
    int rows;
    float rog;
    float half_w;   // half the pattern's extent [mm] (the plate's half side)
};

// Plate/screen coordinates [mm] to continuous region coordinates (col, row).
vec2 region_coords(vec2 p, Pattern pt)
{
    return vec2((p.x + pt.half_w) / pt.rog, (pt.half_w - p.y) / pt.rog);
}

vec3 region_value(ivec2 cr, Pattern pt)
{
    cr = clamp(cr, ivec2(0), ivec2(pt.cols - 1, pt.rows - 1));
    return texelFetch(u_pattern, ivec3(cr, pt.layer), 0).rgb;
}

vec3 pattern_point(vec2 p, Pattern pt)
{
    return region_value(ivec2(floor(region_coords(p, pt))), pt);
}

// The summed-area table at continuous (col, row): bilinear between its integer corners, which is
// exactly the integral of the piecewise-constant pattern from the corner (0, 0).
vec3 sat_at(vec2 c, Pattern pt)
{
    c = clamp(c, vec2(0.0), vec2(float(pt.cols), float(pt.rows)));
    ivec2 i0 = min(ivec2(floor(c)), ivec2(pt.cols - 1, pt.rows - 1));
    vec2 f = c - vec2(i0);
    vec3 s00 = texelFetch(u_sat, ivec3(i0, pt.layer), 0).rgb;
    vec3 s10 = texelFetch(u_sat, ivec3(i0 + ivec2(1, 0), pt.layer), 0).rgb;
    vec3 s01 = texelFetch(u_sat, ivec3(i0 + ivec2(0, 1), pt.layer), 0).rgb;
    vec3 s11 = texelFetch(u_sat, ivec3(i0 + ivec2(1, 1), pt.layer), 0).rgb;
    return mix(mix(s00, s10, f.x), mix(s01, s11, f.x), f.y);
}

// Mean of the pattern over the box centre +- half [mm], clipped to the pattern. Small boxes
// (at most 3 x 3 regions) are summed region by region: the summed-area table's four-corner
// difference cancels catastrophically in float32 there (the table reaches rows x cols).
vec3 pattern_box(vec2 centre, vec2 half_mm, Pattern pt)
{
    vec2 lim = vec2(float(pt.cols), float(pt.rows));
    vec2 a = region_coords(centre - vec2(half_mm.x, -half_mm.y), pt);  // top-left
    vec2 b = region_coords(centre + vec2(half_mm.x, -half_mm.y), pt);  // bottom-right
    a = clamp(a, vec2(0.0), lim);
    b = clamp(b, vec2(0.0), lim);
    vec2 ext = b - a;
    if (ext.x <= 1e-6 || ext.y <= 1e-6) return pattern_point(centre, pt);
    ivec2 ia = ivec2(floor(a));
    ivec2 ib = min(ivec2(ceil(b)) - 1, ivec2(pt.cols - 1, pt.rows - 1));
    if (ib.x - ia.x < 3 && ib.y - ia.y < 3) {
        vec3 acc = vec3(0.0);
        for (int j = ia.y; j <= ib.y; ++j) {
            float wy = min(b.y, float(j + 1)) - max(a.y, float(j));
            for (int i = ia.x; i <= ib.x; ++i) {
                float wx = min(b.x, float(i + 1)) - max(a.x, float(i));
                acc += max(wx, 0.0) * max(wy, 0.0) * region_value(ivec2(i, j), pt);
            }
        }
        return acc / (ext.x * ext.y);
    }
    vec3 s = sat_at(b, pt) - sat_at(vec2(a.x, b.y), pt) - sat_at(vec2(b.x, a.y), pt) + sat_at(a, pt);
    return max(s, vec3(0.0)) / (ext.x * ext.y);
}
