// Distance from p along unit r to where the ray leaves the box (p inside or on it).
float exit_distance(vec3 p, vec3 r) {
    vec3 rs = mix(r, vec3(1e-30), lessThan(abs(r), vec3(1e-30)));
    vec3 t_far = max((u_box_min - p) / rs, (u_box_max - p) / rs);
    return max(min(min(t_far.x, t_far.y), t_far.z), 0.0);
}

#if defined CLIP
// Distance from p along r to where the ray leaves the clip half-spaces, at most t.  p is in
// the region (on a slice polygon or the cap, both cut to it), so only faces the ray moves
// towards (dot(n, r) > 0) can end it.
float clip_exit(vec3 p, vec3 r, float t) {
    for (int i = 0; i < CLIP_COUNT; ++i) {
        float nr = dot(u_clip[i].xyz, r);
        if (nr > 0.0) t = min(t, (u_clip[i].w - dot(u_clip[i].xyz, p)) / nr);
    }
    return max(t, 0.0);
}
#endif

// Distance from p along r to the exit of the visible region: the box, cut by the clip
// half-spaces (CLIP).
float region_exit(vec3 p, vec3 r) {
    float t = exit_distance(p, r);
#if defined CLIP
    t = clip_exit(p, r, t);
#endif
    return t;
}
