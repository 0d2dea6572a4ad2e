"""Adaptive per-brick slab spacing: the spacing rule and the plane geometry (numpy, no GL).

``Sampling(adaptive=tol, adaptive_max=M, bricks=N)``.  The planes stay the global ones,
``dot(normal, p) = d0 + k Δ``; brick ``b`` has a slab multiple ``m_b`` in ``{1, 2, 4, ..., M}``
and draws only its planes ``k ≡ 0 (mod m_b)``.  Which plane fragments exist is decided
*analytically*, the same way in every fragment (``shaders/slab.glsl``, ``ADAPTIVE``):

* plane ``k`` is drawn at pixel ``x`` iff its point ``P(x, k)`` (``plane_point``: from the
  pixel ray and the plane equation, bit for bit the same in every fragment) lies in the
  visible region and its owner brick ``o = clamp(floor(node_index(P) / cells), 0, counts - 1)``
  has ``m_o`` dividing ``k``.  Multiples of ``M`` are drawn everywhere.
* **Coverage.**  Each brick's planes are cut to its box *expanded* by ``expand`` (half a
  pixel footprint, :func:`expansion`) and clamped to the volume box, so every pixel
  whose point lies in the brick is rasterised by the brick's polygon, well inside it,
  whatever the rasteriser's tie rule at the brick faces; a fragment is discarded unless
  its owner is the brick that drew it (a per-vertex brick id), which removes the doubles
  of the overlap.  Only the region's own boundary is left to the rasteriser, as in uniform
  frames (the cap reads the nearest plane drawn from the index target).
* **Segments.**  A plane fragment at ``k`` integrates to the next plane drawn at its pixel,
  ``j = k+1 .. k+M`` (the first whose owner's ``m`` divides ``j``; per-brick ``m`` in a small
  3D texture), clamped at the region's exit: the segments of a pixel partition its ray.
  Bricks skipped as empty keep their ``m`` there; their segments add nothing as the
  skipping apron covers the longest segment, the largest ``m`` of the frame in full slabs
  (:func:`frame_steps`).
* **Order.**  A fragment is kept by the brick holding its point, and bricks are drawn in the
  visibility order (:func:`slicer.planning.bricks.visibility_order`): the depth order of every ray.

The spacing rule (:func:`brick_steps`) bounds the error of each brick's segments from its
scalar range (apron included): with ``τ`` in ``[τ_lo, τ_hi]`` along a segment of length
``L``, its optical depth is off by at most ``L (τ_hi - τ_lo)``; the colour term is
``L τ_hi Δc`` (``Δc``: the largest channel range of the TF's colour there).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from preint.errors import InputError

from slicer.planning.brick_geometry import brick_polygons, bricks_outside, segment_apron
from slicer.planning.proxy import CORNER_BITS

__all__ = ["brick_steps", "step_histogram", "adaptive_slices", "expansion", "ownership",
           "adaptive_lengths", "check_steps", "frame_steps"]


#: Pixel footprints by which each brick's planes are cut beyond its box.  A pixel is
#: rasterised by a polygon whose edges are farther than the rasteriser's subpixel snapping
#: (1/256 pixel on llvmpipe) from its centre, and a plane point projects to its pixel's centre
#: (to float32 rounding), so half a pixel is a wide margin; the overlap costs shading up to the
#: ownership discard (2 pixels: 1.5-2x the frame time of 1/2 on llvmpipe at 256², measured in
#: docs/bricks.md).  tests/test_adaptive.py fails (lost slabs at brick faces) with no margin.
EXPANSION_PIXELS = 0.5


def expansion(fp):
    """World margin by which each brick's planes are cut beyond its box: :data:`EXPANSION_PIXELS`
    pixel footprints (at the farthest drawn point in perspective, :attr:`FramePlan.pixel_size`)."""
    return EXPANSION_PIXELS * fp.pixel_size + 1e-6 * fp.full_slab


def _sparse_max(values):
    """Sparse table ``(levels, n, k)``: ``[i, j] = max(values[j : j + 2**i])`` per column.

    Past ``n - 2**i`` a level repeats its last valid row (range queries never read there).
    """
    levels = [np.asarray(values, np.float64)]
    n = len(levels[0])
    while 2 ** len(levels) <= n:
        prev, h = levels[-1], 2 ** (len(levels) - 1)
        nxt = prev.copy()
        nxt[:n - h] = np.maximum(prev[:n - h], prev[h:])
        levels.append(nxt)
    return np.stack(levels)


def _range_max(table, j0, j1):
    """``max(values[j0 .. j1])`` (inclusive) per query, ``(B, k)``: two reads of the sparse table."""
    level = np.floor(np.log2(j1 - j0 + 1)).astype(np.int64)
    return np.maximum(table[level, j0], table[level, j1 - (1 << level) + 1])


def _tf_error(t0, t1, samples, full_slab):
    """Per brick, the error bound of one full slab: ``max(Δτ, τ_hi Δc) full_slab``.

    One sparse table over ``(τ, c, -τ, -c)`` answers every brick's maxima and minima in O(1).
    """
    colors, tau = (np.asarray(a, np.float64) for a in samples)
    n = len(tau)
    j0 = np.clip(np.floor(t0 * (n - 1)).astype(np.int64), 0, n - 1)
    j1 = np.clip(np.ceil(t1 * (n - 1)).astype(np.int64), 0, n - 1)
    values = np.column_stack([tau, colors, -tau, -colors])
    top = _range_max(_sparse_max(values), j0, j1)
    k = 1 + colors.shape[1]
    hi, lo = top[:, :k], -top[:, k:]
    dc = (hi[:, 1:] - lo[:, 1:]).max(axis=1)
    return full_slab * np.maximum(hi[:, 0] - lo[:, 0], hi[:, 0] * dc)


def brick_steps(raw_min, raw_max, value_range, sampling, full_slab, *, samples=None, iso=None):
    """``(B,)`` int: each brick's slab multiple ``m_b`` (see the module docstring).

    Parameters
    ----------
    raw_min, raw_max : (B,) float64
        Brick ranges with the apron (:func:`slicer.planning.bricks.brick_ranges`).
    value_range : (lo, hi)
        Raw scalars mapped to ``t = 0 .. 1``.
    sampling : Sampling
        ``adaptive`` (the tolerance), ``adaptive_max`` and ``compositing`` (its row's rule,
        :data:`slicer.model.compositing.ADAPTIVE_RULES`).
    full_slab : float
        The longest full slab (``FramePlan.full_slab``).
    samples : ((n, 3), (n,)) ndarray, optional
        The TF's sampled colours and extinction ("over"/"under").
    iso : sequence of float, optional
        The iso values (raw units) of an "iso" frame.
    """
    lo, hi = value_range
    tol, m_max = sampling.adaptive, sampling.adaptive_max
    t0 = np.clip((raw_min - lo) / (hi - lo), 0.0, 1.0)
    t1 = np.clip((raw_max - lo) / (hi - lo), 0.0, 1.0)
    rule = sampling.mode.adaptive
    if rule == "iso":
        v = np.asarray(iso, np.float64)[None, :]
        crossed = ((raw_min[:, None] < v) & (v <= raw_max[:, None])).any(axis=1)
        return np.where(crossed, 1, m_max).astype(np.int64)
    if rule == "range":                             # "mip", "minip": the scalar's range
        return np.where(t1 - t0 <= tol, m_max, 1).astype(np.int64)
    if rule == "extinction":
        error = _tf_error(t0, t1, samples, full_slab)
    else:                                           # "integral" ("xray"): the integral of t
        error = full_slab * (t1 - t0)
    with np.errstate(divide="ignore"):
        log_m = np.floor(np.log2(tol / error) + 1e-12)
    m = 2.0 ** np.clip(np.nan_to_num(log_m, posinf=60.0), 0, math.log2(m_max))
    return m.astype(np.int64)


def check_steps(steps, n_bricks, sampling):
    """``steps`` as ``(B,)`` int64 powers of two up to ``adaptive_max``, else :class:`InputError`."""
    arr = np.asarray(steps)
    ok = arr.shape == (n_bricks,) and np.issubdtype(arr.dtype, np.integer)
    if ok:
        ok = bool(np.all((arr >= 1) & (arr <= sampling.adaptive_max) & (arr & (arr - 1) == 0)))
    if not ok:
        raise InputError(f"brick_steps must be {n_bricks} whole powers of two from 1 to "
                         f"adaptive_max={sampling.adaptive_max}, one per brick (brick b = ix + nx "
                         "(iy + ny iz)); got shape {np.shape(steps)}")
    return arr.astype(np.int64)


def step_histogram(steps, drawn):
    """``{m: bricks}`` over the drawn bricks (``drawn``: (B,) bool), ascending ``m``."""
    values, counts = np.unique(np.asarray(steps)[np.asarray(drawn, bool)], return_counts=True)
    return {int(v): int(c) for v, c in zip(values, counts)}


def adaptive_slices(grid, order, fp, steps, *, expand, box, back_to_front):
    """Every brick's planes ``k ≡ 0 (mod steps[b])``, cut to its box grown by ``expand``.

    ``box``: the volume's ``(box_min, box_max)``, which the grown boxes are clamped to.

    Returns
    -------
    vertices : (V, 5) float32
        Position (box frame), the brick drawing it (``b`` as a float) and its step ``m``.
    first, count : (len(order),) int
        Vertex range of each brick (in ``order``'s order).
    """
    normal = np.asarray(fp.normal, np.float64)
    lo = np.maximum(grid.box_min - expand, box[0])
    hi = np.minimum(grid.box_max + expand, box[1])
    corners = np.where(CORNER_BITS[None], hi[:, None], lo[:, None])            # (B, 8, 3)
    d = corners @ normal
    m = np.asarray(steps, np.int64)
    k0 = np.clip(np.ceil((d.min(axis=1) - fp.d0) / fp.delta - 1e-9), 0, fp.planes).astype(np.int64)
    k1 = np.clip(np.floor((d.max(axis=1) - fp.d0) / fp.delta + 1e-9), -1, fp.planes - 1).astype(np.int64)
    k0 = -(-k0 // m) * m                                  # the first multiple of m at or after k0
    n_all = np.where(bricks_outside(grid, fp.polygon_cut) | (k1 < k0), 0, (k1 - k0) // m + 1)
    n_k = n_all[order]
    brick_of = np.repeat(order, n_k)
    step = np.arange(n_k.sum()) - np.repeat(np.cumsum(n_k) - n_k, n_k)
    last = k0 + (np.maximum(n_all, 1) - 1) * m
    k = np.where(back_to_front, last[brick_of] - step * m[brick_of], k0[brick_of] + step * m[brick_of])
    vertices, per_poly = brick_polygons(lo, hi, brick_of, fp.d0 + fp.delta * k, fp)
    ids = np.repeat(brick_of, per_poly)
    count = np.bincount(np.repeat(np.arange(len(order)), n_k), weights=per_poly,
                        minlength=len(order)).astype(np.int64)
    out = np.column_stack([vertices, ids, m[ids]]).astype(np.float32)
    return out, np.cumsum(count) - count, count


def adaptive_lengths(fp, m_used, chord):
    """``fp`` with its table's length range covering ``m_used`` full slabs (capped by ``chord``).

    Orthographic frames whose ``m_used`` full slabs are shorter than the chord keep
    ``exact_lengths`` (every ``m Δ`` with ``m`` dividing ``length_samples`` on a node).
    """
    needed = min(m_used * fp.full_slab, chord)
    exact = fp.slicing == "3d" and fp.projection == "orthographic" and needed == m_used * fp.full_slab
    max_len = needed if exact else 2.0 ** (math.ceil(8 * math.log2(needed) - 1e-9) / 8)
    return replace(fp, needed_len=float(needed), max_len=float(max_len), exact_lengths=exact)


def frame_steps(cache, grid, fp, sampling, value_range, visible, volume):
    """``(steps, (steps, expand, box), reach in slabs, ms)`` of an adaptive frame.

    Uniform spacing: ``(None, None, 1, 0.0)``.  The rule tries ``m = 1, 2, 4, ...``: brick
    ``b`` takes the largest ``m`` whose bound holds over its scalar range widened by an apron
    of ``m`` full slabs (every ``m' <= m`` holding too), so the ranges are cached per ``m``
    (:meth:`slicer.planning.bricks.BrickCache.ranges`).  ``visible``: ``(extinction, iso[, samples,
    forced steps])`` (:func:`slicer.planning.bricks.plan_bricks`).  The reach is the largest ``m``
    drawn: no segment is longer (skipping's apron).
    """
    if sampling.adaptive is None:
        return None, None, 1, 0.0
    t0 = time.perf_counter()
    samples, forced = tuple(visible[2:4]) if len(visible) > 2 else (None, None)
    if forced is not None:
        steps = check_steps(forced, grid.n, sampling)
    elif sampling.mode.adaptive == "extinction" and samples is None:
        raise InputError(f"adaptive={sampling.adaptive:g} spaces planes by the transfer function, and a "
                         "given table= has none to read; pass tf= instead of table=, or drop adaptive")
    else:
        steps = np.ones(grid.n, np.int64)
        ok = np.ones(grid.n, bool)
        m = 2
        while m <= sampling.adaptive_max:
            apron = segment_apron(fp.full_slab, volume.spacing, slabs=m, jitter=sampling.jitter)
            raw_min, raw_max, _ = cache.ranges(volume, grid, apron)
            ok &= brick_steps(raw_min, raw_max, value_range, sampling, fp.full_slab,
                              samples=samples, iso=visible[1]) >= m
            steps[ok] = m
            m *= 2
    ms = 1e3 * (time.perf_counter() - t0)
    return steps, ownership(fp, volume, steps), int(steps.max()), ms


def ownership(fp, volume, steps):
    """``(steps, expand, box)`` for :meth:`slicer.planning.bricks.BrickCache.geometry`: brick ``b``'s planes
    ``k = 0 mod steps[b]`` cut to its box grown by :func:`expansion`, clamped to the volume's.

    Geometric plane ownership (``OWNED_PLANES`` in ``shaders/slab.glsl``): a fragment is kept
    only by the brick holding its point.  Adaptive frames have it by their steps; block
    renders with ``steps`` = the frame's slabs per fragment, as a block's cap assumes
    (:mod:`slicer.planning.blocks`).  Whole frames keep the rasteriser's choice at brick faces (each
    pixel once per plane within one draw; no cap depends on which brick): the discard test and
    the grown polygons cost them 5-25 % of the frame on llvmpipe (CT phantom, 512²).
    """
    return steps, expansion(fp), (volume.box_min, volume.box_max)
