"""Slice proxy geometry: plane/box cross-sections as triangle fans (numpy, no GL).

A box ``[box_min, box_max]`` cut by planes ``dot(normal, p) = d`` gives convex
polygons of 3 to 6 vertices.  They are found by intersecting each plane with
the box's 12 edges, vectorised over planes, and sorted by angle around their
centroid so that a triangle fan covers each polygon exactly once.
"""
from __future__ import annotations

import numpy as np

__all__ = ["box_corners", "box_edges", "depth_range", "slice_polygons", "fan_triangles",
           "box_triangles", "plane_basis"]

# Corner c has coordinate bit i set when it is on the box_max side of axis i.
_CORNER_BITS = np.array([[(c >> i) & 1 for i in range(3)] for c in range(8)], dtype=bool)
_EDGES = np.array([(a, a | (1 << i)) for a in range(8) for i in range(3) if not a & (1 << i)])


def box_corners(box_min, box_max):
    """The box's 8 corners, ``(8, 3)`` float64; corner ``c`` takes axis ``i``'s max when bit ``i`` of ``c`` is set."""
    box_min, box_max = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    return np.where(_CORNER_BITS, box_max, box_min)


def box_edges():
    """The box's 12 edges as pairs of corner indices, ``(12, 2)`` int."""
    return _EDGES.copy()


def depth_range(box_min, box_max, normal):
    """``(d_min, d_max)`` of ``dot(normal, p)`` over the box's corners."""
    d = box_corners(box_min, box_max) @ np.asarray(normal, np.float64)
    return float(d.min()), float(d.max())


def plane_basis(normal):
    """Unit vectors ``(u, v)`` with ``u × v = normal`` (normal must be a unit vector)."""
    n = np.asarray(normal, np.float64)
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def slice_polygons(box_min, box_max, normal, depths, *, eps=1e-9):
    """Cross-sections of the box with the planes ``dot(normal, p) = depths[k]``.

    Parameters
    ----------
    box_min, box_max : (3,) array_like
        Opposite box corners (world units).
    normal : (3,) array_like
        Unit plane normal.
    depths : (P,) array_like
        Plane offsets along ``normal`` (world units).
    eps : float
        Relative distance under which two intersection points are one vertex
        (a plane through a corner meets three edges there).

    Returns
    -------
    vertices : (P, 6, 3) float64 ndarray
        Polygon vertices in counter-clockwise order seen from ``+normal``
        (``u × v = normal`` with :func:`plane_basis`); unused rows are NaN.
    counts : (P,) int ndarray
        Number of vertices of each polygon: 0 (plane misses the box, or only
        touches an edge or a corner) or 3 to 6.
    """
    normal = np.asarray(normal, np.float64)
    depths = np.atleast_1d(np.asarray(depths, np.float64))
    corners = box_corners(box_min, box_max)
    scale = max(float(np.ptp(corners, axis=0).max()), 1e-300)
    a, b = corners[_EDGES[:, 0]], corners[_EDGES[:, 1]]           # (12, 3)
    da, db = a @ normal, b @ normal                                # (12,)
    span = db - da
    # Edges lying in a plane (span == 0) contribute through their neighbours' endpoints.
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (depths[:, None] - da) / span                          # (P, 12)
    hit = (span != 0) & (t >= -1e-12) & (t <= 1 + 1e-12)
    t = np.clip(t, 0.0, 1.0)
    pts = a + t[..., None] * (b - a)                               # (P, 12, 3)

    # Drop repeated points (planes through corners): keep the first of each cluster.
    dist = np.linalg.norm(pts[:, :, None, :] - pts[:, None, :, :], axis=-1)
    close = (dist <= eps * scale) & hit[:, None, :] & hit[:, :, None]
    earlier = np.tril(np.ones((12, 12), dtype=bool), k=-1)         # [j, i]: i < j
    dup = np.any(close & earlier, axis=2)
    keep = hit & ~dup
    counts = keep.sum(axis=1)

    u, v = plane_basis(normal)
    centroid = np.where(keep[..., None], pts, 0).sum(axis=1) / np.maximum(counts, 1)[:, None]
    rel = pts - centroid[:, None, :]
    angle = np.where(keep, np.arctan2(rel @ v, rel @ u), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")[:, :6]
    verts = np.take_along_axis(pts, order[..., None], axis=1)
    valid = np.take_along_axis(keep, order, axis=1)
    # Fewer than 3 distinct points is a touch, not an area.
    counts = np.where(counts >= 3, counts, 0)
    valid &= (counts >= 3)[:, None]
    verts = np.where(valid[..., None], verts, np.nan)
    return verts, counts


def fan_triangles(vertices, counts, order=None):
    """Triangulate convex polygons as fans, concatenated in ``order``.

    Parameters
    ----------
    vertices : (P, 6, 3) ndarray
        From :func:`slice_polygons`.
    counts : (P,) int ndarray
    order : (P,) int array_like, optional
        Polygon drawing order (default ``0..P-1``).

    Returns
    -------
    (T*3, 3) float32 ndarray
        Triangle vertices, polygon by polygon in ``order``.
    """
    if order is not None:
        order = np.asarray(order)
        vertices, counts = vertices[order], np.asarray(counts)[order]
    i = np.arange(1, 5)                                           # fan triangles (0, i, i+1)
    tri = np.stack([np.zeros_like(i), i, i + 1], axis=1)          # (4, 3)
    used = (i + 1)[None, :] < np.asarray(counts)[:, None]         # (P, 4)
    out = vertices[:, tri, :]                                     # (P, 4, 3, 3)
    return np.ascontiguousarray(out[used].reshape(-1, 3), dtype=np.float32)


# Faces as corner indices, counter-clockwise seen from outside.
_FACES = np.array([
    [0, 4, 6, 2],  # -x
    [1, 3, 7, 5],  # +x
    [0, 1, 5, 4],  # -y
    [2, 6, 7, 3],  # +y
    [0, 2, 3, 1],  # -z
    [4, 5, 7, 6],  # +z
])


def box_triangles(box_min, box_max):
    """The box's surface as 12 triangles, counter-clockwise seen from outside, ``(36, 3)`` float32."""
    corners = box_corners(box_min, box_max)
    quads = corners[_FACES]                                       # (6, 4, 3)
    tris = quads[:, [0, 1, 2, 0, 2, 3], :]
    return np.ascontiguousarray(tris.reshape(-1, 3), dtype=np.float32)
