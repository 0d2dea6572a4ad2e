// One ray segment per fragment of a slice plane (or of the box's front faces, CAP).
//
// Variants (inserted as #defines after #version by slicer.gl.glsl):
//   SLICING_3D | SLICING_2D        volume as sampler3D | one sampler2DArray stack
//   PERSPECTIVE                    rays from u_eye, else parallel to u_view_dir
//   CAP                            fragment = ray entry; segment ends at the nearest plane drawn
//                                  at this pixel (read from the plane pass's index target)
//   MODE_PREINT | MODE_RIEMANN | MODE_MIP | MODE_MINIP | MODE_XRAY | MODE_ISO
//   ISO_COUNT n                    (MODE_ISO, with LIGHTING) n iso values: surfaces where a
//                                  segment's linear scalar passes one, see iso_segment()
//   JITTER                         every segment starts j * u_delta (along the normal) behind
//                                  its plane, j in [0, 1) per pixel from the tiled u_noise;
//                                  the cap's segment ends there too (docs/lighting.md)
//   BRICKS                         planes cut into bricks (slicer.plan.bricks): "xray" counts the
//                                  whole chord in the cap, as bricks skipped as empty draw none
//   BLOCK                          (CAP, with BRICKS) a block render (slicer.plan.blocks): the cap is
//                                  the block's part of the box entry; where the block drew no
//                                  plane at this pixel it ends at the first plane of the whole
//                                  volume drawn behind the block's exit (block_next_plane)
//   OWNED                          (planes, with BRICKS; block renders) brick polygons grown by
//                                  half a pixel, a fragment kept only by the brick holding its
//                                  point (as ADAPTIVE): which block draws a plane at a pixel is
//                                  geometric, as block_next_plane assumes, not the rasteriser's
//   LIGHTING                       Blinn-Phong from the node gradients (PREINT or RIEMANN;
//                                  docs/lighting.md): a 3D texture, or with SLICING_2D a
//                                  gradient stack laid out like the volume's stack; with
//                                  FILTER_CUBIC the spline's own differences (no texture)
//   CLIP, CLIP_COUNT n             the visible region is also cut by u_clip's n half-spaces (crop
//                                  box, clip planes, near plane; slicer.plan.clipping): segments end
//                                  at their exit too (region_exit); n is a constant so that the
//                                  loop unrolls (a uniform count costs ~25 % more on llvmpipe)
//   STREAM                         (CAP) streamed bricks (slicer.gl.streaming): the cap is drawn per
//                                  brick with that brick's window texture; a fragment is kept
//                                  by the brick holding its entry point, and a segment whose end
//                                  leaves the window (it ran through bricks skipped as empty)
//                                  adds nothing / reads the empty brick's scalar u_empty_t
//   NODE_SPLIT                     (PREINT, ISO) segments are cut where the ray crosses node planes
//                                  (integer voxel coordinate on an axis), see integrate_pieces();
//                                  pre-integrated pieces in zero extinction skip the table (piece_empty)
//   ADAPTIVE, ADAPTIVE_MAX n       (planes, with BRICKS) adaptive per-brick spacing (slicer.plan.adaptive):
//                                  brick b draws planes k = 0 mod m_b (u_brick_steps), cut to its
//                                  box grown by half a pixel; a fragment is kept only by the brick
//                                  holding its point (in_brick), and its segment ends at the next
//                                  plane drawn at its pixel (adaptive_steps), at most n planes on
//   PACK n                         (Sampling.slabs_per_fragment = n > 1) planes k = 0 mod n are drawn
//                                  and each fragment integrates its segment slab by slab, cut
//                                  where the planes not drawn lie (packed_color): n + 1 fetches
//                                  and one fragment's fixed work for n slabs; the cap's segment
//                                  is cut at the same planes (its last n); streamed caps read
//                                  their window (cut_value)
//   BOUND_DEPTH                    (planes, bricked MIP/MinIP) every vertex at window depth
//                                  u_bound_depth: a brick group's bound for the depth test
//                                  against the running result (slicer.gl.boundskip)
// Coordinates: the volume's box frame (slicer.plan): in_pos, u_eye, u_view_dir, u_normal,
// u_light are all there; u_mvp = P * V_world * box_to_world puts the picture in the world.
// Planes: dot(u_normal, p) = u_d0 + k * u_delta, k = 0, 1, ... (u_normal points away
// from the eye).  Where a fragment's segment starts, ends and splits is segment_cut().
#version 330 core

#if (defined ADAPTIVE || defined OWNED) && !defined CAP
#define OWNED_PLANES               // plane fragments kept by the brick holding their point
#endif

#if defined VERTEX_SHADER

uniform mat4 u_mvp;
#if defined BOUND_DEPTH
uniform float u_bound_depth;   // window depth in [0, 1] of every vertex of this draw
#endif
in vec3 in_pos;
out vec3 v_world;
#if defined OWNED_PLANES
in float in_brick;             // the brick drawing this vertex (b = ix + nx (iy + ny iz))
in float in_steps;             // and its slab multiple
flat out float v_brick;
flat out float v_steps;
#endif

void main() {
    v_world = in_pos;
#if defined OWNED_PLANES
    v_brick = in_brick;
    v_steps = in_steps;
#endif
    gl_Position = u_mvp * vec4(in_pos, 1.0);
#if defined BOUND_DEPTH
    // The geometry is already cut at the near plane; a constant depth only feeds the test.
    gl_Position.z = (2.0 * u_bound_depth - 1.0) * gl_Position.w;
#endif
}

#elif defined FRAGMENT_SHADER

uniform vec3 u_eye;
uniform vec3 u_view_dir;
uniform vec3 u_normal;
uniform float u_d0;
uniform float u_delta;
uniform vec3 u_box_min;
uniform vec3 u_box_max;
uniform vec3 u_spacing;
uniform vec3 u_shape;          // nodes per axis (x, y, z)
#if defined SLICING_3D
// Window texture: the bound u_volume (and u_gradient) hold nodes [u_win_lo, u_win_lo +
// u_win_shape) of the volume (x, y, z); the whole volume is lo = 0, shape = u_shape.
uniform vec3 u_win_lo;
uniform vec3 u_win_shape;
#endif
uniform float u_value_scale;   // t = clamp(v * scale + offset, 0, 1)
uniform float u_value_offset;

#if defined SLICING_3D
uniform sampler3D u_volume;    // FILTER_CUBIC: B-spline coefficients (R32F, raw units), see value_at
#if defined FILTER_CUBIC
uniform vec3 u_coef_shape;     // texels per axis: nodes -1 .. n (one mirrored pad node each side),
                               // or a window's coefficient nodes (slicer.gl.streaming.coefficient_nodes)
uniform vec3 u_coef_shift;     // first coefficient node + 1: 0 for the whole volume (pad node -1)
#endif
#else
uniform sampler2DArray u_volume;
uniform mat3 u_perm;           // voxel index (x, y, z) -> (column, row, layer) of the stack
uniform vec3 u_stack_shape;    // (columns, rows, layers)
#endif

#if defined MODE_PREINT
uniform sampler3D u_table;     // x = back index, y = front index, z = length index
uniform float u_table_n;
uniform float u_len0;
uniform float u_len1;
uniform float u_nlen;
#elif defined MODE_RIEMANN
uniform sampler2D u_tf;        // (n, 1) texels of (r, g, b, tau)
uniform float u_table_n;
#endif

#if defined LIGHTING
#if defined SLICING_3D && !defined FILTER_CUBIC
uniform sampler3D u_gradient;  // node gradients (raw units per world unit), same texel grid
#elif !defined SLICING_3D
uniform sampler2DArray u_gradient; // the same gradients (box frame x, y, z) as the stack's layers
#endif
uniform vec3 u_light;          // unit vector towards the light (world)
uniform vec4 u_shade;          // (k_a, k_d, k_s, shininess)
uniform float u_g_floor;       // |g| below this counts as flat (N shrinks to 0)
#if defined MODE_PREINT
uniform sampler3D u_table_back; // (C_back, W_back), the layout of u_table
#endif
#endif

#if defined MODE_ISO
uniform float u_iso_level[ISO_COUNT];  // iso values as normalised t, ascending
uniform vec4 u_iso_color[ISO_COUNT];   // (r, g, b, opacity) per value, not premultiplied
#endif

#if defined JITTER
uniform sampler2D u_noise;     // (64, 64) R32F, j in [0, 1), tiled over the image
#endif

#if defined CLIP
uniform vec4 u_clip[CLIP_COUNT]; // half-spaces dot(xyz, p) <= w, box frame, unit normals
#endif

#if (defined CAP && defined STREAM) || defined OWNED_PLANES
uniform vec3 u_brick_counts;   // bricks per axis (x, y, z), of u_brick_cells cells
uniform float u_brick_cells;
#endif
#if defined CAP && defined STREAM
uniform vec3 u_brick_index;    // the brick drawn (x, y, z)
uniform float u_empty_t;       // >= 0: the brick is empty and its scalar reads as this; < 0: read
#endif
#if defined ADAPTIVE && !defined CAP
uniform sampler3D u_brick_steps; // (nx, ny, nz) R32F: each brick's slab multiple m (1, 2, 4, ...)
#endif
#if defined OWNED_PLANES
flat in float v_brick;
flat in float v_steps;
#endif

#if defined CAP
uniform sampler2D u_first;     // per pixel: (sign * nearest plane index drawn there, covered)
#endif
#if defined BLOCK
uniform vec3 u_block_min;      // the block's box (box frame)
uniform vec3 u_block_max;
#endif
uniform float u_index_sign;    // -1 where the index target blends with MAX (mip), else +1

#if !defined CAP || defined BRICKS
uniform vec3 u_ray0;           // pixel rays in the box frame: ray(x, y) = u_ray0 + x u_ray_dx +
uniform vec3 u_ray_dx;         // y u_ray_dy at gl_FragCoord (x, y): orthographic, a point near
uniform vec3 u_ray_dy;         // the box centre on the ray; perspective, its direction from u_eye
#endif

in vec3 v_world;
layout(location = 0) out vec4 f_color;
#if !defined CAP
layout(location = 1) out vec4 f_index;
#endif

#if defined FILTER_CUBIC && defined SLICING_3D
// Cubic B-spline reconstruction from 8 trilinear fetches (Sigg & Hadwiger 2005, "Fast
// third-order texture filtering", GPU Gems 2 ch. 20).  Per axis, at node index x = i + a
// (i = floor(x)), s(x) = w0 c[i-1] + w1 c[i] + w2 c[i+1] + w3 c[i+2] with the cubic B-spline
// weights below (all >= 0, sum 1).  A linear fetch at i - 1 + w1 / g0 returns
// (w0 c[i-1] + w1 c[i]) / g0 with g0 = w0 + w1 (> 0: at least 1/6), and one at
// i + 1 + w3 / g1 returns (w2 c[i+1] + w3 c[i+2]) / g1 with g1 = w2 + w3, so that
// s = g0 T(i + h0) + g1 T(i + h1), h0 = w1 / g0 - 1, h1 = w3 / g1 + 1.  The tensor product
// of the three axes is 2 x 2 x 2 trilinear fetches (each a 2 x 2 x 2 blend of texels).
// Lighting differentiates this spline (cubic_gradient): no precomputed gradient texture.
// The hardware blends with its own weight precision (8 fractional bits on many GPUs and on
// llvmpipe, measured): that rounding of h0, h1 is the method's error floor (docs/filters.md).
struct Bspline {
    vec3 g0, g1, h0, h1;       // per axis: pair weights and offsets from i
};

Bspline bspline_weights(vec3 a) {
    vec3 b = 1.0 - a;
    vec3 w0 = b * b * b / 6.0;
    vec3 w1 = (3.0 * a * a * a - 6.0 * a * a + 4.0) / 6.0;
    vec3 w3 = a * a * a / 6.0;
    Bspline w;
    w.g0 = w0 + w1;
    w.g1 = 1.0 - w.g0;
    w.h0 = w1 / w.g0 - 1.0;
    w.h1 = w3 / w.g1 + 1.0;
    return w;
}

// One trilinear fetch at node index x: texel 0 is node u_coef_shift - 1.  The whole-volume
// texture (shift 0: texel 0 = pad node -1) reads (x + 1.5) / shape as before windows came in,
// bit for bit: the compiler folds the literal 1.5 into the weights' offsets (h0 = w1 / g0 - 1),
// and subtracting a uniform 0 afterwards changes no bit, where a uniform 1.5 did (6.6e-6, measured).
float coef_at(vec3 x) {
    return textureLod(u_volume, ((x + 1.5) - u_coef_shift) / u_coef_shape, 0.0).r;
}

float bspline_sum(vec3 i, Bspline w) {
    vec3 p0 = i + w.h0;
    vec3 p1 = i + w.h1;
    float z0 = w.g0.y * (w.g0.x * coef_at(vec3(p0.x, p0.y, p0.z)) + w.g1.x * coef_at(vec3(p1.x, p0.y, p0.z)))
             + w.g1.y * (w.g0.x * coef_at(vec3(p0.x, p1.y, p0.z)) + w.g1.x * coef_at(vec3(p1.x, p1.y, p0.z)));
    float z1 = w.g0.y * (w.g0.x * coef_at(vec3(p0.x, p0.y, p1.z)) + w.g1.x * coef_at(vec3(p1.x, p0.y, p1.z)))
             + w.g1.y * (w.g0.x * coef_at(vec3(p0.x, p1.y, p1.z)) + w.g1.x * coef_at(vec3(p1.x, p1.y, p1.z)));
    return w.g0.z * z0 + w.g1.z * z1;
}

vec3 cubic_index(vec3 p, out vec3 i) {  // node index clamped to the box, split into i + a
    vec3 idx = clamp((p - u_box_min) / u_spacing, vec3(0.0), u_shape - 1.0);
    i = floor(idx);
    return idx - i;
}

// Raw scalar of the cubic B-spline at p (box frame).
float cubic_value(vec3 p) {
    vec3 i;
    vec3 a = cubic_index(p, i);
    return bspline_sum(i, bspline_weights(a));
}

// Gradient of the same spline, raw units per world unit (the gradient texture's units):
// central differences of the cubic value one node apart along each axis (48 fetches), each
// end clamped to the box like every sample.  Not the spline's exact derivative (24 fetches
// with derivative weights): that one amplifies what a scan holds near the Nyquist frequency
// (the prefilter gains 3x there, the derivative more) and lit MRI showed cell-periodic
// stripes (docs/filters.md); differences one node apart respond with zero there, equal (for
// "cubic") the node central differences of the linear filter's gradient texture at the nodes,
// and are smooth (C2) in between.
vec3 cubic_gradient(vec3 p) {
    vec3 g;
    for (int k = 0; k < 3; ++k) {
        vec3 e = vec3(0.0);
        e[k] = u_spacing[k];
        g[k] = (cubic_value(p + e) - cubic_value(p - e)) / (2.0 * u_spacing[k]);
    }
    return g;
}
#endif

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
vec4 preint_shaded(float t_front, float t_back, float len, vec2 lf, vec2 lb) {
    float scale;
    vec3 q = table_coord(t_front, t_back, len, scale);
    vec4 c = from_depth(textureLod(u_table, q, 0.0), scale);
#if defined LIGHTING
    // Front and back weights split the table exactly (C = C_front + C_back, W = alpha).
    vec4 back = textureLod(u_table_back, q, 0.0) * c.a;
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

#if defined PACK
// Several slabs per fragment (Sampling.slabs_per_fragment = PACK, slicer.plan.frameplan): only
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
// interpolated v_world: bricked frames and block renders (slicer.plan.blocks) draw the cap with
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

#endif
