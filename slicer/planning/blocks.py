"""Block renders: a convex box of bricks drawn alone to a partial image, and compositing them.

GL-free (numpy).  A *block* is a box of bricks ``[b_lo, b_hi]`` (brick indices
x, y, z, inclusive) of a bricked frame (``Sampling(bricks=...)``).  A block
render draws the same frame plan (planes, spacing, tables) as the whole frame,
but only the planes of its own bricks (in the frame's visibility order) and
only the part of the entry cap whose box entry lies in the block, to a raw
float target with no background: premultiplied RGBA for "over"/"under".
Compositing the blocks' images in visibility order gives the whole bricked
frame (docs/distributed.md):

* "over"/"under": ``C = C_front + (1 - a_front) C_back`` front to back
  (associative: any grouping of consecutive blocks);
* "mip": the channel-wise maximum; "minip": the minimum over covered blocks;
* "xray": the channel-wise sum of the raw (sum t len, chord, covered) target.

Which of these a mode uses is its row's ``block`` (:data:`slicer.model.compositing.BLOCK_OPS`).

Why the image is the whole frame's: every plane fragment is drawn by the brick
holding its start whichever block that brick is in (geometrically: block renders
cut each brick's planes to its box grown by half a pixel and keep a fragment only
in the brick holding its point, ``OWNED`` in ``shaders/slab.glsl``), its segment
reads the same texture, and its point is computed from its pixel ray
(``plane_point``), so the blocks draw exactly the whole frame's plane fragments.
With several slabs per fragment the planes are ``k = 0 mod n`` and a segment
reaches ``n`` slabs: so do the window and the skipping apron.  The cap of a
pixel is drawn by the block holding its box entry (the block's faces on the
volume's boundary; neighbours' faces share their corners exactly, so the
rasteriser gives each pixel to one block).  That block is the first one the
ray meets, so the nearest plane drawn at the pixel over the whole frame is the
nearest plane the block drew there, when it drew one (read from the index
target, as in a whole frame).  Where it drew none, every plane between the
entry and the block's exit is a skipped brick's (adding nothing) or absent, and
the cap ends at the first plane of the whole volume behind the block's exit,
computed from ``u_d0``, ``u_delta`` and the ray (``block_next_plane`` in
``shaders/slab.glsl``).  With empty-space skipping the whole frame's cap may run
on to a farther plane through skipped bricks; the two caps differ only by pieces
in skipped bricks, which add exactly 0 when segments are cut at node planes
(pre-integration's default ``split="nodes"``: block and brick faces are node
planes).  Without the node split (Riemann, ``split="none"``) a cap reaching
through skipped bricks has another length: give ``skip_empty=False`` for
exact agreement there (tests: 1e-6 both ways).

Early ray termination is refused: a block cannot see the opacity of blocks in
front of it.  2D stacks, clipping and an eye inside the volume are refused as
for bricks.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from preint.errors import InputError

from slicer.model.compositing import BLOCK_OPS, ModeView, mode
from slicer.model.frame import BrickInfo
from slicer.model.options import check_brick_size
from slicer.planning.adaptive import ownership
from slicer.planning.brick_geometry import segment_apron
from slicer.planning.bricks import box_bricks, brick_columns, brick_grid, skip_mask
from slicer.planning.frameplan import box_view
from slicer.planning.proxy import box_triangles

__all__ = ["Block", "split_blocks", "ordered_blocks", "block_order", "block_box", "block_cap", "plan_block",
           "composite", "over", "COMPOSITE_MODES", "COMBINE"]

#: The compositing modes whose block images combine exactly, and how (a live view of the rows).
COMPOSITE_MODES = ModeView(lambda row: BLOCK_OPS[row.block], keep=lambda row: row.block is not None)


@dataclass(frozen=True)
class Block:
    """A box of bricks: first and last brick index along x, y, z (inclusive)."""

    lo: tuple
    hi: tuple

    def __post_init__(self):
        object.__setattr__(self, "lo", tuple(int(v) for v in self.lo))
        object.__setattr__(self, "hi", tuple(int(v) for v in self.hi))


def split_blocks(counts, splits):
    """Blocks cutting a brick grid of ``counts`` (x, y, z) into ``splits`` (x, y, z) parts per axis.

    Parts along an axis differ by at most one brick; ``splits`` larger than the
    count are reduced to it.  Returns a list of :class:`Block` (x fastest).
    """
    edges = []
    for n, k in zip(counts, splits):
        k = max(1, min(int(k), int(n)))
        cut = np.linspace(0, n, k + 1).round().astype(int)
        edges.append([(int(a), int(b) - 1) for a, b in zip(cut[:-1], cut[1:])])
    return [Block((x[0], y[0], z[0]), (x[1], y[1], z[1]))
            for z in edges[2] for y in edges[1] for x in edges[0]]


def check_block(block, grid):
    """``block`` as a :class:`Block` inside ``grid``, else :class:`InputError`."""
    try:
        b = block if isinstance(block, Block) else Block(*block)
        ok = len(b.lo) == 3 and len(b.hi) == 3
    except (TypeError, ValueError):
        ok = False
    if not ok or any(not 0 <= lo <= hi < n for lo, hi, n in zip(b.lo, b.hi, grid.counts)):
        raise InputError(f"block={block!r} must be (b_lo, b_hi), first and last brick index (x, y, z) "
                         f"with 0 <= b_lo <= b_hi < {tuple(grid.counts)} (the brick grid); see "
                         "slicer.planning.blocks.split_blocks")
    return b


def block_box(volume, grid, block):
    """``(box_min, box_max)`` of a block in the box frame; faces on the volume's boundary are its."""
    inside = box_bricks(grid, (block.lo, block.hi))
    lo = grid.box_min[inside].min(axis=0)
    hi = grid.box_max[inside].max(axis=0)
    last = grid.node_hi[inside].max(axis=0) >= np.asarray(volume.shape_xyz) - 1
    first = grid.node_lo[inside].min(axis=0) == 0
    return np.where(first, volume.box_min, lo), np.where(last, volume.box_max, hi)


def block_cap(volume, box_min, box_max):
    """The block's faces that lie on the volume's boundary, as triangles ``(V, 3)`` float32.

    Faces in the order of :func:`slicer.planning.proxy.box_triangles` (6 vertices each),
    kept where the block's side is the volume's; culling keeps the front ones.
    """
    tris = box_triangles(box_min, box_max).reshape(6, 6, 3)
    on = [box_min[0] == volume.box_min[0], box_max[0] == volume.box_max[0],
          box_min[1] == volume.box_min[1], box_max[1] == volume.box_max[1],
          box_min[2] == volume.box_min[2], box_max[2] == volume.box_max[2]]
    return np.ascontiguousarray(tris[np.asarray(on, bool)].reshape(-1, 3))


def block_order(blocks, boxes, view, projection):
    """Indices of ``blocks`` (a grid of boxes, :func:`split_blocks`) front to back.

    ``boxes``: each block's ``(box_min, box_max)`` (:func:`block_box`); ``view``:
    the frame's :class:`slicer.planning.frameplan.BoxView`.  The blocks' grid is
    rectilinear but not equal, so integer keys are used: along any ray each
    block index moves monotonically in the sign of the view direction
    (orthographic) or away from the eye's block (perspective; the eye is outside
    the volume), so ``sum_i sign(r_i) j_i`` (resp. ``sum_i |j_i - e_i|``) over
    block indices ``j`` strictly increases from a block to the next the ray enters.
    """
    index = np.zeros((len(blocks), 3))
    eye = np.zeros(3)
    for a in range(3):
        lows = sorted({(b.lo[a], float(box[0][a])) for b, box in zip(blocks, boxes)})
        firsts = [lo for lo, _ in lows]
        index[:, a] = [firsts.index(b.lo[a]) for b in blocks]
        eye[a] = np.searchsorted([v for _, v in lows], float(view.eye[a]), side="right") - 1
    if projection == "orthographic":
        key = index @ np.sign(np.asarray(view.view_direction, np.float64))
    else:
        key = np.abs(index - eye).sum(axis=1)
    return np.argsort(key, kind="stable")


def plan_block(cache, volume, fp, sampling, value_range, visible, block):
    """``(FramePlan, BrickInfo, cap uniforms, window)``: ``fp`` cut to the bricks of ``block`` and its cap.

    ``visible``: ``(extinction, coefficients)``, the TF's sampled extinction (or None) and,
    for a cubic frame, the B-spline coefficients (an array or a lazy
    :class:`slicer.gl.streaming.CoefficientArray`) whose ranges over the apron plus one node
    bound the spline (as :func:`slicer.planning.bricks.plan_bricks`), else None.
    Brick ranges are found for the block's bricks only (reading its nodes and
    apron); the cap is the block's faces on the volume's boundary; ``window``
    ``(lo, hi)`` are the nodes (x, y, z, inclusive) its segments can read: the
    block's widened by the apron, clamped to the volume (a cubic window adds the
    spline's support, :func:`slicer.gl.streaming.coefficient_nodes`).
    """
    if fp.clipped:
        raise InputError("block renders do not combine with a crop box, clip planes or an eye inside "
                         "the volume (as bricks); drop the clipping")
    grid = cache.grid(volume, fp.resolved.bricks)
    block = check_block(block, grid)
    box = (block.lo, block.hi)
    # A segment spans the slabs per fragment (the cap: to the next plane drawn).
    apron = segment_apron(fp.full_slab, volume.spacing, slabs=fp.slabs_per_fragment, jitter=sampling.jitter)
    extinction, coefficients = visible
    ranges_apron = apron if coefficients is None else tuple(a + 1 for a in apron)
    raw_min, raw_max, ranges_ms = cache.ranges(volume, grid, ranges_apron, coefficients, box=box)
    inside = box_bricks(grid, box)
    t0 = time.perf_counter()
    empty, rule = skip_mask(np.where(inside, raw_min, 0.0), np.where(inside, raw_max, 0.0),
                            sampling, value_range, extinction)
    update_ms = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    # Geometric plane ownership: a block draws exactly the planes whose points lie in it (the
    # rasteriser could give a plane a hair inside the block, at a brick face, to the brick
    # behind, and the cap would count it twice).
    owned = ownership(fp, volume, np.full(grid.n, fp.slabs_per_fragment, np.int64))
    vertices, first, count, order = cache.geometry(grid, fp, back_to_front=sampling.mode.back_to_front,
                                                   adaptive=owned)
    kept = (inside & ~empty)[order]
    f, c = first[kept], count[kept]
    idx = np.repeat(f - (np.cumsum(c) - c), c) + np.arange(int(c.sum()))
    planes = vertices[idx]
    geometry_ms = 1e3 * (time.perf_counter() - t0)
    info = BrickInfo(size=grid.size, grid=grid.counts, total=grid.n, drawn=int(kept.sum()),
                     skipped=int((inside & empty).sum()), skip_rule=rule, apron=apron,
                     update_ms=update_ms, ranges_ms=ranges_ms, geometry_ms=geometry_ms)
    box_min, box_max = block_box(volume, grid, block)
    cap = brick_columns(block_cap(volume, box_min, box_max))
    fp = replace(fp, vertices=np.concatenate([cap, planes]), n_cap=len(cap), n_planes=len(planes))
    shape = np.asarray(volume.shape_xyz)
    window = (np.maximum(grid.node_lo[inside].min(axis=0) - np.asarray(apron), 0),
              np.minimum(grid.node_hi[inside].max(axis=0) + np.asarray(apron), shape - 1))
    return fp, info, {"u_block_min": box_min, "u_block_max": box_max, "u_brick_counts": grid.counts,
                      "u_brick_cells": float(grid.size)}, window


def over(front, back):
    """Premultiplied "over": ``front + (1 - alpha_front) back`` (arrays ``(..., 4)``)."""
    return front + (1.0 - front[..., 3:4]) * back


def _covered_min(front, back):
    """Uncovered pixels hold the clear value (1, 1, 1, 0): min of colours, max of coverage."""
    return np.concatenate([np.minimum(front[..., :3], back[..., :3]),
                           np.maximum(front[..., 3:], back[..., 3:])], axis=-1)


#: The block operations of :data:`slicer.model.compositing.BLOCK_OPS`.
COMBINE = {"over": over, "max": np.maximum, "min": _covered_min, "sum": np.add}


def composite(images, compositing):
    """Combine block images given front to back (raw targets, ``(H, W, 4)`` each) into one raw image.

    Float64 accumulation, float32 result; see :data:`COMPOSITE_MODES`.  Any
    grouping of consecutive images gives the same result to rounding.
    """
    if compositing not in COMPOSITE_MODES:
        raise InputError(f"compositing={compositing!r} has no block compositing; use one of "
                         f"{', '.join(COMPOSITE_MODES)}")
    images = [np.asarray(im, np.float64) for im in images]
    if not images:
        raise InputError("no block images to composite; give at least one block")
    combine = COMBINE[mode(compositing).block]
    out = images[0].copy()
    for im in images[1:]:
        out = combine(out, im)
    return out.astype(np.float32)


def ordered_blocks(volume, camera, bricks, splits):
    """The blocks of ``splits`` (x, y, z) parts of ``volume``'s grid of ``bricks``-cell bricks, front to back.

    GL-free: what a client needs to hand out block renders of a frame and
    composite them (``slicer.engine.distributed``).
    """
    splits = tuple(int(k) for k in splits)
    if len(splits) != 3 or min(splits) < 1:
        raise InputError(f"blocks={splits!r} must be three whole numbers >= 1: the parts the brick grid "
                         "is cut into along x, y and z")
    grid = brick_grid(volume, check_brick_size(bricks))
    blocks = split_blocks(grid.counts, splits)
    boxes = [block_box(volume, grid, b) for b in blocks]
    order = block_order(blocks, boxes, box_view(volume, camera), camera.projection)
    return [blocks[i] for i in order]
