// The piecewise-constant pattern on the plate's plane (projector) or on the screen: region
// (col, row) covers x in [-W/2 + col*rog, ...+rog), y in [+H/2 - (row+1)*rog, +H/2 - row*rog),
// row 0 at the top (+y). Values are linear RGB per region (texture layer `layer`); a summed-area
// table of the same layer gives exact box integrals. Only texelFetch: no filtering, no
// anisotropy surprises (llvmpipe ignores nearest-neighbour magnification when anisotropy > 1).

layout(binding = 1) uniform sampler2DArray u_pattern;  // RGBA32F, (cols, rows) per layer
layout(binding = 2) uniform sampler2DArray u_sat;     // RGBA32F, (cols + 1, rows + 1): sums above-left

struct Pattern {
    int layer;
    int cols;
    int rows;
    float rog;
    float half_w;   // half the pattern's extent [mm] (the plate's half side)
    vec3 mean;      // the layer's mean value (the summed-area table holds value - mean)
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

// Mean of the pattern over the box centre +- half [mm], clipped to the pattern (the edge regions
// extend beyond it, as sim.camera.plate.PlatePattern; a box wholly outside keeps a sliver at
// the edge). Two programs, chosen per scene (gl_engine._variant), never a runtime branch:
// llvmpipe executes both sides of a branch for every SIMD block, and the table's 16 fetches
// would then cost every pixel.
// - default: the scene's boxes are at most one region wide on both axes, so a box overlaps at
//   most 2 x 2 regions, summed from their overlaps directly (exact, no cancellation);
// - BOX_SAT: the summed-area table (bilinear between corners: the exact integral), which holds
//   sums of (value - layer mean) so the four-corner difference loses little in float32.
// The defect strata's boxes are at most the defect pitch wide: with STRATA_DIRECT (pitch well
// under a region) they use the overlaps even where the pixel's sub-samples need the table.
// The box's corners in region coordinates, clipped: a top-left, b bottom-right.
void box_corners(vec2 centre, vec2 half_mm, Pattern pt, out vec2 a, out vec2 b)
{
    vec2 lim = vec2(float(pt.cols), float(pt.rows));
    a = region_coords(centre - vec2(half_mm.x, -half_mm.y), pt);  // top-left
    b = region_coords(centre + vec2(half_mm.x, -half_mm.y), pt);  // bottom-right
    a = clamp(a, vec2(0.0), lim - 1e-3);
    b = max(clamp(b, vec2(0.0), lim), a + 1e-3);
}

// A box at most one region wide on both axes, summed from its (at most 2 x 2) overlaps.
vec3 pattern_box_overlaps(vec2 centre, vec2 half_mm, Pattern pt)
{
    vec2 a, b;
    box_corners(centre, half_mm, pt, a, b);
    vec2 ext = b - a;
    ivec2 i0 = ivec2(floor(a));
    vec2 split = min(vec2(i0) + 1.0, b);
    vec2 w0 = split - a;
    vec2 w1 = max(b - split, vec2(0.0));
    vec3 acc = w0.x * w0.y * region_value(i0, pt)
             + w1.x * w0.y * region_value(i0 + ivec2(1, 0), pt)
             + w0.x * w1.y * region_value(i0 + ivec2(0, 1), pt)
             + w1.x * w1.y * region_value(i0 + ivec2(1, 1), pt);
    return acc / (ext.x * ext.y);
}

#ifdef BOX_SAT
// Any box, from the summed-area table (4 corners x 4 fetches).
vec3 pattern_box_sat(vec2 centre, vec2 half_mm, Pattern pt)
{
    vec2 a, b;
    box_corners(centre, half_mm, pt, a, b);
    vec2 ext = b - a;
    vec3 s = sat_at(b, pt) - sat_at(vec2(a.x, b.y), pt) - sat_at(vec2(b.x, a.y), pt) + sat_at(a, pt);
    return max(pt.mean + s / (ext.x * ext.y), vec3(0.0));
}
#endif

vec3 pattern_box(vec2 centre, vec2 half_mm, Pattern pt)
{
#ifdef BOX_SAT
    return pattern_box_sat(centre, half_mm, pt);
#else
    return pattern_box_overlaps(centre, half_mm, pt);
#endif
}
