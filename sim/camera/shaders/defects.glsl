// The defect height field h(x, y) <= 0 and its gradient, analytic (camera_common.md; the
// reference is sim.camera.plate). Only the nearest defect is looked up: on the regular grid by
// index arithmetic, for explicit positions by one pass over them.

const int KIND_NONE = 0;
const int KIND_CRATER = 1;
const int KIND_CRACK = 2;
const int KIND_COLOUR = 3;

struct Defect {
    int kind;
    float size;      // crater diameter, crack length, colour side [mm]
    float depth;     // crater and crack depth [mm]
    float width;     // crack width [mm]
    float taper;     // crack end taper length [mm]
    int grid;        // grid x grid defects over the plate; 0 when positions are explicit
    int npos;        // explicit centres in u_positions row `pos_row`
    int pos_row;
};

layout(binding = 3) uniform sampler2D u_positions;  // RG32F: explicit defect centres [mm], one row per tile

vec2 nearest_centre(vec2 p, Defect df, float plate)
{
    if (df.npos > 0) {
        vec2 best = vec2(1e9);
        float bd = 1e30;
        for (int i = 0; i < df.npos; ++i) {
            vec2 c = texelFetch(u_positions, ivec2(i, df.pos_row), 0).xy;
            vec2 e = p - c;
            float d2 = dot(e, e);
            if (d2 < bd) { bd = d2; best = c; }
        }
        return best;
    }
    float pitch = plate / float(df.grid);
    vec2 idx = clamp(floor((p + 0.5 * plate) / pitch), 0.0, float(df.grid - 1));
    return (idx + 0.5) * pitch - 0.5 * plate;
}

// Height [mm] and gradient (dh/dx, dh/dy) at p; also whether p lies on a colour patch.
vec3 height_grad(vec2 p, Defect df, float plate, out bool on_colour)
{
    on_colour = false;
    if (df.kind == KIND_NONE) return vec3(0.0);
    vec2 e = p - nearest_centre(p, df, plate);
    if (df.kind == KIND_COLOUR) {
        on_colour = max(abs(e.x), abs(e.y)) < 0.5 * df.size;
        return vec3(0.0);
    }
    if (df.kind == KIND_CRATER) {
        float R = 0.5 * df.size;
        float r = length(e);
        if (r >= R) return vec3(0.0);
        float w = PI * r / R;
        float h = -df.depth * 0.5 * (1.0 + cos(w));
        float dhdr = df.depth * 0.5 * PI / R * sin(w);
        vec2 g = r > 0.0 ? dhdr * e / r : vec2(0.0);
        return vec3(h, g);
    }
    // crack: a groove along y; u across (x), v along (y)
    float hw = 0.5 * df.width;
    float hl = 0.5 * df.size;
    float u = e.x, v = abs(e.y);
    if (abs(u) >= hw || v >= hl) return vec3(0.0);
    float wu = PI * u / hw;
    float across = -df.depth * 0.5 * (1.0 + cos(wu));
    float dacross = df.depth * 0.5 * PI / hw * sin(wu);
    float start = hl - df.taper;
    float win = 1.0, dwin = 0.0;
    if (v > start && df.taper > 0.0) {
        float wv = PI * (v - start) / df.taper;
        win = 0.5 * (1.0 + cos(wv));
        dwin = -0.5 * PI / df.taper * sin(wv) * sign(e.y);
    }
    return vec3(across * win, dacross * win, across * dwin);
}

vec3 normal_from_grad(vec2 g)
{
    return normalize(vec3(-g.x, -g.y, 1.0));
}

// How far to march from o along d: until the ray has dropped (or risen) `vertical` mm, or gone
// a full defect extent sideways, beyond which the surface is flat (as sim.camera.plate does).
float run_length(vec3 d, float vertical, Defect df)
{
    float horiz = length(d.xy);
    float side = horiz > 0.0 ? 2.0 * df.size / horiz : 1e30;
    float down = abs(d.z) > 0.0 ? vertical / abs(d.z) : 1e30;
    return min(side, down);
}

// An upper bound of |grad h| (1.02 x the profile's steepest slope): how fast the gap between a
// ray and the surface can close, which lets the march take the largest steps that cannot jump
// over the surface.
float max_slope(Defect df)
{
    if (df.kind == KIND_CRATER) return 1.02 * df.depth * PI / df.size;
    float across = df.depth * PI / df.width;
    float along = df.taper > 0.0 ? df.depth * PI / (2.0 * df.taper) : 0.0;
    return 1.02 * sqrt(across * across + along * along);
}

// First hit of the ray o + t d (o on z = 0 inside a defect, d.z < 0) with the height field:
// steps of (gap / closing speed), the largest that cannot cross the surface (a height field of
// bounded slope), so the first crossing is found as a uniform march + bisection would find it
// (sim.camera.plate.march_view_rays), in a handful of steps instead of hundreds; the hit is on
// the surface to 1e-6 mm. (No fixed-count refinement loop: llvmpipe runs such loops for every
// pixel of a SIMD block, inside a defect or not, where a loop with an exit costs one pass.)
vec3 march_height(vec3 o, vec3 d, Defect df, float plate)
{
    bool dummy;
    float tmax = run_length(d, df.depth, df);
    float speed = -d.z + max_slope(df) * length(d.xy);
    float t = 0.0;
    for (int i = 0; i < MARCH_STEPS; ++i) {
        vec3 q = o + t * d;
        float gap = q.z - height_grad(q.xy, df, plate, dummy).x;
        if (gap <= 1e-6) break;
        t = min(t + gap / speed, tmax);
        if (t >= tmax) break;
    }
    return o + t * d;
}

// Whether the relief blocks the collimated light (direction l) from surface point x (x.z < 0):
// some point of the light ray, until it is back at z = 0, lies below the surface (the
// reference, sim.camera.plate.shadowed, checks uniform steps). A light steeper than the
// steepest slope can never be blocked. Otherwise the ray advances by the gap over the fastest
// rate the surface can rise towards it (steps that cannot skip a blocking wall); blocked when
// the gap goes below -1e-5 mm. The reference starts 1e-7 mm off the surface and allows 1e-6 mm;
// in float32 a point 6 mm off centre carries ~5e-7 mm of rounding (times the slope in h), so
// here the point is put back on the surface, the start is 1e-5 mm along l and the tolerance
// 1e-5 mm (0.01 um: geometrically the same test).
bool shadowed(vec3 x, vec3 l, Defect df, float plate)
{
    if (x.z >= -1e-9) return false;
    float slope = max_slope(df);
    float rise = slope * length(l.xy) - l.z;  // fastest the gap can close per unit length
    if (rise <= 0.0) return false;
    bool dummy;
    x.z = height_grad(x.xy, df, plate, dummy).x;
    float tmax = run_length(l, -x.z, df);
    float step_min = 0.25 * MARCH_STEP_MM;
    float t = 1e-5;
    for (int i = 0; i < MARCH_STEPS && t < tmax; ++i) {
        vec3 q = x + t * l;
        float gap = q.z - height_grad(q.xy, df, plate, dummy).x;
        if (gap < -1e-5) return true;
        t += max(gap / rise, step_min);
    }
    return false;
}
