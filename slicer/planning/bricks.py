"""Bricks: the volume split on node planes, their visibility order, ranges and slice polygons.

GL-free (numpy).  A brick of edge ``b`` cells covers nodes ``[i0, i0 + b]``
along each axis (the last one fewer), so neighbouring bricks share their face
nodes and trilinear reconstruction, which only reads the one texture, is the
unbricked one everywhere.

Segments are the unbricked ones (docs/bricks.md): a plane fragment's segment
starts at its plane and ends at the next plane (or the box exit), also when
that lies in the next brick; the brick that *rasterises* the fragment (the one
holding its start) draws it.  Brick faces therefore cut no segment, every
pixel composites the same segments in the same depth order as without bricks
(bricks are drawn in a visibility order, their planes sorted inside each), and
the cap (the box's entry) stays one pass drawn after the planes, reading the
nearest plane drawn at its pixel as before.  A segment reaches at most
``reach`` = one full slab (two with jitter) beyond the brick that draws it,
which is why a brick's scalar range for empty-space skipping is taken over its
nodes widened by an *apron* of ``ceil(reach / spacing) + 1`` nodes
(:func:`brick_ranges`): a skipped brick's segments provably add nothing, and
a cap that then ends at a plane farther in runs through skipped segments
only, so it adds nothing either (docs/bricks.md).

Clipping (crop box, clip planes, the near plane with the eye inside): each brick's slice
polygons are cut by the half-spaces the unbricked frame cut its polygons by
(``FramePlan.polygon_cut``), bricks wholly outside one of them draw nothing, and the
segments and the cap follow the region in the shader as unbricked.  Bricked "mip" and
"minip" are drawn by bound instead of by visibility (:mod:`slicer.gl.boundskip`).

Visibility order of a grid of equal boxes (:func:`visibility_order`):
orthographic, by ``dot(centre, view direction)``; perspective, by the L1
distance ``sum_i |centre_i - eye_i|``.  Along any ray each cell index moves
monotonically away from the eye's cell, so each term of either key never
decreases from a brick to the next one the ray enters: sorted keys are a
valid front-to-back order (reverse it for back to front).
"""
from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from slicer.model.frame import BrickInfo
from slicer.model.options import DEFAULT_BRICK
from slicer.planning.adaptive import adaptive_slices, frame_steps, step_histogram
from slicer.planning.brick_geometry import apron_nodes, brick_polygons, bricks_outside, segment_apron
from slicer.planning.proxy import CORNER_BITS

__all__ = ["BrickGrid", "brick_grid", "brick_ranges", "box_bricks", "box_ranges", "empty_bricks", "visibility_order",
           "brick_slices", "BrickCache", "BrickPlan", "plan_bricks", "apron_nodes", "segment_apron",
           "brick_columns", "DEFAULT_BRICK",
           "GEOMETRY_CACHE_SIZE", "bound_groups", "BOUND_GROUPS"]

#: Views' brick geometries kept (both orders of a view, a few brick sizes).
GEOMETRY_CACHE_SIZE = 4
#: Groups (mark passes + 1) a bricked MIP/MinIP frame is drawn in (bench_bricks measures it).
BOUND_GROUPS = 16


@dataclass(frozen=True)
class BrickGrid:
    """Bricks of ``size`` cells over a volume of ``shape_xyz`` nodes (box frame).

    Attributes
    ----------
    size : int
    counts : (3,) int
        Bricks per axis (x, y, z).
    node_lo, node_hi : (B, 3) int
        First and last node of each brick (inclusive; neighbours share faces).
    box_min, box_max : (B, 3) float64
        Brick boxes in the box frame.
    """

    size: int
    counts: tuple
    node_lo: np.ndarray
    node_hi: np.ndarray
    box_min: np.ndarray
    box_max: np.ndarray

    @property
    def n(self) -> int:
        return len(self.node_lo)


def brick_grid(volume, size) -> BrickGrid:
    """The grid of bricks of ``size`` cells (``size >= 2``) over ``volume``; brick ``b = ix + nx (iy + ny iz)``."""
    shape = np.asarray(volume.shape_xyz)
    starts = [np.arange(0, max(n - 1, 1), size) for n in shape]
    counts = tuple(len(s) for s in starts)
    iz, iy, ix = np.meshgrid(*(np.arange(c) for c in counts[::-1]), indexing="ij")
    idx = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)
    lo = np.stack([starts[a][idx[:, a]] for a in range(3)], axis=1)
    hi = np.minimum(lo + size, shape - 1)
    spacing = np.asarray(volume.spacing, np.float64)
    return BrickGrid(size=int(size), counts=counts, node_lo=lo, node_hi=hi,
                     box_min=volume.box_min + lo * spacing, box_max=volume.box_min + hi * spacing)


def _window_reduce(arr, axis, lo, hi, op):
    """``op`` over ``arr[..., lo[j]:hi[j]+1, ...]`` along ``axis`` for each window j (stacked there)."""
    parts = []
    for a, b in zip(lo, hi):
        index = [slice(None)] * arr.ndim
        index[axis] = slice(int(a), int(b) + 1)
        parts.append(op(arr[tuple(index)], axis=axis, keepdims=True))
    return np.concatenate(parts, axis=axis)


def _axis_windows(grid, axis_xyz, apron, n):
    starts = np.unique(grid.node_lo[:, axis_xyz])
    ends = np.unique(grid.node_hi[:, axis_xyz])
    return np.maximum(starts - apron[axis_xyz], 0), np.minimum(ends + apron[axis_xyz], n - 1)


def brick_ranges(data, grid, apron):
    """Raw ``(min, max)`` of each brick's nodes widened by ``apron`` nodes per axis, ``(B,)`` each.

    Parameters
    ----------
    data : (nz, ny, nx) ndarray or lazy array
        Anything read as ``data[z0:z1, :, :]`` (memory maps, :class:`slicer.model.lazy.LazyArray`).
    grid : BrickGrid
    apron : (3,) int
        Extra nodes on each side along x, y, z (clamped to the volume).

    Separable: the min over a box is the min along x of the min along y of the
    min along z, each over per-brick windows.  The data are read once, one z
    window of slices at a time (min and max of the same slab), so a memory-mapped
    or lazy volume is streamed, never held whole; the rest works on the reduced planes.
    """
    nz, ny, nx = data.shape
    z_lo, z_hi = _axis_windows(grid, 2, apron, nz)
    mins, maxs = [], []
    for a, b in zip(z_lo, z_hi):
        slab = np.asarray(data[int(a):int(b) + 1, :, :])
        mins.append(slab.min(axis=0, keepdims=True))
        maxs.append(slab.max(axis=0, keepdims=True))
    out = []
    for arr, op in ((np.concatenate(mins), np.min), (np.concatenate(maxs), np.max)):
        for axis_xyz, axis_arr, n in ((1, 1, ny), (0, 2, nx)):
            lo, hi = _axis_windows(grid, axis_xyz, apron, n)
            arr = _window_reduce(arr, axis_arr, lo, hi, op)
        # arr[iz, iy, ix] -> brick b = ix + nx (iy + ny iz)
        out.append(np.asarray(arr, np.float64).ravel())
    return out[0], out[1]


def box_bricks(grid, box):
    """``(B,)`` bool: the bricks of the box ``(b_lo, b_hi)`` of brick indices (x, y, z, inclusive)."""
    counts = np.asarray(grid.counts)
    b = np.arange(grid.n)
    idx = np.stack([b % counts[0], b // counts[0] % counts[1], b // (counts[0] * counts[1])], axis=1)
    return np.all((idx >= np.asarray(box[0])) & (idx <= np.asarray(box[1])), axis=1)


def box_ranges(data, grid, apron, box):
    """:func:`brick_ranges` of the bricks in ``box`` only, reading their nodes plus ``apron``.

    Returns ``(min, max)``, ``(B,)`` each, NaN outside the box.  The window read
    is the box's nodes widened by the apron and clamped to the volume, so every
    brick's range is the one :func:`brick_ranges` finds over the whole volume.
    """
    inside = box_bricks(grid, box)
    shape = np.asarray(data.shape[::-1])                                  # x, y, z
    lo = np.maximum(grid.node_lo[inside].min(axis=0) - np.asarray(apron), 0)
    hi = np.minimum(grid.node_hi[inside].max(axis=0) + np.asarray(apron), shape - 1)
    window = np.asarray(data[lo[2]:hi[2] + 1, lo[1]:hi[1] + 1, lo[0]:hi[0] + 1])
    counts = tuple(int(c) for c in np.asarray(box[1]) - np.asarray(box[0]) + 1)
    local = BrickGrid(size=grid.size, counts=counts, node_lo=grid.node_lo[inside] - lo,
                      node_hi=grid.node_hi[inside] - lo, box_min=grid.box_min[inside],
                      box_max=grid.box_max[inside])
    raw_min, raw_max = brick_ranges(window, local, apron)
    out_min, out_max = np.full(grid.n, np.nan), np.full(grid.n, np.nan)
    out_min[inside], out_max[inside] = raw_min, raw_max
    return out_min, out_max


def empty_bricks(raw_min, raw_max, value_range, extinction):
    """True for bricks whose scalars map to zero extinction (table/TF lookups read only zeros).

    Parameters
    ----------
    raw_min, raw_max : (B,) float64
        Brick ranges (:func:`brick_ranges`).
    value_range : (lo, hi)
        The scalars the TF spans (``t = clamp((v - lo) / (hi - lo), 0, 1)``).
    extinction : (n,) float64
        The TF's extinction samples (what the table or TF texture was made from).

    A lookup at ``t`` interpolates samples ``floor(t (n-1))`` and ``ceil(t (n-1))``:
    the brick is empty when the prefix sum of extinction over those indices is
    flat (``O(B)``, no loop over samples).
    """
    lo, hi = value_range
    n = len(extinction)
    t0 = np.clip((raw_min - lo) / (hi - lo), 0.0, 1.0) * (n - 1)
    t1 = np.clip((raw_max - lo) / (hi - lo), 0.0, 1.0) * (n - 1)
    j0 = np.clip(np.floor(t0).astype(np.int64), 0, n - 1)
    j1 = np.clip(np.ceil(t1).astype(np.int64), 0, n - 1)
    positive = np.concatenate([[0], np.cumsum(np.asarray(extinction) > 0)])
    return positive[j1 + 1] - positive[j0] == 0


def visibility_order(grid, view, projection):
    """Brick indices front to back (see the module docstring); ties keep index order."""
    centre = 0.5 * (grid.box_min + grid.box_max)
    if projection == "orthographic":
        key = centre @ np.asarray(view.view_direction, np.float64)
    else:
        key = np.abs(centre - np.asarray(view.eye, np.float64)).sum(axis=1)
    return np.argsort(key, kind="stable")


def brick_slices(grid, order, fp, *, back_to_front, chunk=4096):
    """Triangles of every brick's slice polygons, bricks in ``order``, planes sorted inside each.

    Returns
    -------
    vertices : (V, 3) float32
    first, count : (len(order),) int
        Vertex range of each brick in ``vertices`` (in ``order``'s order).
    """
    normal = np.asarray(fp.normal, np.float64)
    d_b = np.stack([grid.box_min, grid.box_max], axis=1)                        # (B, 2, 3)
    corners_d = np.einsum("bci,i->bc", np.where(CORNER_BITS[None], d_b[:, 1:2], d_b[:, 0:1]), normal)
    # A brick owns the planes with d_min <= d < d_max: a plane lying in a face shared by two
    # bricks (axis-aligned views) is drawn once, by the brick behind it; the far layer keeps
    # d = d_max (the box's own back face).
    d_min, d_max = corners_d.min(axis=1), corners_d.max(axis=1)
    far = d_max >= d_max.max() - 1e-9 * fp.delta
    k0 = np.clip(np.ceil((d_min - fp.d0) / fp.delta - 1e-9), 0, fp.planes)
    k1 = np.where(far, np.floor((d_max - fp.d0) / fp.delta + 1e-9),
                  np.ceil((d_max - fp.d0) / fp.delta - 1e-9) - 1)
    k1 = np.clip(k1, -1, fp.planes - 1)
    # Packed frames (fp.slabs_per_fragment = m) draw the planes k = 0 mod m only.
    m = getattr(fp, "slabs_per_fragment", 1)
    k0, k1 = -(-k0 // m) * m, (k1 // m) * m
    cut = getattr(fp, "polygon_cut", None)
    n_k = np.where(bricks_outside(grid, cut), 0, np.maximum((k1 - k0) // m + 1, 0)).astype(np.int64)[order]
    brick_of = np.repeat(order, n_k)
    step = m * (np.arange(n_k.sum()) - np.repeat(np.cumsum(n_k) - n_k, n_k))
    k = np.where(back_to_front, k1[brick_of] - step, k0[brick_of] + step)
    depths = fp.d0 + fp.delta * k
    vertices, per_poly = brick_polygons(grid.box_min, grid.box_max, brick_of, depths, fp, chunk=chunk)
    count = np.bincount(np.repeat(np.arange(len(order)), n_k), weights=per_poly,
                        minlength=len(order)).astype(np.int64)
    return vertices, np.cumsum(count) - count, count


class BrickCache:
    """A renderer's brick state between frames: grids, ranges per data array, geometry per view."""

    def __init__(self):
        self._data = None
        self._ranges = {}
        self._grids = {}
        self._geometry = OrderedDict()  # key -> (vertices, first, count, order), LRU

    def grid(self, volume, size):
        self._same(volume.data)
        key = (size, volume.shape_xyz, tuple(volume.spacing))
        if key not in self._grids:
            self._grids[key] = brick_grid(volume, size)
        return self._grids[key]

    def ranges(self, volume, grid, apron, coefficients=None, *, box=None):
        """``(min, max, ms)``: brick ranges with ``apron`` (cached per data array; ms 0 when cached).

        ``coefficients``: B-spline coefficients of the data (a cubic frame), whose ranges are
        taken instead (cached per coefficient array too).  ``box``: ``(b_lo, b_hi)`` brick
        indices (x, y, z, inclusive): only those bricks' ranges, reading only their nodes and
        apron (:func:`box_ranges`).
        """
        self._same(volume.data)
        key = (grid.size, tuple(apron), coefficients is None, box)
        # The entry holds its source, so new coefficients (another filter) are never mistaken.
        if key not in self._ranges or self._ranges[key][3] is not coefficients:
            t0 = time.perf_counter()
            data = volume.data if coefficients is None else coefficients
            lo, hi = (brick_ranges(data, grid, apron) if box is None
                      else box_ranges(data, grid, apron, box))
            self._ranges[key] = (lo, hi, 1e3 * (time.perf_counter() - t0), coefficients)
            return self._ranges[key][:3]
        lo, hi, _, _ = self._ranges[key]
        return lo, hi, 0.0

    def geometry(self, grid, fp, *, back_to_front, order=None, only=None, adaptive=None):
        """``(vertices, first, count, order)`` of every brick for this frame's planes (LRU cached).

        ``order``: the bricks' drawing order (default: visibility, back to front or front to back).
        ``only``: a ``(B,)`` bool mask of the bricks to cut (the others are left out of
        ``order``); streamed frames of large grids cut only the bricks they draw.
        ``adaptive``: ``(steps, expand, box)`` of an adaptive frame
        (:func:`slicer.planning.adaptive.adaptive_slices`: vertices ``(V, 5)``, brick id and step last).
        """
        cut = fp.polygon_cut
        mask = None if only is None else hashlib.blake2b(np.packbits(only).tobytes()).hexdigest()
        key = (grid.size, grid.counts, tuple(fp.normal), fp.d0, fp.delta, fp.planes, fp.slabs_per_fragment,
               fp.projection,
               tuple(np.asarray(fp.view.eye, np.float64)), back_to_front,
               None if cut is None else np.asarray(cut, np.float64).tobytes(),
               None if order is None else np.asarray(order).tobytes(), mask,
               None if adaptive is None else (np.asarray(adaptive[0]).tobytes(), adaptive[1]))
        if key in self._geometry:
            self._geometry.move_to_end(key)
            return self._geometry[key]
        if order is None:
            order = visibility_order(grid, fp.view, fp.projection)
            if back_to_front:
                order = order[::-1]
        if only is not None:
            order = order[np.asarray(only, bool)[order]]
        if adaptive is None:
            self._geometry[key] = brick_slices(grid, order, fp, back_to_front=back_to_front) + (order,)
        else:
            steps, expand, box = adaptive
            self._geometry[key] = adaptive_slices(grid, order, fp, steps, expand=expand, box=box,
                                                  back_to_front=back_to_front) + (order,)
        while len(self._geometry) > GEOMETRY_CACHE_SIZE:
            self._geometry.popitem(last=False)
        return self._geometry[key]

    def _same(self, data):
        if self._data is not data:
            self._data, self._ranges, self._grids, self._geometry = data, {}, {}, OrderedDict()


def brick_columns(cap):
    """Cap vertices ``(V, 3)`` padded to the planes' ``(V, 5)`` (brick id and step, unused by the cap)."""
    return np.column_stack([cap, np.zeros((len(cap), 2), np.float32)]).astype(np.float32)


def skip_mask(raw_min, raw_max, sampling, value_range, extinction, *, iso=None):
    """``(empty (B,) bool, rule)``: the bricks that add nothing to this frame, and the rule used.

    The rule is the compositing mode's row's ``skip`` (:data:`slicer.model.compositing.SKIP_RULES`).
    ``iso``: the iso values (raw units) of an "iso" frame.  A segment has a hit on ``v`` only
    where one end is below ``v`` and the other not, so a brick (apron included) whose range
    has no ``raw_min < v <= raw_max`` has none.
    """
    lo, hi = value_range
    n = len(raw_min)
    rule = sampling.mode.skip
    if not sampling.skip_empty:
        return np.zeros(n, bool), "off (skip_empty=False)"
    if rule is None:
        return np.zeros(n, bool), f"off (compositing {sampling.compositing!r} has no empty-brick rule)"
    if rule == "iso":
        if iso is None:
            return np.zeros(n, bool), "off (no iso values given)"
        v = np.asarray(iso, np.float64)[None, :]
        crossed = (raw_min[:, None] < v) & (v <= raw_max[:, None])
        return ~crossed.any(axis=1), "no iso value in the range"
    if rule == "extinction":
        if extinction is None:
            return np.zeros(n, bool), "off (a given table=)"
        return empty_bricks(raw_min, raw_max, value_range, extinction), "zero extinction"
    if rule == "top":
        return raw_min >= hi, "minimum at the range's top"
    return raw_max <= lo, "maximum at the range's bottom"


@dataclass(frozen=True)
class BrickPlan:
    """A bricked frame's plan (:func:`plan_bricks`), which the renderer passes on.

    Attributes
    ----------
    fp : slicer.planning.frameplan.FramePlan
        The frame plan with the bricks' plane vertices (the cap kept), bound groups and
        adaptive steps.
    info : slicer.model.frame.BrickInfo
    grid : BrickGrid
    order, counts : (K,) int
        The drawn bricks in drawing order and their plane vertex counts: streamed frames
        draw them one by one (:class:`slicer.gl.streaming.StreamDraw`).
    empty : (B,) bool
        The bricks skipped as empty (never read or uploaded).
    """

    fp: object
    info: BrickInfo
    grid: BrickGrid
    order: np.ndarray
    counts: np.ndarray
    empty: np.ndarray


def plan_bricks(cache, volume, fp, sampling, value_range, visible, *, coefficients=None,
                kept_only=False) -> BrickPlan:
    """The :class:`BrickPlan` of ``fp``: its planes cut into bricks of ``fp.resolved.bricks``, empty ones dropped.

    ``visible`` is ``(extinction, iso)``, what makes a brick visible: the TF's
    sampled extinction (over/under; None with a given table) and the iso values
    of an "iso" frame (raw units; else None); adaptive frames add
    ``(samples, steps)``: the TF's sampled ``(colours, extinction)`` and forced per-brick
    steps or None (:func:`slicer.planning.adaptive.frame_steps`); the cap
    (``fp.vertices[:fp.n_cap]``) is kept as it is.
    ``coefficients`` (a cubic frame, (nz, ny, nx)): the B-spline is a convex combination of
    the coefficients of the 4 nodes around a point per axis, so the skipping ranges are the
    coefficients' over the apron plus one node (they overshoot the data's range).
    ``kept_only``: cut only the bricks drawn (streamed frames: large grids), the geometry
    cached per empty set rather than per view.
    """
    grid = cache.grid(volume, fp.resolved.bricks)
    steps, adaptive, reach, steps_ms = frame_steps(cache, grid, fp, sampling, value_range, visible, volume)
    # A segment spans `reach` slabs (adaptive) or the slabs per fragment (packed).
    apron = segment_apron(fp.full_slab, volume.spacing, slabs=reach * fp.slabs_per_fragment,
                          jitter=sampling.jitter)
    if coefficients is not None:
        apron = tuple(a + 1 for a in apron)
    raw_min, raw_max, ranges_ms = cache.ranges(volume, grid, apron, coefficients)
    t0 = time.perf_counter()
    extinction, iso = visible[:2]
    empty, rule = skip_mask(raw_min, raw_max, sampling, value_range, extinction, iso=iso)
    update_ms = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    # Streamed frames draw bricks in visibility order one window at a time: no bound groups.
    bound = None if kept_only else bound_order(raw_min, raw_max, sampling, value_range)
    vertices, first, count, order = cache.geometry(grid, fp, back_to_front=sampling.mode.back_to_front,
                                                   order=None if bound is None else bound[0],
                                                   only=~empty if kept_only else None, adaptive=adaptive)
    kept = ~empty[order]
    outside = bricks_outside(grid, fp.polygon_cut)
    f, c = first[kept], count[kept]
    idx = np.repeat(f - (np.cumsum(c) - c), c) + np.arange(int(c.sum()))
    planes = vertices[idx]
    groups = () if bound is None else bound_groups(c, bound[1][order][kept])
    geometry_ms = 1e3 * (time.perf_counter() - t0)
    if groups:
        rule += f"; by bound against the running result ({len(groups)} groups)"
    drawn = ~empty & ~outside
    info = BrickInfo(size=grid.size, grid=grid.counts, total=grid.n, drawn=int(drawn.sum()),
                     skipped=int(empty.sum()), skip_rule=rule, apron=apron, update_ms=update_ms,
                     ranges_ms=ranges_ms, geometry_ms=geometry_ms, outside=int((outside & ~empty).sum()),
                     groups=len(groups), steps=None if steps is None else step_histogram(steps, drawn),
                     steps_ms=steps_ms)
    cap = fp.vertices[:fp.n_cap] if steps is None else brick_columns(fp.vertices[:fp.n_cap])
    fp = replace(fp, vertices=np.concatenate([cap, planes]), n_planes=len(planes),
                 plane_groups=groups, brick_steps=steps)
    return BrickPlan(fp=fp, info=info, grid=grid, order=order[kept], counts=c, empty=empty)


def bound_order(raw_min, raw_max, sampling, value_range):
    """``(order, bound)`` for bound skipping (bricked "mip"/"minip" with ``skip_empty``), else None.

    ``bound``: per brick, the largest (the row's bound "max": "mip") or smallest ("min":
    "minip") normalised scalar its segments read; ``order`` sorts it loosest first
    (:mod:`slicer.gl.boundskip`).
    """
    kind = sampling.mode.bound
    if not sampling.skip_empty or kind is None:
        return None
    lo, hi = value_range
    if kind == "max":
        bound = np.clip((raw_max - lo) / (hi - lo), 0.0, 1.0)
        return np.argsort(-bound, kind="stable"), bound
    bound = np.clip((raw_min - lo) / (hi - lo), 0.0, 1.0)
    return np.argsort(bound, kind="stable"), bound


def bound_groups(count, bound, *, groups=BOUND_GROUPS):
    """``((first, count, bound), ...)``: consecutive bricks in about ``groups`` parts of equal vertex count.

    Parameters
    ----------
    count : (B,) int
        Vertices of each brick, in drawing order (bricks sorted by bound).
    bound : (B,) float
        Each brick's bound; a group's bound is its first brick's (the loosest, by the sort).
    """
    count = np.asarray(count, np.int64)
    ends = np.cumsum(count)
    total = int(ends[-1]) if len(ends) else 0
    if total == 0:
        return ()
    # A group ends at the first brick whose end passes its share of the vertices.
    cuts = np.unique(np.searchsorted(ends, total * np.arange(1, groups + 1) / groups, side="left"))
    out, start_brick = [], 0
    for last in cuts:
        first_v = int(ends[start_brick] - count[start_brick])
        n = int(ends[last]) - first_v
        if n > 0:
            out.append((first_v, n, float(bound[start_brick])))
        start_brick = last + 1
        if start_brick >= len(count):
            break
    return tuple(out)
