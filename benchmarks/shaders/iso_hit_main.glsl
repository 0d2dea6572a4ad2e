// Instrument of "iso" compositing (tests/test_iso.py, benchmarks/bench_iso.py): the slab
// shader's main() replaced so that each segment writes the box-frame position of its first
// hit on the first iso value, with alpha 1 (no hit: transparent).  Back-to-front "over" keeps
// the nearest hit per pixel.  The product's own segment_cut(), value_at(), iso_hit() and (with
// split="nodes") the node-plane cuts of integrate_pieces() decide it.

// Distance along r from p to the segment's first hit on level 0, or -1.
float first_hit(vec3 p, vec3 r, float len, float t_front) {
#if defined PIECES
    // The walk of integrate_pieces() (MODE_ISO: cut at node planes only).
    Cuts cuts = cuts_start(p, r);
    float t = 0.0;
    float tf = t_front;
    for (int i = 0; i < MAX_PIECES; ++i) {
        float t1 = len;
        float m = cut_peek(cuts);
        if (i < MAX_PIECES - 1 && m < t1 - 1e-6 * len) {
            t1 = m;
            cut_advance(cuts, m);
        }
        float tb = value_at(p + t1 * r);
        float w = iso_hit(tf, tb, 0);
        if (w >= 0.0) return t + w * (t1 - t);
        t = t1;
        tf = tb;
        if (t >= len) break;
    }
    return -1.0;
#else
    float w = iso_hit(t_front, value_at(p + len * r), 0);
    return w < 0.0 ? -1.0 : w * len;
#endif
}

void main() {
    vec3 p = v_world;
#if defined PERSPECTIVE
    vec3 r = normalize(p - u_eye);
#else
    vec3 r = u_view_dir;
#endif
#if !defined CAP
    float k = floor((dot(p, u_normal) - u_d0) / u_delta + 0.5);
    f_index = vec4(vec3(u_index_sign * k), 1.0);
    p = plane_point(k, r);
#endif
    Segment seg = segment_cut(p, r);
    float d = first_hit(seg.p, r, seg.len, value_at(seg.p));
    f_color = d < 0.0 ? vec4(0.0) : vec4(seg.p + d * r, 1.0);
}
