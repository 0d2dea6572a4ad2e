"""Crop box, clip planes and the near plane (eye inside the volume): geometry, GL and reference.

Closed forms are computed here in float64 from the camera's rays, independently of
slicer.planning.clipping: a ray's visible chord is its box chord cut by each kept half-space
``n . p >= d`` (and, with the eye inside, by the near plane).
"""
import math

import numpy as np
import pytest

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer import Camera, Clipping, Volume, plan, render
from slicer.planning.clipping import near_depth
from slicer.model.options import Sampling
from slicer.planning.proxy import (box_halfspaces, clip_polygons, convex_polyhedron, face_triangles,
                          fan_triangles, slice_polygons)
from slicer.reference.rays import reference_mip, render_reference
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import constant_volume, marschner_lobb, ramp_volume

from .test_renderer import (TABLE_N, away_from_silhouette as _away_from_silhouette,
                            constant_tf as _constant_tf,
                            ray_integral as _ray_integral,
                            varied_tf as _tf)
from .test_viewer import display  # noqa: F401  (the Xvfb fixture)

OBLIQUE = (0.6, -0.3, 0.74, 0.4)          # n . p >= d kept (world units)


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _chord(camera, box_min, box_max, planes=(), near=None):
    """``(o, d, t0, t1)``: each pixel ray's visible interval (t1 = t0 = 0 where nothing is visible)."""
    o, d = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (box_min - o) / d, (box_max - o) / d
    t0 = np.maximum(np.nanmax(np.minimum(a, b), axis=-1), 0.0)
    t1 = np.nanmin(np.maximum(a, b), axis=-1)
    for nx, ny, nz, dist in planes:
        n = np.array([nx, ny, nz]) / math.sqrt(nx * nx + ny * ny + nz * nz)
        dist = dist / math.sqrt(nx * nx + ny * ny + nz * nz)
        nd, gap = d @ n, dist - o @ n                     # n.(o + t d) >= dist  <=>  t nd >= gap
        with np.errstate(divide="ignore", invalid="ignore"):
            t = gap / nd
        t0 = np.where(nd > 0, np.maximum(t0, t), t0)
        t1 = np.where(nd < 0, np.minimum(t1, t), t1)
        t1 = np.where((nd == 0) & (gap > 0), -np.inf, t1)
    if near is not None:
        t0 = np.maximum(t0, near / (d @ camera.view_direction))
    hit = t1 > t0
    return o, d, np.where(hit, t0, 0.0), np.where(hit, t1, 0.0)


# -- geometry (numpy) ---------------------------------------------------------------------------

def test_clip_polygons_cover_exactly_the_clipped_cross_section():
    rng = np.random.default_rng(3)
    lo, hi = np.array([-2.0, -1.0, -1.5]), np.array([2.0, 1.0, 1.5])
    normal = np.array([0.3, 0.5, 0.81])
    normal /= np.linalg.norm(normal)
    spaces = np.array([[0.8, 0.0, 0.6, 0.5], [-0.28, 0.96, 0.0, 0.2], [0.0, 0.0, -1.0, 1.0]])
    depths = np.linspace(-1.5, 1.5, 7)
    verts, counts = slice_polygons(lo, hi, normal, depths)
    cut, cut_counts = clip_polygons(verts, counts, spaces)
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    for k, depth in enumerate(depths):
        q = rng.uniform(-3, 3, (4000, 2))
        pts = depth * normal + q[:, :1] * u + q[:, 1:] * v
        want = np.all((pts >= lo) & (pts <= hi), axis=1) & np.all(pts @ spaces[:, :3].T <= spaces[:, 3], axis=1)
        tris = fan_triangles(cut[k:k + 1], cut_counts[k:k + 1]).astype(np.float64).reshape(-1, 3, 3)
        got = np.zeros(len(pts), bool)
        for a, b, c in tris:        # inside a triangle: same side of all three edges
            e = [np.cross(y - x, pts - x) @ normal for x, y in ((a, b), (b, c), (c, a))]
            got |= (e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)
        margin = np.min(np.abs(np.concatenate([pts - lo, hi - pts], axis=1)), axis=1)
        margin = np.minimum(margin, np.min(np.abs(pts @ spaces[:, :3].T - spaces[:, 3]), axis=1))
        sure = margin > 1e-9
        np.testing.assert_array_equal(got[sure], want[sure])
        assert want.any() == (cut_counts[k] > 0)


def _polyhedron_volume(vertices, faces):
    tris = np.array([vertices[f[[0, i, i + 1]]] for _, f in faces for i in range(1, len(f) - 1)])
    assert np.array_equal(face_triangles(vertices, faces), tris.reshape(-1, 3).astype(np.float32))
    return float(np.sum(np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])))) / 6


def test_convex_polyhedron_is_closed_outward_and_has_the_right_volume():
    lo, hi = -np.ones(3), np.ones(3)
    # Box cut through its centre by an oblique plane: exactly half (8 / 2), outward winding.
    n = np.array([1.0, 2.0, 2.0]) / 3
    verts, faces = convex_polyhedron(lo, hi, np.array([[*n, 0.0]]))
    assert _polyhedron_volume(verts, faces) == pytest.approx(4.0, rel=1e-12)
    # Every edge is used once in each direction: no cracks, no overlaps.
    edges = [(f[i], f[(i + 1) % len(f)]) for _, f in faces for i in range(len(f))]
    assert sorted(edges) == sorted((b, a) for a, b in edges)
    # A crop x <= 0.3 plus a plane equal to a box face (one face, not two).
    verts, faces = convex_polyhedron(lo, hi, np.array([[1.0, 0.0, 0.0, 0.3], [0.0, 1.0, 0.0, 1.0]]))
    assert _polyhedron_volume(verts, faces) == pytest.approx(1.3 * 4, rel=1e-12)
    assert len(faces) == 6
    # Nothing left.
    verts, faces = convex_polyhedron(lo, hi, np.array([[1.0, 0.0, 0.0, -2.0]]))
    assert len(verts) == 0 and faces == []
    np.testing.assert_array_equal(box_halfspaces(lo, hi)[:, 3], np.ones(6))


def test_no_clipping_plans_todays_frame_bit_for_bit():
    vol = marschner_lobb(9)
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=30.0, elevation=20.0)
    whole = Clipping(crop=(0, 8, 0, 8, 0, 8))           # the whole box: no cut at all
    for clipping in (None, Clipping(), whole):
        a, b = plan(vol, cam, Sampling()), plan(vol, cam, Sampling(clipping=clipping))
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.mvp, b.mvp)
        assert not b.clipped


# -- closed forms on the GPU -----------------------------------------------------------------------

@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_constant_volume_cut_by_oblique_plane_is_one_minus_exp_tau_chord(ctx, renderer, projection, slicing):
    vol = constant_volume((9, 7, 12), 0.5, spacing=(1.0, 1.5, 0.7))
    tau, color = 0.3, np.array([0.8, 0.5, 0.2])
    tf = _constant_tf(tau, color)
    worst = 0.0
    for view in (dict(azimuth=27.0, elevation=-33.0), dict(azimuth=150.0, elevation=20.0), dict()):
        # framing="sphere": the eye distance this test's tolerance was set for (a box-framed
        # perspective eye is closer, its slabs longer against the table's length nodes).
        cam = Camera.fit(vol.extent, width=32, height=32, projection=projection, framing="sphere",
                         **view)
        _, _, t0, t1 = _chord(cam, vol.box_min, vol.box_max, [OBLIQUE])
        alpha = 1 - np.exp(-tau * (t1 - t0))
        inside = _away_from_silhouette((t1 - t0) > 0)
        assert inside.sum() > 100
        # Cut segments have any length: the table is linear in length between its nodes
        # (error ~ (τ h)² / 8 for node spacing h), so few thick slabs get more length nodes.
        for method, slices, jitter, lengths in (("preint", None, False, 32), ("preint", 5, False, 96),
                                                ("riemann", 9, False, 32), ("preint", 6, True, 96)):
            img = render(vol, cam, tf, method=method, slicing=slicing, slices=slices, jitter=jitter,
                         table_size=TABLE_N, length_samples=lengths, clipping=Clipping(planes=[OBLIQUE]),
                         renderer=renderer).image
            worst = max(worst, float(np.abs(img[..., 3] - alpha)[inside].max()),
                        float(np.abs(img[..., :3] - alpha[..., None] * color)[inside].max()))
            assert np.all(img[_away_from_silhouette((t1 - t0) <= 0)] == 0)
    assert worst < 1e-4, worst


def test_ramp_cut_by_plane_is_exact(ctx, renderer):
    vol = ramp_volume((9, 9, 17), axis="z")                     # t = (z - z_lo) / 16
    cam = Camera(width=24, height=24, azimuth=20.0, elevation=10.0, view_height=14.0, distance=40.0)
    tf = _tf()
    plane = (0.2, 0.5, -1.0, -1.5)                              # keeps z below a tilted plane
    o, d, t0, t1 = _chord(cam, vol.box_min, vol.box_max, [plane])
    ok = (t1 - t0) > 1e-3
    inside = _away_from_silhouette(ok)
    s0 = (o[..., 2] + t0 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    s1 = (o[..., 2] + t1 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    colors, tau = tf.sample(TABLE_N)
    ref = np.zeros((24, 24, 4))
    ref[ok] = _ray_integral(colors, tau, np.clip(s0[ok], 0, 1), np.clip(s1[ok], 0, 1), (t1 - t0)[ok])
    for slicing, slices in (("3d", None), ("3d", 3), ("3d", 40), ("2d", None)):
        img = render(vol, cam, tf, slicing=slicing, slices=slices, table_size=TABLE_N,
                     clipping=Clipping(planes=[plane]), renderer=renderer).image
        err = np.abs(img - ref)[inside].max()
        assert err < 1e-3, (slicing, slices, err)
        assert ref[inside][..., 3].max() > 0.3


def test_scalar_modes_are_clipped(ctx, renderer):
    # A ramp along z seen along -z, cut by a tilted plane: each ray's visible z-range is known.
    vol = ramp_volume((9, 9, 17), axis="z")
    cam = Camera(width=20, height=20, view_height=10.0, distance=40.0)
    plane = (0.3, 0.0, 1.0, -2.0)                               # keeps z >= -2 - 0.3 x
    o, d, t0, t1 = _chord(cam, vol.box_min, vol.box_max, [plane])
    ok = _away_from_silhouette((t1 - t0) > 0)
    z_top = (o[..., 2] + t0 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    z_bottom = (o[..., 2] + t1 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    want = {"mip": z_top, "minip": z_bottom, "xray": 0.5 * (z_top + z_bottom)}
    for mode, expected in want.items():
        for slicing in ("3d", "2d"):
            img = render(vol, cam, None, compositing=mode, slicing=slicing, scalar_range="data",
                         clipping=Clipping(planes=[plane]), renderer=renderer).image
            np.testing.assert_allclose(img[..., 0][ok], expected[ok], atol=1e-4, err_msg=mode)
            assert np.all(img[..., 3][(t1 - t0) <= 0] == 0)
    assert (z_bottom[ok] - 0.0).min() > 0.05                    # the plane does cut the range


def test_mip_of_crop_along_node_planes_equals_mip_of_the_sub_array(ctx, renderer):
    rng = np.random.default_rng(7)
    data = rng.random((10, 9, 11)).astype(np.float32)           # (z, y, x)
    vol = Volume(data, spacing=(1.0, 0.8, 1.2))
    crop = (2, 8, 1, 6, 3, 7)                                   # node indices x0 x1 y0 y1 z0 z1
    sub = Volume(data[3:8, 1:7, 2:9].copy(), spacing=(1.0, 0.8, 1.2))
    # The sub-array's box centre sits here in the full volume's frame.
    shift = vol.box_min + np.array([(2 + 8) / 2 * 1.0, (1 + 6) / 2 * 0.8, (3 + 7) / 2 * 1.2])
    for view, slicing in ((dict(), "2d"), (dict(azimuth=90.0), "2d"), (dict(elevation=90.0), "2d"),
                          (dict(azimuth=31.0, elevation=24.0), "3d")):
        cam = Camera(width=32, height=32, view_height=10.0, distance=40.0, **view)
        moved = cam.replace(target=tuple(-shift))
        kw = dict(compositing="mip", slicing=slicing, scalar_range=(0.0, 1.0), renderer=renderer)
        a = render(vol, cam, None, clipping=Clipping(crop=crop), slices=200 if slicing == "3d" else None,
                   **kw).image
        b = render(sub, moved, None, slices=200 if slicing == "3d" else None, **kw).image
        covered = _away_from_silhouette(b[..., 3] > 0)
        assert covered.sum() > 50
        tol = 1e-5 if slicing == "2d" else 2e-2                # 2d: the samples are the same nodes
        assert np.abs(a - b)[..., 0][covered].max() < tol, view
    # Seen along an axis with pixel centres between nodes, the 2d MIP is the sub-array's max
    # of the bilinear samples: check one view against numpy.
    cam = Camera(width=24, height=24, view_height=12.0, distance=40.0)
    img = render(vol, cam, None, compositing="mip", slicing="2d", scalar_range=(0.0, 1.0),
                 clipping=Clipping(crop=crop), renderer=renderer).image
    o, _ = cam.rays()
    fx, fy = (o[..., 0] - vol.box_min[0]) / 1.0, (o[..., 1] - vol.box_min[1]) / 0.8
    ok = (fx > 2.01) & (fx < 7.99) & (fy > 1.01) & (fy < 5.99)
    x0, y0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    ax, ay = fx - x0, fy - y0
    x0c, y0c = np.clip(x0, 0, 9), np.clip(y0, 0, 7)
    layers = data[3:8]
    bil = ((1 - ay) * ((1 - ax) * layers[:, y0c, x0c] + ax * layers[:, y0c, x0c + 1])
           + ay * ((1 - ax) * layers[:, y0c + 1, x0c] + ax * layers[:, y0c + 1, x0c + 1]))
    np.testing.assert_allclose(img[..., 0][ok], bil.max(axis=0)[ok], atol=1e-5)


def test_crop_in_voxel_and_world_units_agree(ctx, renderer):
    vol = marschner_lobb(17)
    cam = Camera.fit(vol.extent, width=24, height=24, azimuth=35.0, elevation=25.0)
    voxel = (2.5, 12.0, 0.0, 9.0, 4.0, 16.0)
    lo = vol.box_min + np.array(voxel[0::2]) * np.array(vol.spacing)
    hi = vol.box_min + np.array(voxel[1::2]) * np.array(vol.spacing)
    world = (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
    a = render(vol, cam, _tf(), slices=30, table_size=TABLE_N, clipping=Clipping(crop=voxel),
               renderer=renderer).image
    b = render(vol, cam, _tf(), slices=30, table_size=TABLE_N,
               clipping=Clipping(crop=world, crop_units="world"), renderer=renderer).image
    assert a[..., 3].max() > 0.2
    assert np.abs(a - b).max() < 1e-6


def _flipped_copy(vol):
    """The same world object stored with x reversed and x/z swapped, with the matching affine."""
    data = np.ascontiguousarray(np.transpose(vol.data[:, :, ::-1], (2, 1, 0)))   # new (z,y,x) = old (x,y,z)
    nx = vol.shape_xyz[0]
    sx, sy, sz = vol.spacing
    affine = np.zeros((4, 4))
    affine[3, 3] = 1.0
    # new voxel axes: x_new = old z, y_new = old y, z_new = old x reversed
    affine[:3, 0] = [0.0, 0.0, sz]
    affine[:3, 1] = [0.0, sy, 0.0]
    affine[:3, 2] = [-sx, 0.0, 0.0]
    affine[:3, 3] = [(nx - 1) * sx, 0.0, 0.0]
    return Volume(data, spacing=(sz, sy, sx), affine=affine)


def test_oriented_volume_clipped_by_a_world_plane_matches(ctx, renderer):
    data = marschner_lobb(13).data[:, :, :].astype(np.float32)
    base = Volume(data[:, 1:, :], spacing=(1.0, 0.9, 1.1))
    aff = np.diag([1.0, 0.9, 1.1, 1.0])                         # oriented, voxel axes = world axes
    ref_vol = Volume(base.data, spacing=base.spacing, affine=aff)
    other = _flipped_copy(ref_vol)
    np.testing.assert_allclose(other.center, ref_vol.center)
    plane = Clipping.plane(point=tuple(ref_vol.center + [1.0, 0.5, 0.0]), normal=(-0.5, 0.2, 0.9))
    clip = Clipping(planes=[plane], crop=(ref_vol.center[0] - 4, 99, -99, 99, -99, 99),
                    crop_units="world")
    cam = Camera.fit(ref_vol.extent, width=24, height=24, azimuth=40.0, elevation=20.0,
                     target=tuple(ref_vol.center))
    a = render(ref_vol, cam, _tf(), table_size=TABLE_N, clipping=clip, renderer=renderer).image
    b = render(other, cam, _tf(), table_size=TABLE_N, clipping=clip, renderer=renderer).image
    full = render(ref_vol, cam, _tf(), table_size=TABLE_N, renderer=renderer).image
    assert np.abs(a - full).max() > 0.05                        # the cut shows
    assert np.abs(a - b).max() < 1e-4


@pytest.mark.parametrize("lit", [False, True])
def test_reference_equals_gl_with_clipping(ctx, renderer, lit):
    from slicer.model.lighting import Lighting
    vol = marschner_lobb(13)
    cam = Camera.fit(vol.extent, width=20, height=20, azimuth=-30.0, elevation=35.0)
    clip = Clipping(planes=[(0.5, 0.4, -0.77, -0.1), (-1.0, 0.2, 0.0, -0.6)], crop=(1, 12, 0, 10, 0, 12))
    lighting = Lighting() if lit else None
    ref, info = render_reference(vol, cam, _tf(), table_size=TABLE_N, tol=1e-4, clipping=clip,
                                 lighting=lighting)
    assert info["converged"] and (ref[..., 3] > 1e-3).sum() > 60
    # Every pixel, silhouettes and cut edges included.  Measured: 4.6e-5 (unlit), 9.7e-5 (lit),
    # 6.1e-5 (jitter), 7.3e-5 (2d stacks) at 256 slabs; Riemann's O(Δ) error is 1.3e-3.
    variants = [dict(), dict(jitter=True, seed=3)] + ([] if lit else [dict(slicing="2d")])
    for kw in variants:
        img = render(vol, cam, _tf(), slices=256, table_size=TABLE_N, clipping=clip, lighting=lighting,
                     renderer=renderer, **kw).image
        assert np.abs(img - ref).max() < 3e-4, kw
    unclipped, _ = render_reference(vol, cam, _tf(), table_size=TABLE_N, tol=1e-3, lighting=lighting)
    assert np.abs(unclipped - ref).max() > 0.05


def test_reference_mip_is_clipped(ctx, renderer):
    vol = ramp_volume((9, 9, 17), axis="z")
    cam = Camera(width=12, height=12, view_height=10.0, distance=40.0)
    clip = Clipping(planes=[(0.0, 0.0, -1.0, 0.0)])              # keeps z <= 0: max t is 0.5
    mip = reference_mip(vol, cam, scalar_range="data", clipping=clip)
    covered = mip > 0
    np.testing.assert_allclose(mip[covered], 0.5, atol=1e-12)
    assert covered.sum() == 8 * 8 or covered.sum() > 40


def test_a_plane_that_removes_everything_draws_nothing(ctx, renderer):
    vol = constant_volume((5, 5, 5), 0.5)
    cam = Camera.fit(vol.extent, width=8, height=8)
    for compositing in ("over", "mip", "xray"):
        img = render(vol, cam, _constant_tf(1.0) if compositing == "over" else None,
                     compositing=compositing, clipping=Clipping(planes=[(1, 0, 0, 10.0)]),
                     scalar_range=(0.0, 1.0),
                     renderer=renderer).image
        assert np.all(img == 0)


# -- the eye inside the volume (issue 13) ----------------------------------------------------------

@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_constant_volume_seen_from_inside(ctx, renderer, projection, slicing):
    vol = constant_volume((11, 9, 13), 0.5, spacing=(1.0, 1.2, 0.9))
    tau, color = 0.2, np.array([0.8, 0.5, 0.2])
    tf = _constant_tf(tau, color)
    nu = near_depth(vol)
    worst = 0.0
    for view in (dict(azimuth=20.0, elevation=10.0), dict(azimuth=-120.0, elevation=-35.0)):
        cam = Camera(width=28, height=28, distance=2.0, target=(0.5, -0.3, 0.2), view_height=6.0,
                     fov=50.0, projection=projection, **view)
        assert np.all(np.abs(cam.eye) < vol.box_max)             # the eye is inside
        _, _, t0, t1 = _chord(cam, vol.box_min, vol.box_max, near=nu)
        alpha = 1 - np.exp(-tau * (t1 - t0))
        inside = _away_from_silhouette((t1 - t0) > 0)
        assert inside.sum() > 300
        # Seen from inside, rays reach 45° and more from a 2d stack's normal: slabs up to ~10
        # long, so 128 length nodes keep the table's linear-in-length error below 1e-4.
        for method, slices in (("preint", None), ("preint", 7), ("riemann", 12)):
            img = render(vol, cam, tf, method=method, slicing=slicing, slices=slices,
                         table_size=TABLE_N, length_samples=128, renderer=renderer).image
            worst = max(worst, float(np.abs(img[..., 3] - alpha)[inside].max()),
                        float(np.abs(img[..., :3] - alpha[..., None] * color)[inside].max()))
    assert worst < 1e-4, worst


def test_flying_in_with_a_clip_plane_and_the_reference(ctx, renderer):
    vol = marschner_lobb(13)
    cam = Camera(width=16, height=16, distance=1.5, azimuth=30.0, elevation=20.0,
                 projection="perspective", fov=60.0)
    clip = Clipping(planes=[(0.0, 1.0, 0.0, -0.3)])
    ref, info = render_reference(vol, cam, _tf(), table_size=TABLE_N, tol=1e-4, clipping=clip)
    img = render(vol, cam, _tf(), slices=256, table_size=TABLE_N, clipping=clip, renderer=renderer).image
    assert (ref[..., 3] > 1e-3).sum() > 100 and plan(vol, cam, Sampling(clipping=clip)).region.near is not None
    assert np.abs(img - ref).max() < 3e-4                       # measured 9.5e-5


# -- options -------------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, match", [
    (dict(crop=(0, 1, 2)), "crop="), (dict(crop=(3, 1, 0, 1, 0, 1)), "x0 < x1"),
    (dict(crop_units="mm"), "crop_units="), (dict(planes=[(0, 0, 0, 1)]), "zero normal"),
    (dict(planes=[(1, 0, 0)]), r"planes\[0\]="), (dict(planes=[(1, 0, 0, 0)] * 7), "at most 6"),
    (dict(planes=[(1, 0, float("nan"), 0)]), "finite")])
def test_bad_clipping_names_the_option(kw, match):
    with pytest.raises(InputError, match=match):
        Clipping(**kw)


def test_clipping_normalises_planes_and_builds_from_point_normal():
    c = Clipping(planes=[(0, 0, 2, 4)])
    assert c.planes == ((0.0, 0.0, 1.0, 2.0),)
    assert Clipping.plane(point=(1, 2, 3), normal=(0, 1, 0)) == (0.0, 1.0, 0.0, 2.0)
    with pytest.raises(InputError, match="clipping must be"):
        Sampling(clipping=(1, 0, 0, 0))


# -- CLI and viewer ----------------------------------------------------------------------------------

def _cli(argv, capsys):
    from slicer.app.cli import main
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def test_cli_crop_and_clip_cut_the_depth(tmp_path, capsys):
    vol = tmp_path / "const.npy"
    np.save(vol, np.full((9, 9, 9), 0.5, dtype=np.float32))      # spacing 1: depth 8 along z
    tf = tmp_path / "const.json"
    tf.write_text('{"format": "preint-tf", "version": 1, "domain": [0, 1], "points": ['
                  '{"s": 0, "color": [1, 1, 1], "extinction": 0.1}, '
                  '{"s": 1, "color": [1, 1, 1], "extinction": 0.1}]}')
    for k, extra in enumerate((["--clip", 0, 0, -1, 0], ["--crop", 0, 8, 0, 8, 2, 6],
                               ["--crop", -4, 4, -4, 4, -2, 2, "--crop-units", "world"],
                               ["--clip", 0, 0, 2, -4, "--clip", 0, 0, -1, -2])):
        out = tmp_path / f"out{k}.npy"
        code, err = _cli(["render", vol, "--tf", tf, "-o", out, "--size", 16, 16,
                          "--method", "riemann", *extra], capsys)
        assert code == 0, err
        assert "clipping " in err
        img = np.load(out)
        assert img.shape == (16, 16, 4) and img[8, 8, 3] > 0
        if k == 0:
            first = img
        np.testing.assert_allclose(img[6:10, 6:10], first[6:10, 6:10], atol=1e-5)
    full = tmp_path / "full.npy"
    assert _cli(["render", vol, "--tf", tf, "-o", full, "--size", 16, 16,
                 "--method", "riemann"], capsys)[0] == 0
    a_full, a_half = np.load(full)[8, 8, 3], first[8, 8, 3]
    # alpha = 1 - exp(-tau L): the cut chord is half the full one.
    np.testing.assert_allclose(np.log1p(-a_half) / np.log1p(-a_full), 0.5, rtol=1e-4)


@pytest.mark.parametrize("extra, needle", [
    (["--crop", 3, 1, 0, 8, 0, 8], "x0 < x1"),
    (["--clip", 0, 0, 0, 1], "zero normal"),
    (["--clip", 1, 0, 0, 0] * 7, "at most 6"),
])
def test_cli_bad_clipping_exit_2_one_line(tmp_path, capsys, extra, needle):
    vol = tmp_path / "const.npy"
    np.save(vol, np.full((5, 5, 5), 0.5, dtype=np.float32))
    out = tmp_path / "out.png"
    code, err = _cli(["render", vol, "--tf", "grey", "-o", out, *extra], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0] and "--" in lines[0], err
    assert not out.exists()


def test_viewer_clip_plane_keys():
    from slicer.app.viewer import CLIP_STEP, ViewState
    cam = Camera.fit((2.0, 2.0, 2.0), width=32, height=32, azimuth=90.0)
    given = Clipping(planes=[(0.0, 1.0, 0.0, -0.5)])
    st = ViewState((2.0, 2.0, 2.0), cam, Sampling(clipping=given))
    assert st.frame_options()[1].clipping == given
    assert not st.key("]")                                      # no plane yet: nothing moves
    assert st.key("k")
    n = np.array(st.clip_plane[:3])
    np.testing.assert_allclose(n, cam.view_direction, atol=1e-12)   # faces the eye, cuts the near half
    assert st.clip_plane[3] == pytest.approx(0.0)
    assert st.key("]") and st.key("]") and st.key("[")
    assert st.clip_plane[3] == pytest.approx(CLIP_STEP * math.sqrt(12.0))
    planes = st.frame_options()[1].clipping.planes
    assert planes[0] == given.planes[0] and planes[1] == st.clip_plane
    assert "clip (" in st.describe()
    assert st.key("k") and st.clip_plane is None and st.frame_options()[1].clipping == given


def test_viewer_zoom_flies_into_the_volume(ctx, renderer):
    from slicer.app.viewer import ViewState
    vol = constant_volume((9, 9, 9), 0.5)
    cam = Camera.fit(vol.extent, width=16, height=16, projection="perspective", fov=40.0)
    st = ViewState(vol.extent, cam, Sampling(method="riemann"))
    st.wheel(30)                                                # zoom x17: the eye is inside
    inside = st.camera()
    assert np.all(np.abs(inside.eye) < vol.box_max)
    img = render(vol, inside, _constant_tf(0.2), method="riemann", renderer=renderer).image
    _, _, t0, t1 = _chord(inside, vol.box_min, vol.box_max, near=near_depth(vol))
    assert (t1 - t0).min() > 4.0
    np.testing.assert_allclose(img[..., 3], 1 - np.exp(-0.2 * (t1 - t0)), atol=1e-5)


def test_viewer_window_shows_the_clip_plane(display, tmp_path):
    import os
    import subprocess
    import sys

    from PIL import Image

    from slicer.io import image
    from slicer.app.demo import demo_scene
    from slicer.app.viewer import ViewState, parse_script

    shot = tmp_path / "shot.png"
    script = "key k; key ]; key ]"
    done = subprocess.run(
        [sys.executable, "-m", "slicer", "view", "--demo", "--no-panels", "--size", "64", "64", "--frames", "5",
         "--script", script, "--screenshot", str(shot)],
        env=dict(os.environ, DISPLAY=display), capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "clip (" in done.stdout
    volume, tf = demo_scene()
    state = ViewState(volume.extent, Camera.fit(volume.extent, width=64, height=64), Sampling())
    for event in parse_script(script):
        state.apply(event)
    c, s = state.frame_options()
    assert len(s.clipping.planes) == 1
    with Renderer() as r:
        rgba = r.render(volume, state.camera(), replace_tf(c, tf), s).image
        whole = r.render(volume, state.camera(), replace_tf(c, tf), Sampling()).image
    with Image.open(shot) as im:
        got = np.asarray(im.convert("RGB")).astype(int)
    expect = image.to_display(rgba, background=(0.0, 0.0, 0.0)).astype(int)
    assert np.abs(got - expect).max() <= 1
    assert np.abs(rgba - whole).max() > 0.1                     # the plane does cut


def replace_tf(classification, tf):
    from dataclasses import replace
    return replace(classification, tf=tf)


@pytest.mark.parametrize("command", ["render", "turntable", "view"])
def test_help_states_the_clipping_units(command, capsys):
    from slicer.app.cli import main
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for needle in ("--crop X0 X1 Y0 Y1 Z0 Z1", "node indices", "--crop-units {voxel,world}",
                   "--clip NX NY NZ D", "NX*x + NY*y + NZ*z >= D", "world units"):
        assert needle in text, needle
