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
#if defined TABLE_2D_FULL
uniform sampler2D u_table_full; // the table at the one full-slab length u_full_len (n, n)
uniform float u_full_len;
#endif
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
#if defined TABLE_2D_FULL
uniform sampler2D u_table_full_back; // the same at u_full_len, the layout of u_table_full
#endif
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
