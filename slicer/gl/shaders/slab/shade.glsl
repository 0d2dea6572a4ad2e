#if defined LIGHTING
// (f, s): emission factor k_a + k_d |N.L| and white specular k_s |N.H|^shininess at p.
// The trilinearly interpolated node gradient at p (box frame).
vec3 gradient_at(vec3 p) {
    vec3 idx = (p - u_box_min) / u_spacing;
#if defined SLICING_3D && defined FILTER_CUBIC
    return cubic_gradient(p);
#elif defined SLICING_3D && defined TEXEL_EXACT
    return texel_linear(u_gradient, idx).xyz;
#elif defined SLICING_3D
    return textureLod(u_gradient, (idx - u_win_lo + 0.5) / u_win_shape, 0.0).xyz;
#else
    vec3 a, b;
    float w = stack_coords(idx, a, b);
    return mix(textureLod(u_gradient, a, 0.0).xyz, textureLod(u_gradient, b, 0.0).xyz, w);
#endif
}

vec2 shade_at(vec3 p, vec3 r) {
    vec3 g = gradient_at(p);
    vec3 n = g / max(length(g), u_g_floor);
    vec3 h = u_light - r;
    float hn = length(h);
    h = hn > 0.0 ? h / hn : u_light;
    return vec2(u_shade.x + u_shade.y * abs(dot(n, u_light)),
                u_shade.z * pow(abs(dot(n, h)), u_shade.w));
}
#endif
