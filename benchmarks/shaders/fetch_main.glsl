// Fill-rate ceiling (benchmarks/bench_render.py): replaces main() of slicer's slab.glsl
// fragment shader.  The same geometry, segment cut and texture fetches as the method
// (pre-integrated: volume at front and back, one table fetch; Riemann: volume at the front,
// one TF fetch), none of its arithmetic (table coordinates, length interpolation, opacity).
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
#endif
    Segment seg = segment_cut(p, r);
    float t_front = value_at(seg.p);
#if defined MODE_PREINT
    float t_back = value_at(seg.p + seg.len * r);
    f_color = texture(u_table, vec3(t_back, t_front, 0.5)) * 1e-3;
#else
    f_color = texture(u_tf, vec2(t_front, 0.5)) * 1e-3;
#endif
}
