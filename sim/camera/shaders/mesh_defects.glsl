// Defects on a mesh as analytic normal perturbations (a port of sim.camera.mesh_reference,
// whose profiles are sim.camera.plate.height_and_gradient's). Each defect has a centre c on the
// surface and a tangent frame (t1 along a crack, t2 across, n the face normal); a point p is
// inside it when it lies on the same surface (normal and plane within tolerance) and inside the
// profile. Heights of overlapping defects add (a sum of height fields is a height field).

const float MESH_DEPTH = 0.05;          // crater and crack depth [mm]
const float MESH_CRACK_HW = 0.05;       // half the crack's width [mm]
const float MESH_CRACK_TAPER = 0.05;    // cosine taper over the crack's last 0.05 mm
const float MESH_SAME_COS = 0.9;        // sim.camera.mesh_scene.SAME_SURFACE_COS
const float MESH_SAME_MM = 0.05;        // sim.camera.mesh_scene.SAME_SURFACE_MM

uniform int u_ndefects;
uniform vec4 u_defects[4 * MESH_MAX_DEFECTS];  // [c, kind], [t1, size], [t2, 0], [n, 0]

float sinc_pi(float x)
{
    float a = 3.14159265358979 * x;
    return abs(a) < 1e-4 ? 1.0 - a * a / 6.0 : sin(a) / a;
}

// Gradient of the summed height fields at p along (t2, t1) of each defect, applied to the
// shading normal ns; colour is set when p lies on a colour patch.
vec3 perturbed_normal(vec3 p, vec3 ng, vec3 ns, out bool colour)
{
    colour = false;
    vec3 g = vec3(0.0);   // height gradient in the part frame (tangential)
    for (int i = 0; i < u_ndefects; ++i) {
        vec4 c = u_defects[4 * i];
        vec4 t1 = u_defects[4 * i + 1];
        vec3 t2 = u_defects[4 * i + 2].xyz;
        vec3 n = u_defects[4 * i + 3].xyz;
        vec3 e = p - c.xyz;
        if (dot(ng, n) < MESH_SAME_COS || abs(dot(e, n)) > MESH_SAME_MM) continue;
        float along = dot(e, t1.xyz);
        float across = dot(e, t2);
        float size = t1.w;
        int kind = int(c.w + 0.5);
        if (kind == 3) {
            if (max(abs(along), abs(across)) < 0.5 * size) colour = true;
        } else if (kind == 1) {
            float R = 0.5 * size;
            float r = sqrt(along * along + across * across);
            if (r < R) {
                float k = MESH_DEPTH * PI * PI / (2.0 * R * R) * sinc_pi(r / R);
                g += k * (across * t2 + along * t1.xyz);
            }
        } else if (kind == 2) {
            float hl = 0.5 * size;
            float av = abs(along);
            if (abs(across) < MESH_CRACK_HW && av < hl) {
                float w = PI * across / MESH_CRACK_HW;
                float prof = 0.5 * (1.0 + cos(w));
                float dprof = -PI / (2.0 * MESH_CRACK_HW) * sin(w);
                float v0 = hl - MESH_CRACK_TAPER;
                float ph = clamp((av - v0) / MESH_CRACK_TAPER, 0.0, 1.0);
                float win = 0.5 * (1.0 + cos(PI * ph));
                float dwin = av > v0 ? -PI / (2.0 * MESH_CRACK_TAPER) * sin(PI * ph) * sign(along) : 0.0;
                g += -MESH_DEPTH * (dprof * win * t2 + prof * dwin * t1.xyz);
            }
        }
    }
    // the gradient lives in the defect's tangent plane; remove its component along ns
    g -= dot(g, ns) * ns;
    return normalize(ns - g);
}
