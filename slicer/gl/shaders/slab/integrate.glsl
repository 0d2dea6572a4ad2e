#if defined MODE_ISO
// Where the segment's scalar, linear from t_front to t_back, passes level i: the fraction
// w = (level - t_front) / (t_back - t_front) of its length (Engel et al. 2001), or -1.
// Half-open (the side t >= level changes), so a level met exactly at the end shared by two
// segments is one hit, not two.
float iso_hit(float t_front, float t_back, int i) {
    float level = u_iso_level[i];
    if ((t_front >= level) == (t_back >= level)) return -1.0;
    return (level - t_front) / (t_back - t_front);
}

// The premultiplied colour of the segment [p, p + len r]'s surfaces: each hit shaded with the
// gradient there (Blinn-Phong: colour times f, plus white s), weighted by its opacity, and the
// hits composited front to back.  The scalar is linear along the segment, so its hits come in
// level order: ascending where it rises, descending where it falls (levels sorted on the CPU).
vec4 iso_segment(vec3 p, vec3 r, float len, float t_front, float t_back) {
    vec4 acc = vec4(0.0);
    bool rising = t_back > t_front;
    for (int k = 0; k < ISO_COUNT; ++k) {
        int i = rising ? k : ISO_COUNT - 1 - k;
        float w = iso_hit(t_front, t_back, i);
        if (w < 0.0) continue;
        vec2 fs = shade_at(p + w * len * r, r);
        vec4 c = u_iso_color[i];
        acc += (1.0 - acc.a) * vec4((c.rgb * fs.x + fs.y) * c.a, c.a);
    }
    return acc;
}
#endif

#if defined NODE_SPLIT && (defined MODE_PREINT || defined MODE_ISO)
#define PIECES
#endif

#if defined PIECES
// Piece cuts inside one segment.  A segment is integrated as pieces [t_i, t_(i+1)] (distances
// from its start along r); in each piece the scalar is taken linear between its end samples
// and looked up in the 3D table (length axis), and the pieces are composited "over".
// Cut sources, each a stream of increasing distances:
//   node planes (NODE_SPLIT): the trilinear scalar has a kink wherever the voxel coordinate
//   of an axis passes an integer; between kinks it is smooth, so linear pieces are accurate.
//   Walked like a DDA: per axis the distance to its next crossing and between crossings.
//   Further sources (brick faces, ...) are another stream min()-ed in cut_peek/cut_advance.
// Pieces are also cut at u_len1 (the table's last length node), so no piece leaves the table.
// MODE_ISO: each piece is searched for hits (iso_segment) instead; there is no table.
#ifndef MAX_PIECES
#define MAX_PIECES 32          // the last piece takes whatever remains
#endif
// Pieces in a run of zero extinction are skipped: u_next_nonzero holds, per TF sample i, the
// first sample k >= i whose extinction is > 0 (n: none).  If no sample from the piece's lower
// to its upper scalar (widened by a margin, against round-off in the texture coordinate) has
// extinction, every table entry its lookup interpolates is alpha = 0: skipping it is exact.
#if !defined MODE_ISO
uniform sampler2D u_next_nonzero;   // (n, 1) R32F

bool piece_empty(float ta, float tb) {
    float n1 = u_table_n - 1.0;
    int lo = int(clamp(floor(min(ta, tb) * n1 - 1e-3), 0.0, n1));
    float hi = ceil(max(ta, tb) * n1 + 1e-3);
    return texelFetch(u_next_nonzero, ivec2(lo, 0), 0).r > hi;
}
#endif

struct Cuts {
    vec3 next;                 // distance to the next node-plane crossing, per axis
    vec3 step;                 // distance between crossings, per axis (1e30: never)
};

Cuts cuts_start(vec3 p, vec3 r) {
    Cuts c;
    vec3 q = (p - u_box_min) / u_spacing;     // voxel coordinate: nodes at integers (box frame)
    vec3 rv = r / u_spacing;                  // voxel units per unit length
    vec3 a = abs(rv);
    bvec3 flat_axis = lessThan(a, vec3(1e-9));
    c.step = mix(1.0 / max(a, vec3(1e-30)), vec3(1e30), flat_axis);
    // Voxel units to the next integer strictly ahead: in (0, 1].
    vec3 ahead = mix(floor(q) + 1.0 - q, q - ceil(q) + 1.0, lessThan(rv, vec3(0.0)));
    // A start a hair before a node plane (round-off of a start on it) does not cut there.
    ahead += step(ahead, vec3(1e-4));
    c.next = mix(ahead * c.step, vec3(1e30), flat_axis);
    return c;
}

float cut_peek(Cuts c) {
    return min(min(c.next.x, c.next.y), c.next.z);
}

// Past the cut at m: every axis crossing there (an edge or a corner is one cut).
void cut_advance(inout Cuts c, float m) {
    c.next += step(c.next, vec3(m + 1e-6 * m + 1e-9)) * c.step;
}

// The premultiplied colour of the segment [p, p + len r] whose front scalar is t_front.
// t_end: the scalar sampled at its end.
vec4 integrate_pieces(vec3 p, vec3 r, float len, float t_front, out float t_end) {
    Cuts cuts = cuts_start(p, r);
    vec4 acc = vec4(0.0);
    float t = 0.0;
    float tf = t_front;
    for (int i = 0; i < MAX_PIECES; ++i) {
#if defined MODE_ISO
        float t1 = len;                // no table: pieces end at the cuts only
#else
        float t1 = i == MAX_PIECES - 1 ? len : min(len, t + u_len1);
#endif
        float m = cut_peek(cuts);
        // A crossing within a hair of the end is the end (no empty piece); the last piece
        // takes whatever remains, crossings or not.
        if (i < MAX_PIECES - 1 && m < t1 - 1e-6 * len) {
            t1 = m;
            cut_advance(cuts, m);
        }
        float tb = value_at(p + t1 * r);
#if defined MODE_ISO
        acc += (1.0 - acc.a) * iso_segment(p + t * r, r, t1 - t, tf, tb);
#else
        if (!piece_empty(tf, tb))
            acc += (1.0 - acc.a) * preint_segment(p + t * r, r, tf, tb, t1 - t);
#endif
        t = t1;
        tf = tb;
        if (t >= len) break;
    }
    t_end = tf;
    return acc;
}
#endif

#if defined MODE_RIEMANN
// The sample at the segment's front, its opacity over the segment's length.
vec4 riemann_segment(vec3 p, vec3 r, float t_front, float len) {
    vec4 s = texture(u_tf, vec2((t_front * (u_table_n - 1.0) + 0.5) / u_table_n, 0.5));
    float alpha = 1.0 - exp(-s.a * len);
#if defined LIGHTING
    vec2 lf = shade_at(p, r);
    return vec4((s.rgb * lf.x + lf.y) * alpha, alpha);
#else
    return vec4(s.rgb * alpha, alpha);
#endif
}
#endif

#if defined MODE_XRAY
// The fragment's output from its segment's scalar integral and length; blue counts coverage.
vec4 xray_color(float integral, float len, vec3 entry, vec3 r) {
#if defined CAP && defined BRICKS
    // Skipped bricks draw no lengths: the cap counts the whole chord in the region instead,
    // from its entry along the pixel's ray (cap_point: well conditioned; r from v_world is not
    // when the cap lies on the near plane, a hair in front of the eye).
    return vec4(integral, region_exit(entry, r), 1.0, 0.0);
#elif defined CAP
    return vec4(integral, len, 1.0, 0.0);
#elif defined BRICKS
    return vec4(integral, 0.0, 0.0, 0.0);
#else
    return vec4(integral, len, 0.0, 0.0);
#endif
}
#endif
