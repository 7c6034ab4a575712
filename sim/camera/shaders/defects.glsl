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

// Uniform steps of about MARCH_STEP_MM over a run (small against the crack's 0.1 mm width),
// at least 8 and at most MARCH_STEPS, as sim.camera.plate's march.
int march_steps(float run)
{
    return clamp(int(ceil(run / MARCH_STEP_MM)), 8, MARCH_STEPS);
}

// First hit of the ray o + t d (o on z = 0, d.z < 0) with the height field, by a uniform march
// over the run length and a bisection of the bracketing step. Returns the hit point.
vec3 march_height(vec3 o, vec3 d, Defect df, float plate)
{
    bool dummy;
    float tmax = run_length(d, df.depth, df);
    float t0 = 0.0;
    float t1 = tmax;
    int steps = march_steps(tmax);
    for (int i = 1; i <= steps; ++i) {
        float t = tmax * float(i) / float(steps);
        vec3 q = o + t * d;
        if (q.z <= height_grad(q.xy, df, plate, dummy).x) { t1 = t; break; }
        t0 = t;
    }
    for (int i = 0; i < 16; ++i) {
        float t = 0.5 * (t0 + t1);
        vec3 q = o + t * d;
        if (q.z <= height_grad(q.xy, df, plate, dummy).x) t1 = t; else t0 = t;
    }
    return o + t1 * d;
}

// Whether the relief blocks the collimated light (direction l) from surface point x (x.z < 0):
// any march step along l, until back at z = 0, below the surface. The reference starts 1e-7 mm
// off the surface and allows 1e-6 mm; in float32 a point 6 mm off centre carries ~5e-7 mm of
// rounding (times the slope in h), so here the point is put back on the surface, the start is
// 1e-5 mm along l and the tolerance 1e-5 mm (0.01 um: geometrically the same test).
bool shadowed(vec3 x, vec3 l, Defect df, float plate)
{
    if (x.z >= -1e-9) return false;
    bool dummy;
    x.z = height_grad(x.xy, df, plate, dummy).x;
    float tmax = run_length(l, -x.z, df);
    vec3 o = x + 1e-5 * l;
    int steps = march_steps(tmax);
    for (int i = 1; i <= steps; ++i) {
        vec3 q = o + (tmax * float(i) / float(steps)) * l;
        if (q.z - height_grad(q.xy, df, plate, dummy).x < -1e-5) return true;
    }
    return false;
}
