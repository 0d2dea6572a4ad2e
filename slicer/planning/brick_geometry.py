"""Brick geometry shared by uniform and adaptive bricked frames (numpy, no GL).

The pieces both :mod:`slicer.planning.bricks` (uniform planes) and :mod:`slicer.planning.adaptive`
(per-brick slab multiples) cut their plane polygons with: the polygons of planes in boxes,
the bricks a clipped frame leaves out, and the apron a segment reads beyond its brick
(:func:`segment_apron`, the one formula of it: skipping ranges, block and streamed windows).
Here so that ``adaptive`` needs nothing of ``bricks`` (which plans on top of it).
"""
from __future__ import annotations

import math

import numpy as np

from slicer.planning.proxy import CORNER_BITS, clip_polygons, fan_triangles, slice_polygons

__all__ = ["segment_apron", "apron_nodes", "brick_polygons", "bricks_outside"]


def segment_apron(full_slab, spacing, *, slabs=1, jitter=False, cap_late=False):
    """Nodes per axis beyond a brick that a segment it draws may read: the apron.

    The reach is ``(slabs + jitter + cap_late)`` full slabs (``FramePlan.full_slab``: no slab
    is longer along a ray): a plane fragment's segment spans ``slabs`` slabs (the slabs per
    fragment, times an adaptive brick's multiple); jitter moves its start, and the cap's
    end, less than one slab further (``j Δ``, ``j < 1``); ``cap_late``: one slab more for a
    cap whose first plane the rasteriser drew one plane late (docs/bricks.md), which a window
    of streamed bricks must hold (its cap reads the window).  :func:`apron_nodes` of it.
    """
    return apron_nodes((slabs + (1.0 if jitter else 0.0) + (1.0 if cap_late else 0.0)) * full_slab, spacing)


def apron_nodes(reach, spacing):
    """Nodes per axis a segment starting in a brick may read beyond it: ``ceil(reach / s) + 1``.

    ``reach`` in world units; the ``+ 1`` node: the trilinear footprint of the farthest point.
    """
    return tuple(int(math.ceil(reach / s - 1e-9)) + 1 for s in spacing)


def brick_polygons(box_lo, box_hi, brick_of, depths, fp, *, chunk=4096):
    """``(vertices (V, 3) float32, vertices per polygon)``: the triangle fans of the planes
    ``depths`` cut to the boxes ``box_lo/hi[brick_of]`` and by ``fp.polygon_cut``."""
    normal = np.asarray(fp.normal, np.float64)
    cut = getattr(fp, "polygon_cut", None)
    tris, per_poly = [], []
    for s in range(0, len(depths), chunk):
        sl = slice(s, s + chunk)
        verts, counts = slice_polygons(box_lo[brick_of[sl]], box_hi[brick_of[sl]], normal, depths[sl])
        if cut is not None:
            # The unbricked frame's cut (crop box, clip planes, near plane, view pyramid).
            verts, counts = clip_polygons(verts, counts, cut)
        tris.append(fan_triangles(verts, counts))
        per_poly.append(3 * np.maximum(counts - 2, 0))
    vertices = np.concatenate(tris) if tris else np.zeros((0, 3), np.float32)
    per_poly = np.concatenate(per_poly) if per_poly else np.zeros(0, np.int64)
    return vertices, per_poly


def bricks_outside(grid, cut):
    """True for bricks wholly outside one of the half-spaces ``cut`` (None: none are)."""
    if cut is None or len(cut) == 0:
        return np.zeros(grid.n, bool)
    corners = np.where(CORNER_BITS[None], grid.box_max[:, None], grid.box_min[:, None])  # (B, 8, 3)
    s = corners @ np.asarray(cut, np.float64)[:, :3].T - np.asarray(cut, np.float64)[:, 3]  # (B, 8, K)
    return np.any(np.all(s > 0, axis=1), axis=1)
