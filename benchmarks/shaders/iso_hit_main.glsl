// Instrument of "iso" compositing (tests/test_iso.py, benchmarks/bench_iso.py): the slab
// shader's main() replaced so that each segment writes the box-frame position of its hit on
// the first iso value, with alpha 1 (no hit: transparent).  Back-to-front "over" keeps the
// nearest hit per pixel.  The product's own segment_cut(), value_at() and iso_hit() decide it.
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
    float w = iso_hit(value_at(seg.p), value_at(seg.p + seg.len * r), 0);
    f_color = w < 0.0 ? vec4(0.0) : vec4(seg.p + w * seg.len * r, 1.0);
}
