void main() {
    vec3 p = v_world;
#if defined PERSPECTIVE
    vec3 r = normalize(p - u_eye);
#else
    vec3 r = u_view_dir;
#endif
#if defined CAP && defined BRICKS
    p = cap_point(r);
#endif
    vec3 entry = p;
#if !defined CAP
    float k = floor((dot(p, u_normal) - u_d0) / u_delta + 0.5);
    f_index = vec4(vec3(u_index_sign * k), 1.0);
#if defined SLICING_3D
    p = plane_point(k, r);
#endif
#endif
    float steps = 1.0;
#if defined PACK && !defined CAP
    steps = float(PACK);
#endif
#if defined OWNED_PLANES
    // Kept by the brick holding the point only (the grown boxes overlap), which draws it.
    vec3 own = brick_at(p);
    if (brick_id(own) != v_brick) discard;
#endif
#if defined ADAPTIVE && !defined CAP
    steps = adaptive_steps(k, own, region_exit(p, r) * max(dot(r, u_normal), 1e-6) / u_delta);
#endif
#if defined CAP && defined STREAM
    // One brick keeps each cap fragment: the one holding its entry point (v_world is the
    // same in every brick's draw of the cap, so exactly one brick matches).
    if (any(notEqual(brick_at(v_world), u_brick_index))) discard;
#endif
    Segment seg = segment_cut(p, r, steps);
    p = seg.p;
    float len = seg.len;
#if defined CAP && defined STREAM
    vec3 end_idx = (p + len * r - u_box_min) / u_spacing - u_win_lo;
    bool outside = any(lessThan(end_idx, vec3(0.0))) || any(greaterThan(end_idx, u_win_shape - 1.0));
#if defined MODE_PREINT || defined MODE_RIEMANN
    // Through skipped segments only (slicer.gl.streaming): adds exactly nothing.
    if (outside) discard;
#endif
    float t_front = u_empty_t >= 0.0 ? u_empty_t : value_at(p);
    float t_back = u_empty_t >= 0.0 || outside ? t_front : value_at(p + len * r);
#else
    float t_front = value_at(p);
    float t_back = value_at(p + len * r);
#endif

#if defined PACK
    f_color = packed_color(p, r, len, t_front, slab_cuts(p, r, len, seg.jit), entry);
#elif defined MODE_PREINT && defined PIECES
    float t_end;
    f_color = integrate_pieces(p, r, len, t_front, t_end);
#elif defined MODE_PREINT
    if (seg.pieces == 2) {
        float h = 0.5 * len;
        float t_mid = value_at(p + h * r);
        vec4 a = preint_segment(p, r, t_front, t_mid, h);
        vec4 b = preint_segment(p + h * r, r, t_mid, t_back, h);
        f_color = a + (1.0 - a.a) * b;
    } else {
        f_color = preint_segment(p, r, t_front, t_back, len);
    }
#elif defined MODE_RIEMANN
    f_color = riemann_segment(p, r, t_front, len);
#elif defined MODE_ISO && defined PIECES
    float t_end;
    f_color = integrate_pieces(p, r, len, t_front, t_end);
#elif defined MODE_ISO
    f_color = iso_segment(p, r, len, t_front, t_back);
#elif defined MODE_MIP
    f_color = vec4(vec3(max(t_front, t_back)), 1.0);
#elif defined MODE_MINIP
    f_color = vec4(vec3(min(t_front, t_back)), 1.0);
#elif defined MODE_XRAY
    // Trapezoid = exact mean of the linear scalar over the segment.
    f_color = xray_color(0.5 * (t_front + t_back) * len, len, entry, r);
#endif
}
