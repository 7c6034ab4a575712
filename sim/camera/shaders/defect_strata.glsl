// Defect-footprint supersampling, included by camera.frag after shade_sample (which it calls):
// sim/camera/defect_sampling.py is the reference. Compiled only with DEFECT_PITCH_MM.
#ifdef DEFECT_PITCH_MM
// Defect-footprint supersampling (sim/camera/defect_sampling.py, the reference): the part of
// this pixel inside the image rectangle of each defect box near it, in strata at most
// DEFECT_PITCH_MM apart on the plate, adds (L_def - L_flat) x stratum area; strata whose plane
// hit is outside their own defect's box add nothing.
vec2 box_half(Defect df)
{
    if (df.kind == KIND_CRATER) return vec2(0.5 * df.size);
    if (df.kind == KIND_CRACK) return vec2(0.5 * df.width, 0.5 * df.size);
    return vec2(0.5 * df.size);  // colour
}

vec2 to_image(vec3 p, Cam cam)
{
    vec3 q = p - cam.pos;
    float z = dot(q, cam.fwd);
    return vec2(cam.cx + cam.focal * dot(q, cam.right) / z, cam.cy - cam.focal * dot(q, cam.up) / z);
}

// mm of plate per pixel along x and y at uv (the ray-plane hit's Jacobian, as shade_sample)
vec2 mm_per_px(vec2 uv, Cam cam)
{
    vec3 D;
    vec3 d = ray_dir(uv, cam, D);
    float tD = (-cam.pos.z / d.z) / length(D);
    vec3 dpdu = tD * (cam.right - D * (cam.right.z / D.z));
    vec3 dpdv = tD * (cam.up - D * (cam.up.z / D.z));
    return vec2(abs(dpdu.x), abs(dpdv.y));
}

// Lobe (and diffuse) samples of each screen stratum: the preset's LOBE_N x SS_N^2 per pixel
// spread over the strata a whole pixel holds at this overlap's density (per_px: strata per px
// along each axis), at least 1, at most LOBE_N (sim.camera.defect_sampling.lobe_count, the
// reference). Neighbouring overlaps get the same count, so SIMD lanes run loops of one length.
int defect_lobe_count(vec2 per_px)
{
    float budget = float(LOBE_N * SS_N * SS_N);
    float per = ceil(budget / max(per_px.x * per_px.y, 1.0) - 1e-3);
    return int(clamp(per, 1.0, float(LOBE_N)));
}

#ifndef FULL_PATH
// L_def - L_flat of one stratum on the cheap path (the hit x = p on z = 0 for both): what the
// two shade_sample calls of the full path give, with the ray, the plane hit and (projector) the
// pattern box computed once, and exactly 0 where the defect does not change the surface there
// (outside a crater's disc or a crack's groove: same normal, same albedo, same point).
vec3 defect_delta(vec2 uv, vec2 sub_px, vec4 rot, int count, Cam cam, Light lt, Mat mt,
                  Defect df, Pattern pt, float plate)
{
    vec3 D;
    vec3 d = ray_dir(uv, cam, D);
    float dl = length(D);
    float t0 = -cam.pos.z / d.z;
    vec3 p = cam.pos + t0 * d;
    float half_plate = 0.5 * plate;
    if (abs(p.x) > half_plate || abs(p.y) > half_plate) return vec3(0.0);  // background
    bool colour;
    vec3 hg = height_grad(p.xy, df, plate, colour);
    if (hg == vec3(0.0) && !colour) return vec3(0.0);
    vec3 N = normal_from_grad(hg.yz);
    vec3 Nf = normal_from_grad(vec2(0.0));
    vec3 V = -d;
    float albedo = colour ? mt.defect_albedo : mt.albedo;
#ifdef EMITTER_SCREEN
    return shade_screen(p, N, V, mt, albedo, lt, pt, rot, count) * cam.exposure
         - shade_screen(p, Nf, V, mt, mt.albedo, lt, pt, rot, count) * cam.exposure;
#else
    vec3 L = lt.dir;
    vec2 q = p.xy;
    if (p.z < 0.0) q -= (p.z / max(L.z, 1e-12)) * L.xy;
    vec3 E;
#ifdef PREFILTER_ON
    float tD = t0 / dl;
    vec3 dpdu = tD * (cam.right - D * (cam.right.z / D.z));
    vec3 dpdv = tD * (cam.up - D * (cam.up.z / D.z));
    vec2 half_mm = 0.5 * sub_px * vec2(abs(dpdu.x), abs(dpdv.y));
#ifdef STRATA_DIRECT
    E = pattern_box_overlaps(q, half_mm, pt);  // 4 fetches, not the table's 16
#else
    E = pattern_box(q, half_mm, pt);
#endif
#else
    E = pattern_point(q, pt);
#endif
    return brdf_cos(N, L, V, mt.n, mt.k, mt.m, mt.s, albedo) * u_irradiance * E * cam.exposure
         - brdf_cos(Nf, L, V, mt.n, mt.k, mt.m, mt.s, mt.albedo) * u_irradiance * E * cam.exposure;
#endif
}
#endif

vec3 defect_one(vec2 c, vec2 hb, ivec2 px, inout int k, int tile, Cam cam, Light lt, Mat mt,
                Defect df, Defect plain, Pattern pt, float plate)
{
    vec2 q0 = to_image(vec3(c - hb, 0.0), cam), q1 = to_image(vec3(c.x + hb.x, c.y - hb.y, 0.0), cam);
    vec2 q2 = to_image(vec3(c.x - hb.x, c.y + hb.y, 0.0), cam), q3 = to_image(vec3(c + hb, 0.0), cam);
    vec2 lo = max(min(min(q0, q1), min(q2, q3)), vec2(px));
    vec2 hi = min(max(max(q0, q1), max(q2, q3)), vec2(px) + 1.0);
    vec2 ext = hi - lo;
    if (ext.x <= 0.0 || ext.y <= 0.0) return vec3(0.0);
    vec2 per_px = max(vec2(float(SS_N)), mm_per_px(0.5 * (lo + hi), cam) / DEFECT_PITCH_MM);
    ivec2 n = ivec2(clamp(ceil(ext * per_px - 1e-3), vec2(1.0), vec2(256.0)));
    vec2 s = ext / vec2(n);
    int count = defect_lobe_count(per_px);
    vec3 acc = vec3(0.0);
    // one flat loop over the n.x x n.y strata (i fastest): neighbouring pixels of a SIMD block
    // have different n, and a nested loop would run max(n.x) x max(n.y) for all of them
    int total = n.x * n.y;
    for (int idx = 0; idx < total; ++idx) {
        {
            int j = idx / n.x, i = idx - j * n.x;
            vec2 uv = lo + (vec2(float(i), float(j)) + 0.5) * s;
            vec3 D;
            vec3 d = ray_dir(uv, cam, D);
            if (d.z >= -1e-7) continue;
            vec3 p = cam.pos + (-cam.pos.z / d.z) * d;
            if (any(greaterThan(abs(p.xy - c), hb))) continue;
#ifdef EMITTER_SCREEN
            vec4 rot = rotations(px, SS_N * SS_N + k, tile);
#else
            vec4 rot = vec4(0.0);
#endif
            k += 1;
#ifdef FULL_PATH
            acc += shade_sample(uv, s, rot, count, cam, lt, mt, df, pt, plate)
                 - shade_sample(uv, s, rot, count, cam, lt, mt, plain, pt, plate);
#else
            acc += defect_delta(uv, s, rot, count, cam, lt, mt, df, pt, plate);
#endif
        }
    }
    return acc * (s.x * s.y);
}

vec3 defect_term(ivec2 px, int tile, Cam cam, Light lt, Mat mt, Defect df, Defect plain,
                 Pattern pt, float plate)
{
    if (df.kind == KIND_NONE) return vec3(0.0);
    vec2 hb = box_half(df);
    // the pixel's footprint on the plate (its corners' rays), widened by a box's half sizes
    vec2 lo = vec2(1e30), hi = vec2(-1e30);
    bool all_hit = true;
    for (int b = 0; b < 2; ++b) {
        for (int a = 0; a < 2; ++a) {
            vec3 D;
            vec3 d = ray_dir(vec2(px + ivec2(a, b)), cam, D);
            if (d.z >= -1e-7) { all_hit = false; continue; }
            vec2 p = (cam.pos + (-cam.pos.z / d.z) * d).xy;
            lo = min(lo, p);
            hi = max(hi, p);
        }
    }
    if (!all_hit) { lo = vec2(-0.5 * plate); hi = vec2(0.5 * plate); }
    lo -= hb;
    hi += hb;
    int k = 0;
    vec3 acc = vec3(0.0);
    if (df.npos > 0) {
        for (int i = 0; i < df.npos; ++i) {
            vec2 c = texelFetch(u_positions, ivec2(i, df.pos_row), 0).xy;
            if (all(greaterThanEqual(c, lo)) && all(lessThanEqual(c, hi)))
                acc += defect_one(c, hb, px, k, tile, cam, lt, mt, df, plain, pt, plate);
        }
        return acc;
    }
    float pitch = plate / float(df.grid);
    ivec2 i0 = ivec2(clamp(floor((lo + 0.5 * plate) / pitch), 0.0, float(df.grid - 1)));
    ivec2 i1 = ivec2(clamp(floor((hi + 0.5 * plate) / pitch), 0.0, float(df.grid - 1)));
    for (int iy = i0.y; iy <= i1.y; ++iy) {
        for (int ix = i0.x; ix <= i1.x; ++ix) {
            vec2 c = (vec2(float(ix), float(iy)) + 0.5) * pitch - 0.5 * plate;
            if (all(greaterThanEqual(c, lo)) && all(lessThanEqual(c, hi)))
                acc += defect_one(c, hb, px, k, tile, cam, lt, mt, df, plain, pt, plate);
        }
    }
    return acc;
}
#endif
