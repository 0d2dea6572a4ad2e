"""Slice proxy geometry: plane/box cross-sections as triangle fans (numpy, no GL).

A box ``[box_min, box_max]`` cut by planes ``dot(normal, p) = d`` gives convex
polygons of 3 to 6 vertices.  They are found by intersecting each plane with
the box's 12 edges, vectorised over planes, and sorted by angle around their
centroid so that a triangle fan covers each polygon exactly once.

Clipping (a crop box, clip planes, the near plane) cuts the same geometry by
half-spaces ``dot(n, p) <= w`` (box frame): :func:`clip_polygons` cuts the
slice polygons (Sutherland–Hodgman, vectorised over planes), and
:func:`convex_polyhedron` builds the clipped box itself (its vertices shared
between faces, so that the rasterised cap has no cracks or overlaps).
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

__all__ = ["CORNER_BITS", "box_corners", "box_edges", "depth_range", "slice_polygons", "fan_triangles",
           "box_triangles", "plane_basis", "box_halfspaces", "clip_polygons", "convex_polyhedron",
           "face_triangles"]

#: ``(8, 3)`` bool: corner c has coordinate bit i set when it is on the box_max side of axis i.
CORNER_BITS = np.array([[(c >> i) & 1 for i in range(3)] for c in range(8)], dtype=bool)
_EDGES = np.array([(a, a | (1 << i)) for a in range(8) for i in range(3) if not a & (1 << i)])


def box_corners(box_min, box_max):
    """The box's 8 corners, ``(8, 3)`` float64; corner ``c`` takes axis ``i``'s max when bit ``i`` of ``c`` is set."""
    box_min, box_max = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    return np.where(CORNER_BITS, box_max, box_min)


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
    box_min, box_max : (3,) or (P, 3) array_like
        Opposite box corners (world units): one box for all planes, or one per
        plane (the bricks of :mod:`slicer.planning.bricks`).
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
    corners = _corners_per_plane(box_min, box_max)                 # (1|P, 8, 3)
    scale = np.maximum(np.ptp(corners, axis=1).max(axis=1), 1e-300)[:, None, None]
    a, b = corners[:, _EDGES[:, 0]], corners[:, _EDGES[:, 1]]     # (1|P, 12, 3)
    da, db = a @ normal, b @ normal                                # (1|P, 12)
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


def _corners_per_plane(box_min, box_max):
    """Corners ``(1, 8, 3)`` of one box for every plane ``(3,)``, or ``(P, 8, 3)`` of one per plane."""
    box_min, box_max = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    return np.where(CORNER_BITS, box_max[..., None, :], box_min[..., None, :]).reshape(-1, 8, 3)


def fan_triangles(vertices, counts, order=None):
    """Triangulate convex polygons as fans, concatenated in ``order``.

    Parameters
    ----------
    vertices : (P, M, 3) ndarray
        From :func:`slice_polygons` (M = 6) or :func:`clip_polygons`.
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
    i = np.arange(1, max(vertices.shape[1] - 1, 1))               # fan triangles (0, i, i+1)
    tri = np.stack([np.zeros_like(i), i, i + 1], axis=1)          # (M-2, 3)
    used = (i + 1)[None, :] < np.asarray(counts)[:, None]         # (P, M-2)
    out = vertices[:, tri, :]                                     # (P, M-2, 3, 3)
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


# -- clipping by half-spaces dot(n, p) <= w -----------------------------------------------------
def box_halfspaces(box_min, box_max):
    """The box as 6 half-spaces ``(nx, ny, nz, w)``, ``dot(n, p) <= w``, in the order of ``_FACES``."""
    lo, hi = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    out = np.zeros((6, 4))
    for a in range(3):
        out[2 * a, a], out[2 * a, 3] = -1.0, -lo[a]
        out[2 * a + 1, a], out[2 * a + 1, 3] = 1.0, hi[a]
    return out


def clip_polygons(vertices, counts, halfspaces):
    """Cut convex polygons by half-spaces ``dot(n, p) <= w`` (Sutherland–Hodgman, all polygons at once).

    Parameters
    ----------
    vertices : (P, M, 3) ndarray
        Polygons in order (e.g. from :func:`slice_polygons`); unused rows NaN.
    counts : (P,) int ndarray
    halfspaces : (K, 4) array_like
        ``(nx, ny, nz, w)``; ``n`` unit length.

    Returns
    -------
    vertices : (P, M + K, 3) float64 ndarray
        The cut polygons, same orientation, unused rows NaN (each cut adds at most one vertex).
    counts : (P,) int ndarray
        0 where less than a triangle is left.
    """
    verts = np.asarray(vertices, np.float64)
    counts = np.asarray(counts).astype(np.int64)
    for n_w in np.asarray(halfspaces, np.float64).reshape(-1, 4):
        verts, counts = _clip_once(verts, counts, n_w[:3], n_w[3])
    return verts, counts


def _clip_once(verts, counts, normal, w):
    p_count, m = verts.shape[:2]
    idx = np.arange(m)
    valid = idx[None, :] < counts[:, None]
    nxt = np.where(idx[None, :] + 1 < counts[:, None], idx[None, :] + 1, 0)
    s = np.where(valid, np.nan_to_num(verts) @ normal - w, 0.0)      # (P, M) signed distance
    s_next = np.take_along_axis(s, nxt, axis=1)
    v_next = np.take_along_axis(verts, nxt[..., None], axis=1)
    # A strict sign change only: a vertex on the plane is kept as itself, never doubled.
    cross = valid & (((s < 0) & (s_next > 0)) | ((s > 0) & (s_next < 0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, s / (s - s_next), 0.0)
    cut = verts + t[..., None] * (v_next - verts)
    candidates = np.stack([verts, cut], axis=2).reshape(p_count, 2 * m, 3)
    keep = np.stack([valid & (s <= 0), cross], axis=2).reshape(p_count, 2 * m)
    order = np.argsort(~keep, axis=1, kind="stable")[:, :m + 1]
    out = np.take_along_axis(candidates, order[..., None], axis=1)
    kept = np.take_along_axis(keep, order, axis=1)
    new_counts = keep.sum(axis=1)
    new_counts = np.where(new_counts >= 3, new_counts, 0)
    kept &= (new_counts >= 3)[:, None]
    return np.where(kept[..., None], out, np.nan), new_counts


def convex_polyhedron(box_min, box_max, halfspaces, *, eps=1e-9):
    """The box cut by half-spaces ``dot(n, p) <= w``: shared vertices and faces (outward, CCW).

    Parameters
    ----------
    box_min, box_max : (3,) array_like
    halfspaces : (K, 4) array_like
        ``(nx, ny, nz, w)`` with unit ``n``.
    eps : float
        Relative distance (of the box diagonal) under which points are one vertex,
        planes are one plane, and a vertex lies on a face.

    Returns
    -------
    vertices : (V, 3) float64 ndarray
        The polyhedron's corners (empty when nothing is left).
    faces : list of (int, (F,) int ndarray)
        Per face: the index of its plane (0..5: box faces in ``_FACES`` order, then
        ``6 + k`` for ``halfspaces[k]``) and its vertex indices, counter-clockwise seen
        from outside.  A plane that only touches the polyhedron has no face.
    """
    planes = np.concatenate([box_halfspaces(box_min, box_max),
                             np.asarray(halfspaces, np.float64).reshape(-1, 4)])
    tol = eps * max(float(np.linalg.norm(np.subtract(box_max, box_min))), 1e-300)
    # Coincident planes are one face (the first: box faces keep their exact corners).
    ids = []
    for i, q in enumerate(planes):
        if not any(q[:3] @ planes[j, :3] > 1 - 1e-12 and abs(q[3] - planes[j, 3]) <= tol for j in ids):
            ids.append(i)
    ids = np.array(ids)
    pl = planes[ids]
    corners = _plane_vertices(pl, tol)
    faces = []
    for k, q in enumerate(pl):
        on = np.flatnonzero(np.abs(corners @ q[:3] - q[3]) <= tol)
        if len(on) >= 3:
            faces.append((int(ids[k]), _ccw(corners[on], q[:3], on)))
    return corners, faces


def _plane_vertices(planes, tol):
    """Points where three planes meet inside every half-space, merged within ``tol``."""
    triples = np.array(list(combinations(range(len(planes)), 3)))
    a, b = planes[triples, :3], planes[triples, 3]
    ok = np.abs(np.linalg.det(a)) > 1e-12
    if not np.any(ok):
        return np.zeros((0, 3))
    pts = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]
    pts = pts[np.all(pts @ planes[:, :3].T - planes[:, 3] <= tol, axis=1)]
    unique = []
    for q in pts:
        if not any(np.linalg.norm(q - u) <= tol for u in unique):
            unique.append(q)
    return np.array(unique).reshape(-1, 3)


def _ccw(points, normal, indices):
    u, v = plane_basis(normal)
    rel = points - points.mean(axis=0)
    return indices[np.argsort(np.arctan2(rel @ v, rel @ u), kind="stable")]


def face_triangles(vertices, faces, *, skip=()):
    """Fan triangles of ``faces`` (from :func:`convex_polyhedron`) except planes in ``skip``, ``(T*3, 3)`` float32."""
    tris = [vertices[f[[0, i, i + 1]]] for plane, f in faces if plane not in skip
            for i in range(1, len(f) - 1)]
    out = np.array(tris).reshape(-1, 3) if tris else np.zeros((0, 3))
    return np.ascontiguousarray(out, dtype=np.float32)
