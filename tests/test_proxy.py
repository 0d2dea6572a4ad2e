"""Slice proxy geometry, checked without GL against closed forms."""
import math

import numpy as np
import pytest

from slicer.planning.proxy import (box_corners, box_triangles, depth_range, fan_triangles, plane_basis,
                          slice_polygons)

BOX_MIN = np.array([-1.5, -0.5, -1.0])
BOX_MAX = np.array([1.5, 0.5, 1.0])


def _polygon_area(verts, normal):
    """Shoelace area of a planar polygon (float64), signed positive for CCW about normal."""
    cross = np.cross(verts, np.roll(verts, -1, axis=0)).sum(axis=0)
    return 0.5 * float(cross @ normal)


def _random_normals(k, seed=0):
    n = np.random.default_rng(seed).normal(size=(k, 3))
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_axis_aligned_planes_are_full_rectangles(axis):
    normal = np.eye(3)[axis]
    depths = np.linspace(BOX_MIN[axis], BOX_MAX[axis], 7)       # includes both faces
    verts, counts = slice_polygons(BOX_MIN, BOX_MAX, normal, depths)
    assert counts.tolist() == [4] * 7
    others = [i for i in range(3) if i != axis]
    expected = np.prod((BOX_MAX - BOX_MIN)[others])
    for k in range(7):
        assert _polygon_area(verts[k, :4], normal) == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(verts[k, :4, axis], depths[k], atol=1e-12)


def test_regular_hexagon_through_cube_centre():
    normal = np.ones(3) / math.sqrt(3)
    verts, counts = slice_polygons([-1] * 3, [1] * 3, normal, [0.0])
    assert counts.tolist() == [6]
    # Side a/√2 for cube side a = 2: area 3√3/2 · 2 = 3√3.
    assert _polygon_area(verts[0], normal) == pytest.approx(3 * math.sqrt(3), rel=1e-12)


def test_corner_triangle_and_misses():
    normal = np.ones(3) / math.sqrt(3)
    d = math.sqrt(3) - 0.3                                       # near the (1,1,1) corner
    verts, counts = slice_polygons([-1] * 3, [1] * 3, normal, [d, 2.0, -2.0, math.sqrt(3)])
    assert counts.tolist() == [3, 0, 0, 0]                       # a corner touch has no area
    # Triangle with legs of length h = 0.3·√3 along each axis from the corner.
    h = 0.3 * math.sqrt(3)
    assert _polygon_area(verts[0, :3], normal) == pytest.approx(math.sqrt(3) / 2 * h * h, rel=1e-9)


def test_random_planes_on_plane_in_box_convex_ccw():
    for normal in _random_normals(20):
        lo, hi = depth_range(BOX_MIN, BOX_MAX, normal)
        depths = np.linspace(lo, hi, 41)[1:-1]
        verts, counts = slice_polygons(BOX_MIN, BOX_MAX, normal, depths)
        assert np.all((counts >= 3) & (counts <= 6))
        for k, n_v in enumerate(counts):
            p = verts[k, :n_v]
            assert np.all(np.isnan(verts[k, n_v:]))
            np.testing.assert_allclose(p @ normal, depths[k], atol=1e-12)
            assert np.all(p >= BOX_MIN - 1e-12) and np.all(p <= BOX_MAX + 1e-12)
            # On the box surface: every vertex lies on at least one face.
            on_face = np.isclose(p, BOX_MIN, atol=1e-12) | np.isclose(p, BOX_MAX, atol=1e-12)
            assert np.all(on_face.any(axis=1))
            # Strictly convex, counter-clockwise about the normal.
            e = np.roll(p, -1, axis=0) - p
            turn = np.cross(e, np.roll(e, -1, axis=0)) @ normal
            assert np.all(turn > 0)


def test_area_integrates_to_volume():
    # ∫ area(d) dd over the depth range equals the box volume (midpoint rule, smooth piecewise quadratic).
    normal = _random_normals(1, seed=3)[0]
    lo, hi = depth_range(BOX_MIN, BOX_MAX, normal)
    m = 4000
    depths = lo + (np.arange(m) + 0.5) * (hi - lo) / m
    verts, counts = slice_polygons(BOX_MIN, BOX_MAX, normal, depths)
    areas = [_polygon_area(verts[k, :c], normal) if c else 0.0 for k, c in enumerate(counts)]
    assert sum(areas) * (hi - lo) / m == pytest.approx(np.prod(BOX_MAX - BOX_MIN), rel=1e-5)


def test_fan_triangles_cover_polygon_area_in_order():
    normal = _random_normals(1, seed=5)[0]
    lo, hi = depth_range(BOX_MIN, BOX_MAX, normal)
    depths = np.linspace(lo, hi, 9)[1:-1]
    verts, counts = slice_polygons(BOX_MIN, BOX_MAX, normal, depths)
    order = np.arange(len(depths))[::-1]
    tris = fan_triangles(verts, counts, order).astype(np.float64).reshape(-1, 3, 3)
    assert len(tris) == int(np.sum(counts - 2))
    # Triangles come polygon by polygon in the requested order (depth decreasing).
    tri_depth = tris.mean(axis=1) @ normal
    assert np.all(np.diff(tri_depth) <= 1e-6)
    area = 0.5 * (np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]) @ normal)
    assert np.all(area > 0)
    expected = sum(_polygon_area(verts[k, :c], normal) for k, c in enumerate(counts))
    assert area.sum() == pytest.approx(expected, rel=1e-6)


def test_box_triangles_outward_and_closed():
    tris = box_triangles(BOX_MIN, BOX_MAX).astype(np.float64).reshape(12, 3, 3)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    assert np.all(np.sum(n * tris.mean(axis=1), axis=1) > 0)    # outward for a centred box
    # Closed surface: the vector area sums to zero; total area is the box's surface.
    np.testing.assert_allclose(n.sum(axis=0), 0, atol=1e-12)
    e = BOX_MAX - BOX_MIN
    assert 0.5 * np.linalg.norm(n, axis=1).sum() == pytest.approx(2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2]))


def test_plane_basis_and_corners():
    for normal in _random_normals(5, seed=7):
        u, v = plane_basis(normal)
        np.testing.assert_allclose([u @ normal, v @ normal, u @ v], 0, atol=1e-14)
        np.testing.assert_allclose(np.cross(u, v), normal, atol=1e-14)
    corners = box_corners(BOX_MIN, BOX_MAX)
    assert corners.shape == (8, 3)
    np.testing.assert_array_equal(corners[0], BOX_MIN)
    np.testing.assert_array_equal(corners[7], BOX_MAX)
    assert depth_range(BOX_MIN, BOX_MAX, [0, 0, 1]) == (-1.0, 1.0)
