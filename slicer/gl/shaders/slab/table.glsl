#if defined MODE_PREINT
// Table texels hold (C / alpha, D = -ln(1 - alpha)) (slicer.gl.gpu.depth_texels), so that the
// filtering interpolates optical depth and mean colour: the optical depth of a segment whose
// scalar runs linearly is exactly linear in its length (D = len * mean tau) and, with front
// and back in one TF interval, in front and back too; the mean colour is smooth.  The lit
// back-weighted table holds (C_back, W_back) / alpha, fractions of the main entry.
// Texture coordinate of (t_front, t_back, len); `scale` < 1 below the first length node
// (its optical depth is scaled: exact for alpha wherever D is linear in length).
vec3 table_coord(float t_front, float t_back, float len, out float scale) {
    float n = u_table_n;
    float x = (t_back * (n - 1.0) + 0.5) / n;
    float y = (t_front * (n - 1.0) + 0.5) / n;
    scale = len < u_len0 ? len / u_len0 : 1.0;
    float lc = clamp(len, u_len0, u_len1);
    float z = u_nlen > 1.0 ? ((lc - u_len0) / (u_len1 - u_len0) * (u_nlen - 1.0) + 0.5) / u_nlen : 0.5;
    return vec3(x, y, z);
}

// Premultiplied (C, alpha) from a (C / alpha, D) texel.
vec4 from_depth(vec4 texel, float scale) {
    float alpha = 1.0 - exp(-texel.a * scale);
    return vec4(texel.rgb * alpha, alpha);
}
#endif

#if defined MODE_PREINT
// The segment's premultiplied colour from the table(s); lighting linear along it.
// lf, lb: the shading factors (f, s) at its front and back (LIGHTING; else unused).
// TABLE_2D_FULL: a full slab (len within 1e-5 of u_full_len, the one full-slab length of an
// orthographic frame) reads the 2D table baked at that length, one bilinear fetch (its optical
// depth scaled by len / u_full_len: 1 but for float rounding); cut segments (caps, region
// exits, cut packed slabs) keep the length axis.  llvmpipe runs both sides of the branch (all
// lanes alike or not): there it costs both fetches (Renderer(full_slab_table=...)).
vec4 preint_shaded(float t_front, float t_back, float len, vec2 lf, vec2 lb) {
    float scale;
    vec4 texel;
#if defined LIGHTING
    vec4 texel_back;
#endif
#if defined TABLE_2D_FULL
    if (abs(len - u_full_len) <= 1e-5 * u_full_len) {
        float n = u_table_n;
        vec2 q2 = (vec2(t_back, t_front) * (n - 1.0) + 0.5) / n;
        scale = len / u_full_len;
        texel = textureLod(u_table_full, q2, 0.0);
#if defined LIGHTING
        texel_back = textureLod(u_table_full_back, q2, 0.0);
#endif
    } else
#endif
    {
        vec3 q = table_coord(t_front, t_back, len, scale);
        texel = textureLod(u_table, q, 0.0);
#if defined LIGHTING
        texel_back = textureLod(u_table_back, q, 0.0);
#endif
    }
    vec4 c = from_depth(texel, scale);
#if defined LIGHTING
    // Front and back weights split the table exactly (C = C_front + C_back, W = alpha).
    vec4 back = texel_back * c.a;
    c.rgb = lf.x * (c.rgb - back.rgb) + lb.x * back.rgb
          + vec3(lf.y * (c.a - back.a) + lb.y * back.a);
#endif
    return c;
}

vec4 preint_segment(vec3 p, vec3 r, float t_front, float t_back, float len) {
#if defined LIGHTING
    return preint_shaded(t_front, t_back, len, shade_at(p, r), shade_at(p + len * r, r));
#else
    return preint_shaded(t_front, t_back, len, vec2(0.0), vec2(0.0));
#endif
}
#endif
