// The segment cut: where this fragment's segment starts (p, moved along r), how long it is,
// and into how many equal pieces it is split (each looked up with the table's length axis,
// composited "over").  Cuts today: the next plane (plane fragments), the first plane drawn
// at this pixel (the cap), the exit of the visible region (all: the box, cut by the crop
// box, clip planes and near plane, region_exit); jitter moves a plane fragment's start back
// by its shift, and the cap's end with it.  The start needs no clip test: plane polygons and
// the cap are cut to the region, so p is in it.  Brick faces and node planes are further
// cuts here: a min() of `len` (an end), a move of `p` (a start) or more pieces.
#if defined BLOCK
// The first plane drawn (k = 0 mod PACK, packed) of the whole volume at or behind the block's
// exit along the ray from p (on the block's entry face).  The block, the first the ray meets,
// drew no plane here: planes in front of its exit are its own skipped (or absent) ones, as
// plane ownership is geometric (OWNED).  A plane lying in the exit face is the next block's
// (brick_at gives a face point to the brick behind it): the 1e-5 slab margin keeps it.  Past
// the last plane, the box exit ends the segment.
float block_next_plane(vec3 p, vec3 r) {
    vec3 rs = mix(r, vec3(1e-30), lessThan(abs(r), vec3(1e-30)));
    vec3 t_far = max((u_block_min - p) / rs, (u_block_max - p) / rs);
    float t = max(min(min(t_far.x, t_far.y), t_far.z), 0.0);
    float u = (dot(p + t * r, u_normal) - u_d0) / u_delta - 1e-5;
#if defined PACK
    return max(ceil(u / float(PACK)) * float(PACK), 0.0);    // planes drawn: k = 0 mod PACK
#else
    return max(ceil(u), 0.0);
#endif
}
#endif

struct Segment {
    vec3 p;        // start
    float len;     // length along r
    int pieces;    // equal pieces: 1, or 2 for a jittered pre-integrated cap (up to 2 lmax long)
    float jit;     // the jitter fraction j (segments start j slabs behind the planes; else 0)
};

Segment segment_cut(vec3 p, vec3 r, float steps) {
    float cos_r = max(dot(r, u_normal), 1e-6);
    float to_exit = region_exit(p, r);
    float shift = 0.0;
    float jit = 0.0;
#if defined JITTER
    ivec2 tile = textureSize(u_noise, 0);
    jit = texelFetch(u_noise, ivec2(gl_FragCoord.xy) % tile, 0).r;
    shift = jit * u_delta / cos_r;
#endif
#if defined CAP && defined BLOCK
    float depth = dot(p, u_normal);
    vec4 first = texelFetch(u_first, ivec2(gl_FragCoord.xy), 0);
    float k_end = first.a > 0.0 ? u_index_sign * first.r : block_next_plane(p, r);
    float len = (u_d0 + k_end * u_delta - depth) / cos_r + shift;
#elif defined CAP
    // The entry's segment ends at the nearest plane that the rasteriser actually drew at
    // this pixel (recorded by the plane pass), so that no slab is skipped or counted
    // twice where the pixel centre lies on a polygon's edge; no plane: the box exit.
    vec4 first = texelFetch(u_first, ivec2(gl_FragCoord.xy), 0);
    float depth = dot(p, u_normal);
    float len = first.a > 0.0 ? (u_d0 + u_index_sign * first.r * u_delta - depth) / cos_r + shift
                              : to_exit;
#else
    float len = steps * u_delta / cos_r;
    // Jitter: this plane's segment starts `shift` behind it (never beyond the exit).
    shift = min(shift, to_exit);
    p += shift * r;
    to_exit -= shift;
#endif
    Segment s;
    s.p = p;
    s.len = clamp(len, 0.0, to_exit);
    s.pieces = 1;
    s.jit = jit;
#if defined MODE_PREINT && defined CAP && defined JITTER
    if (s.len > u_len1) s.pieces = 2;
#endif
    return s;
}

// One plane to the next (uniform spacing) or the cap: the form the instrument fragment mains
// use (Renderer(fragment_main=...), benchmarks/shaders/*_main.glsl).
Segment segment_cut(vec3 p, vec3 r) {
    return segment_cut(p, r, 1.0);
}
