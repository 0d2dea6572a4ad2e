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
//   BRICKS                         planes cut into bricks (slicer.planning.bricks): "xray" counts the
//                                  whole chord in the cap, as bricks skipped as empty draw none
//   BLOCK                          (CAP, with BRICKS) a block render (slicer.planning.blocks): the cap is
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
//                                  box, clip planes, near plane; slicer.planning.clipping): segments end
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
//   ADAPTIVE, ADAPTIVE_MAX n       (planes, with BRICKS) adaptive per-brick spacing (slicer.planning.adaptive):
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
//   TABLE_2D_FULL                  (PREINT, orthographic) full slabs read u_table_full, the 2D
//                                  table at the frame's one full-slab length; cut segments the
//                                  3D table's length axis (preint_shaded)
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

#include "slab/vertex.glsl"     // the vertex stage: box-frame position, brick id and slab multiple

#elif defined FRAGMENT_SHADER

#include "slab/uniforms.glsl"   // the fragment stage's uniforms, inputs and outputs

#include "slab/cubic.glsl"      // FILTER_CUBIC: the B-spline value and gradient from 8 trilinear fetches

#include "slab/fetch.glsl"      // value_at: the scalar at a point (texture, texel-exact, 2D stack)

#include "slab/region.glsl"     // region_exit: the box, cut by the clip half-spaces

#include "slab/shade.glsl"      // LIGHTING: gradient_at, shade_at (Blinn-Phong factors)

#include "slab/table.glsl"      // MODE_PREINT: the pre-integration table lookups, preint_segment

#include "slab/integrate.glsl"  // one segment's colour: iso hits, node-split pieces, Riemann, X-ray

#include "slab/pack.glsl"       // PACK: several slabs per fragment (slab_cuts, packed_color)

#include "slab/segment.glsl"    // segment_cut: where a segment starts, ends and splits

#include "slab/point.glsl"      // the fragment's pixel ray, its point and owning brick, adaptive steps

#include "slab/main.glsl"       // the fragment stage's main()

#endif
