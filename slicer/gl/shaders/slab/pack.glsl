#if defined PACK
// Several slabs per fragment (Sampling.slabs_per_fragment = PACK, slicer.planning.frameplan): only
// planes k = 0 mod PACK are drawn, and a fragment integrates its segment slab by slab, cut
// where the planes not drawn lie.  Each slab's back sample is the next one's front, so PACK
// slabs cost PACK + 1 fetches and one fragment's fixed work (rasterisation, set-up, blend)
// instead of 2 PACK fetches and PACK fragments; the slabs are composited front to back here
// and "over" is associative, so the frame is the unpacked one (to float rounding).
struct SlabCuts {
    float t0;      // distance along r to the first cut
    float h;       // between cuts (one slab along r)
    int n;         // cuts inside the segment
};

SlabCuts slab_cuts(vec3 p, vec3 r, float len, float jit) {
    SlabCuts c;
    c.h = u_delta / max(dot(r, u_normal), 1e-6);
#if defined CAP
    // The cap (entry to the first plane drawn at this pixel, or the exit): cut at the planes
    // (jittered like every segment start) strictly inside it, its last PACK of them; a cap
    // through bricks skipped as empty keeps that empty run as its first piece, as unpacked.
    float u0 = (dot(p, u_normal) - u_d0) / u_delta - jit;       // entry, in plane units
    float u1 = u0 + len / c.h;                                  // end
    float j_last = ceil(u1 - 1e-4) - 1.0;
    float j_first = max(floor(u0 + 1e-4) + 1.0, j_last - float(PACK) + 1.0);
    c.n = int(max(j_last - j_first + 1.0, 0.0));
    c.t0 = (j_first - u0) * c.h;
#else
    c.t0 = c.h;                    // a plane fragment starts on a (jittered) plane
    c.n = PACK - 1;
#endif
    return c;
}

// The scalar at a cut x; `prev` the one before it.  A streamed cap reads its window: an
// empty brick's reads u_empty_t, and past the window (a run through bricks skipped as
// empty) the scalar stays as it was, as the unpacked cap's back sample does.
float cut_value(vec3 x, float prev) {
#if defined CAP && defined STREAM
    vec3 idx = (x - u_box_min) / u_spacing - u_win_lo;
    if (u_empty_t >= 0.0) return u_empty_t;
    if (any(lessThan(idx, vec3(0.0))) || any(greaterThan(idx, u_win_shape - 1.0))) return prev;
#endif
    return value_at(x);
}

// The fragment's output for its segment [p, p + len r] (front scalar t_front) cut at c.
vec4 packed_color(vec3 p, vec3 r, float len, float t_front, SlabCuts c, vec3 entry) {
    float t = 0.0;
    float tf = t_front;
    vec4 acc = vec4(0.0);          // over/under modes: premultiplied, front to back
    float lo = tf, hi = tf, sum = 0.0;
#if defined LIGHTING && defined MODE_PREINT && !defined PIECES
    vec2 lf = shade_at(p, r);
#endif
    for (int i = 0; i <= PACK; ++i) {
        float t1 = i < c.n ? c.t0 + float(i) * c.h : len;
        if (t1 > len - 1e-6 * len) t1 = len;      // a cut within a hair of the end is the end
        vec3 q = p + t * r;
        float h = t1 - t;
        float tb;
#if defined PIECES
        vec4 piece = integrate_pieces(q, r, h, tf, tb);
#else
        tb = cut_value(p + t1 * r, tf);
#endif
#if defined MODE_PREINT && !defined PIECES && defined LIGHTING
        vec2 lb = shade_at(p + t1 * r, r);
        vec4 piece = preint_shaded(tf, tb, h, lf, lb);
        lf = lb;
#elif defined MODE_PREINT && !defined PIECES
        vec4 piece = preint_shaded(tf, tb, h, vec2(0.0), vec2(0.0));
#elif defined MODE_RIEMANN
        vec4 piece = riemann_segment(q, r, tf, h);
#elif defined MODE_ISO && !defined PIECES
        vec4 piece = iso_segment(q, r, h, tf, tb);
#elif !defined PIECES
        vec4 piece = vec4(0.0);
#endif
        acc += (1.0 - acc.a) * piece;
        lo = min(lo, tb);
        hi = max(hi, tb);
        sum += 0.5 * (tf + tb) * h;
        t = t1;
        tf = tb;
        if (t >= len) break;
    }
#if defined MODE_MIP
    return vec4(vec3(hi), 1.0);
#elif defined MODE_MINIP
    return vec4(vec3(lo), 1.0);
#elif defined MODE_XRAY
    return xray_color(sum, len, entry, r);
#else
    return acc;
#endif
}
#endif
