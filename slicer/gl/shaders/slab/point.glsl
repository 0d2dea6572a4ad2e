#if !defined CAP || defined BRICKS
// This fragment's pixel ray: origin o and unit direction r (box frame).
vec3 pixel_ray(out vec3 r) {
    vec3 q = u_ray0 + gl_FragCoord.x * u_ray_dx + gl_FragCoord.y * u_ray_dy;
#if defined PERSPECTIVE
    r = normalize(q);
    return u_eye;
#else
    r = u_view_dir;
    return q;
#endif
}
#endif

#if defined CAP && defined BRICKS
// The cap fragment's point, the region entry of its pixel ray (slab test), rather than the
// interpolated v_world: bricked frames and block renders (slicer.planning.blocks) draw the cap with
// different triangles, and this gives one entry point per pixel bit for bit either way.
vec3 cap_point(out vec3 r) {
    vec3 o = pixel_ray(r);
    vec3 rs = mix(r, vec3(1e-30), lessThan(abs(r), vec3(1e-30)));
    vec3 t_near = min((u_box_min - o) / rs, (u_box_max - o) / rs);
    float t = max(max(t_near.x, t_near.y), t_near.z);
#if defined CLIP
    // The region's entry: the half-spaces the ray enters (crop box, clip planes, near plane).
    for (int i = 0; i < CLIP_COUNT; ++i) {
        float nr = dot(u_clip[i].xyz, r);
        if (nr < 0.0) t = max(t, (u_clip[i].w - dot(u_clip[i].xyz, o)) / nr);
    }
#endif
    return o + t * r;
}
#endif

#if !defined CAP
// A plane fragment's point from its pixel centre's ray and its plane's equation rather than
// the interpolated v_world: one (pixel, plane) gives one point bit for bit however the plane
// is cut into polygons (bricks draw the same segments as the whole planes).  The pixel rays
// are affine in gl_FragCoord with terms no larger than the box (well conditioned).  3D only.
vec3 plane_point_on(vec3 o, vec3 r, float k) {
    return o + (u_d0 + k * u_delta - dot(o, u_normal)) / dot(r, u_normal) * r;
}

vec3 plane_point(float k, out vec3 r) {
    vec3 o = pixel_ray(r);
    return plane_point_on(o, r, k);
}
#endif

#if (defined CAP && defined STREAM) || defined OWNED_PLANES
// The brick holding p (x, y, z), clamped to the grid: the owner of a plane point (adaptive
// frames) or of a streamed cap fragment's entry point.
vec3 brick_at(vec3 p) {
    return clamp(floor((p - u_box_min) / u_spacing / u_brick_cells), vec3(0.0), u_brick_counts - 1.0);
}
#endif

#if defined OWNED_PLANES
float brick_id(vec3 b) {
    return b.x + u_brick_counts.x * (b.y + u_brick_counts.y * b.z);
}
#endif

#if defined ADAPTIVE && !defined CAP

// Planes from plane k to the next one drawn at this pixel: the first j > k whose point's
// brick has a slab multiple dividing j (the fragment of plane j there exists: its brick
// draws j and keeps it), computed from the same plane_point_on as that fragment's own
// point.  Multiples of ADAPTIVE_MAX are drawn everywhere; a j past the region's exit
// (`planes_to_exit` slabs on) ends the search, as the exit ends the segment.
float adaptive_steps(float k, vec3 own, float planes_to_exit) {
    vec3 r;
    vec3 o = pixel_ray(r);
    int ki = int(k);
    int j = ki + 1;
    // Multiples are powers of two: divisibility is a mask (integer division is slow on
    // llvmpipe, which has no vector integer divide).  The own brick's is per vertex.
    int own_mask = int(v_steps + 0.5) - 1;
    for (int s = 1; s < ADAPTIVE_MAX; ++s) {
        if ((j & (ADAPTIVE_MAX - 1)) == 0 || float(s) >= planes_to_exit) break;
        vec3 b = brick_at(plane_point_on(o, r, float(j)));
        int mask = all(equal(b, own)) ? own_mask
                                      : int(texelFetch(u_brick_steps, ivec3(b), 0).r + 0.5) - 1;
        if ((j & mask) == 0) break;
        ++j;
    }
    return float(j - ki);
}
#endif
