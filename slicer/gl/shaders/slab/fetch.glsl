// textureLod(.., 0): no texture here has mipmaps, and value_at and the table lookups run in
// the piece loop (non-uniform control flow, where implicit derivatives are undefined).
#if defined SLICING_2D
// Where node index idx lies in the stack: the two layers around it (a, b: (u, v, layer))
// and the weight of b.  Layers are not filtered by GL: value_at and gradient_at interpolate
// the two neighbours themselves (trilinear, as a 3D texture would).
float stack_coords(vec3 idx, out vec3 a, out vec3 b) {
    vec3 q = u_perm * idx;
    vec2 uv = (q.xy + 0.5) / u_stack_shape.xy;
    float layer = clamp(q.z, 0.0, u_stack_shape.z - 1.0);
    float l0 = floor(layer);
    a = vec3(uv, l0);
    b = vec3(uv, min(l0 + 1.0, u_stack_shape.z - 1.0));
    return layer - l0;
}
#endif

#if defined SLICING_3D && defined TEXEL_EXACT
// Trilinear filtering in the shader (Sampling.texel_exact): the 8 texels around node index
// idx read with texelFetch and blended with float32 weights.  The position is the node index
// itself, so the result does not depend on which texture holds the volume: a window
// (streamed bricks, block renders: nodes u_win_lo + [0, u_win_shape)) gives the whole
// texture's values bit for bit, which the texture unit cannot (it rounds (i - lo + 0.5) / w
// and (i + 0.5) / n to different texel positions, ~ulp(n) apart, and GPUs blend with 8-bit
// weights).  Edges clamp to the volume's nodes, as CLAMP_TO_EDGE does.
vec4 texel_at(sampler3D tex, ivec3 i) {
    return texelFetch(tex, clamp(i, ivec3(0), ivec3(u_shape) - 1) - ivec3(u_win_lo), 0);
}

vec4 texel_linear(sampler3D tex, vec3 idx) {
    vec3 x = clamp(idx, vec3(0.0), u_shape - 1.0);
    vec3 i0 = floor(x);
    vec3 f = x - i0;
    ivec3 i = ivec3(i0);
    vec4 c00 = mix(texel_at(tex, i), texel_at(tex, i + ivec3(1, 0, 0)), f.x);
    vec4 c10 = mix(texel_at(tex, i + ivec3(0, 1, 0)), texel_at(tex, i + ivec3(1, 1, 0)), f.x);
    vec4 c01 = mix(texel_at(tex, i + ivec3(0, 0, 1)), texel_at(tex, i + ivec3(1, 0, 1)), f.x);
    vec4 c11 = mix(texel_at(tex, i + ivec3(0, 1, 1)), texel_at(tex, i + ivec3(1, 1, 1)), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}
#endif

float value_at(vec3 p) {
    vec3 idx = (p - u_box_min) / u_spacing;           // node index, 0 .. n-1
#if defined SLICING_3D && defined FILTER_CUBIC
    float v = cubic_value(p);
#elif defined SLICING_3D && defined TEXEL_EXACT
    float v = texel_linear(u_volume, idx).r;
#elif defined SLICING_3D
    float v = textureLod(u_volume, (idx - u_win_lo + 0.5) / u_win_shape, 0.0).r;
#else
    vec3 a, b;
    float w = stack_coords(idx, a, b);
    float v = mix(textureLod(u_volume, a, 0.0).r, textureLod(u_volume, b, 0.0).r, w);
#endif
    return clamp(v * u_value_scale + u_value_offset, 0.0, 1.0);
}
