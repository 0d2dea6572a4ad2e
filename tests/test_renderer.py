"""The GL renderer against float64 references, on the real headless context.

References here are direct quadratures of the emission-absorption integral along
each pixel's ray (``ray_integral``), chord lengths from a numpy ray-box test,
and closed forms (constant volumes: ``α = 1 - exp(-τ L)``).
"""
import math

import numpy as np
import pytest

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.planning.frameplan import longest_chord
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import constant_volume, marschner_lobb, ramp_volume
from slicer.model.volume import Volume

TABLE_N = 64          # small tables keep baking fast; references sample the same n


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def varied_tf():
    """A TF with colour and extinction varying so that both matter (τ per world unit)."""
    return TransferFunction([0.0, 0.3, 0.65, 1.0],
                            [[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 1.0], [1.0, 1.0, 0.2]],
                            [0.05, 0.35, 0.1, 0.25])


def constant_tf(tau, color=(0.8, 0.5, 0.2)):
    return TransferFunction([0.0, 1.0], [color, color], [tau, tau])


def ray_box(camera, box_min, box_max):
    """Entry/exit ray parameters (float64) of every pixel's ray; chord = exit - entry (0 on a miss)."""
    o, d = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (box_min - o) / d, (box_max - o) / d
    near = np.nanmax(np.minimum(a, b), axis=-1)
    far = np.nanmin(np.maximum(a, b), axis=-1)
    near = np.maximum(near, 0.0)
    hit = far > near
    return o, d, np.where(hit, near, 0.0), np.where(hit, far, 0.0)


def away_from_silhouette(inside):
    """Pixels inside the box's image whose 8 neighbours are inside too.

    A pixel centre on the silhouette may be rasterised either way; one pixel in
    from it everything is determined.
    """
    pad = np.pad(inside, 1, constant_values=False)
    h, w = inside.shape
    out = inside.copy()
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out &= pad[dy:dy + h, dx:dx + w]
    return out


def ray_integral(colors, tau, t0, t1, length, points=8001):
    """Premultiplied RGBA of a segment whose normalised scalar runs linearly t0 -> t1 (float64).

    The TF is the n samples ``colors``/``tau`` with linear interpolation (as the
    table sees it).  Trapezoid quadrature on ``points`` nodes: error ~1e-7 here.
    """
    t0, t1, length = (np.atleast_1d(np.asarray(v, np.float64)) for v in (t0, t1, length))
    n = len(tau)
    w = np.linspace(0.0, 1.0, points)
    x = ((1 - w)[None, :] * t0[:, None] + w[None, :] * t1[:, None]) * (n - 1)
    grid = np.arange(n, dtype=np.float64)
    tt = np.interp(x, grid, tau)
    h = length[:, None] / (points - 1)
    phi = np.concatenate([np.zeros((len(t0), 1)), np.cumsum(0.5 * h * (tt[:, 1:] + tt[:, :-1]), axis=1)], axis=1)
    att = np.exp(-phi)
    out = np.empty((len(t0), 4))
    out[:, 3] = -np.expm1(-phi[:, -1])
    for ch in range(3):
        f = np.interp(x, grid, colors[:, ch]) * tt * att
        out[:, ch] = np.sum(0.5 * h * (f[:, 1:] + f[:, :-1]), axis=1)
    return out


def ramp_reference(camera, volume, tf, axis=2, covered_margin=1e-3):
    """Per-pixel reference for a ramp along ``axis`` (t = 0 on the low face, 1 on the high one)."""
    o, d, s0, s1 = ray_box(camera, volume.box_min, volume.box_max)
    ok = (s1 - s0) > covered_margin
    lo, ex = volume.box_min[axis], volume.extent[axis]
    p0, p1 = o + s0[..., None] * d, o + s1[..., None] * d
    t0, t1 = (p0[..., axis] - lo) / ex, (p1[..., axis] - lo) / ex
    colors, tau = tf.sample(TABLE_N)
    ref = np.zeros(camera.rays()[0].shape[:2] + (4,))
    ref[ok] = ray_integral(colors, tau, np.clip(t0[ok], 0, 1), np.clip(t1[ok], 0, 1), (s1 - s0)[ok])
    return ref, ok


# -- pre-integration: exact at any slice count ----------------------------------------------

@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_ramp_along_view_axis_exact_at_any_slice_count(ctx, renderer, slicing):
    vol = ramp_volume((9, 9, 17), axis="z")                     # extent 8 x 8 x 16
    cam = Camera(width=24, height=24, view_height=6.0, distance=30.0)
    tf = varied_tf()
    ref, ok = ramp_reference(cam, vol, tf)
    assert ok.all()
    for slices in (1, 3, 17, 64, 200):
        img = render(vol, cam, tf, slicing=slicing, slices=slices, table_size=TABLE_N, renderer=renderer).image
        err = np.abs(img - ref).max()
        assert err < 1e-3, (slices, err)
    assert renderer.last_info.slices == 200


@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_oblique_view_through_thin_slab_exact(ctx, renderer, slicing):
    # Wide thin slab: central rays enter the front face and leave the back face, path 4/cos θ.
    vol = ramp_volume((33, 33, 5), axis="z")                    # extent 32 x 32 x 4
    cam = Camera(width=32, height=32, azimuth=30.0, elevation=20.0, view_height=12.0, distance=60.0)
    tf = varied_tf()
    ref, ok = ramp_reference(cam, vol, tf)
    cos_t = math.cos(math.radians(30)) * math.cos(math.radians(20))
    _, _, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
    np.testing.assert_allclose((s1 - s0)[ok], 4 / cos_t, rtol=1e-12)   # all central rays
    for slices in (1, 4, 17, 60):
        img = render(vol, cam, tf, slicing=slicing, slices=slices, table_size=TABLE_N, renderer=renderer).image
        err = np.abs(img - ref)[ok].max()
        assert err < 1e-3, (slices, err)
        if slicing == "2d":
            assert renderer.last_info.stack_axis == "z"


def test_oblique_all_pixels_including_side_faces(ctx, renderer):
    # Rays entering/leaving through side faces exercise the cap and the exit clip.
    vol = ramp_volume((9, 13, 11), axis="y", spacing=(1.0, 0.5, 0.8))
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=-35.0, elevation=25.0)
    tf = varied_tf()
    ref, ok = ramp_reference(cam, vol, tf, axis=1)
    interior = away_from_silhouette(ok)
    for slicing, slices in (("3d", 7), ("3d", 50), ("2d", None)):
        img = render(vol, cam, tf, slicing=slicing, slices=slices, table_size=TABLE_N, renderer=renderer).image
        err = np.abs(img - ref)[interior]
        assert err.max() < 1e-3, (slicing, slices, err.max())
        assert np.all(img[~ok] == 0)


def test_perspective_ramp_within_length_interpolation_error(ctx, renderer):
    # Per-pixel slab lengths fall between table nodes: linear in length, measured 3e-4..7e-4.
    vol = ramp_volume((9, 13, 11), axis="y", spacing=(1.0, 0.5, 0.8))
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=-35.0, elevation=25.0,
                     projection="perspective", fov=50.0)
    tf = varied_tf()
    ref, ok = ramp_reference(cam, vol, tf, axis=1)
    inside = away_from_silhouette(ok)
    for slicing in ("3d", "2d"):
        for slices in (None, 3, 40):
            img = render(vol, cam, tf, slicing=slicing, slices=slices, table_size=TABLE_N, renderer=renderer).image
            err = np.abs(img - ref)[inside].max()
            assert err < 1.5e-3, (slicing, slices, err)


def test_longest_chord_bounds_every_pixel_ray():
    vol = ramp_volume((33, 17, 5), axis="z", spacing=(1.0, 1.5, 0.8))
    for projection in ("orthographic", "perspective"):
        for az, el in ((0, 0), (30, 20), (-75, 50), (160, -10)):
            cam = Camera.fit(vol.extent, width=64, height=64, azimuth=az, elevation=el,
                             projection=projection)
            _, _, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
            bound = longest_chord(vol, cam)
            assert bound >= (s1 - s0).max() * (1 - 1e-12)
            if projection == "orthographic":        # exact: attained by the central ray
                assert bound == pytest.approx((s1 - s0).max(), rel=0.05)


def test_back_to_front_equals_front_to_back(ctx, renderer):
    vol = marschner_lobb(17)
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=40.0, elevation=-25.0)
    tf = varied_tf()
    for slicing in ("3d", "2d"):
        for method in ("preint", "riemann"):
            over = render(vol, cam, tf, method=method, slicing=slicing, compositing="over",
                                   slices=40, table_size=TABLE_N, renderer=renderer).image
            under = render(vol, cam, tf, method=method, slicing=slicing, compositing="under",
                                    slices=40, table_size=TABLE_N, renderer=renderer).image
            assert over[..., 3].max() > 0.3
            np.testing.assert_allclose(under, over, atol=1e-4)


@pytest.mark.parametrize("method", ["preint", "riemann"])
@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_constant_volume_alpha_is_one_minus_exp_tau_chord(ctx, renderer, method, slicing):
    vol = constant_volume((9, 7, 12), 0.5, spacing=(1.0, 1.5, 0.7))
    tau, color = 0.3, np.array([0.8, 0.5, 0.2])
    tf = constant_tf(tau, color)
    # Axis-aligned views put box faces on slice planes (2d) or parallel to them (3d).
    views = [dict(), dict(azimuth=90.0), dict(azimuth=180.0), dict(elevation=90.0),
             dict(azimuth=27.0, elevation=-33.0)]
    for view in views:
        cam = Camera.fit(vol.extent, width=24, height=24, **view)
        _, _, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
        alpha = 1 - np.exp(-tau * (s1 - s0))
        for slices in (None, 5):
            img = render(vol, cam, tf, method=method, slicing=slicing, slices=slices,
                                  table_size=TABLE_N, renderer=renderer).image
            inside = away_from_silhouette((s1 - s0) > 0)
            err = np.abs(img[..., 3] - alpha)[inside]
            assert err.max() < 1e-4, (view, slices, err.max())
            rgb_err = np.abs(img[..., :3] - alpha[..., None] * color)[inside]
            assert rgb_err.max() < 1e-4, (view, slices, rgb_err.max())


def test_perspective_constant_volume_against_chords(ctx, renderer):
    vol = constant_volume((17, 17, 17), 0.5)
    tau = 0.15
    tf = constant_tf(tau)
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=20.0, elevation=15.0,
                     projection="perspective", fov=40.0)
    _, _, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
    alpha = 1 - np.exp(-tau * (s1 - s0))
    inside = away_from_silhouette((s1 - s0) > 0)
    for slicing in ("3d", "2d"):
        for method in ("preint", "riemann"):
            img = render(vol, cam, tf, method=method, slicing=slicing, slices=24,
                                  table_size=TABLE_N, renderer=renderer).image
            err = np.abs(img[..., 3] - alpha)[inside]
            assert err.max() < 1e-4, (slicing, method, err.max())
            assert renderer.last_info.max_slab_length > renderer.last_info.slab_spacing


def test_riemann_converges_to_preint(ctx, renderer):
    vol = ramp_volume((9, 9, 17), axis="z")
    cam = Camera(width=16, height=16, azimuth=10.0, view_height=4.0, distance=30.0)
    tf = varied_tf()
    ref, ok = ramp_reference(cam, vol, tf)
    pre = render(vol, cam, tf, slices=16, table_size=TABLE_N, renderer=renderer).image
    assert np.abs(pre - ref)[ok].max() < 1e-3
    errors = []
    for slices in (4, 16, 64, 256):
        img = render(vol, cam, tf, method="riemann", slices=slices, table_size=TABLE_N, renderer=renderer).image
        errors.append(float(np.abs(img - pre)[ok].max()))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[0] > 1e-2 and errors[-1] < 5e-3, errors


def test_roll_90_rotates_image(ctx, renderer):
    vol = marschner_lobb(17)
    tf = varied_tf()
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=25.0, elevation=15.0)
    for slicing in ("3d", "2d"):
        a = render(vol, cam, tf, slicing=slicing, slices=30, table_size=TABLE_N, renderer=renderer).image
        b = render(vol, cam.replace(roll=90.0), tf, slicing=slicing, slices=30,
                            table_size=TABLE_N, renderer=renderer).image
        rot = np.rot90(a, k=1, axes=(0, 1))
        diff = np.abs(b - rot)[2:-2, 2:-2]
        assert a[..., 3].max() > 0.3
        assert np.quantile(diff, 0.99) < 1e-4 and diff.max() < 2e-3, diff.max()


def test_no_slab_skipped_or_doubled_at_polygon_edges(ctx, renderer):
    # Where a plane meets a front face the cap hands its segment to the plane; pixel centres
    # near those lines (hundreds per frame here) must neither lose nor repeat a slab.
    vol = constant_volume((9, 13, 11), 0.5, spacing=(1.0, 0.5, 0.8))
    tau = 0.3
    tf = constant_tf(tau)
    worst = 0.0
    for view in (dict(azimuth=-35.0, elevation=25.0), dict(azimuth=45.0),
                 dict(azimuth=137.0, elevation=-41.0), dict(azimuth=10.0, elevation=80.0)):
        for projection in ("orthographic", "perspective"):
            cam = Camera.fit(vol.extent, width=96, height=96, projection=projection, **view)
            _, _, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
            alpha = 1 - np.exp(-tau * (s1 - s0))
            inside = away_from_silhouette((s1 - s0) > 0)
            for slicing, slices in (("3d", 7), ("3d", 64), ("2d", None), ("2d", 64)):
                img = render(vol, cam, tf, method="riemann", slicing=slicing, slices=slices, renderer=renderer).image
                worst = max(worst, float(np.abs(img[..., 3] - alpha)[inside].max()))
    # float32 geometry leaves ~1e-4 at grazing views; one lost or doubled slab here is >= 0.03.
    assert worst < 5e-4


# -- pixel centres, MIP / MinIP / X-ray --------------------------------------------------------

@pytest.mark.parametrize("axis", [0, 1])
def test_pixel_centres_match_camera_rays(ctx, renderer, axis):
    # MIP of a ramp along x (y) viewed along z is the ramp at the pixel centre's x (y).
    vol = ramp_volume((11, 9, 5), axis="xyz"[axis], spacing=(0.4, 0.5, 1.0))
    cam = Camera(width=40, height=24, view_height=4.4, distance=10.0)    # non-square
    img = render(vol, cam, None, compositing="mip", slices=3, renderer=renderer).image
    o, _ = cam.rays()
    t = (o[..., axis] - vol.box_min[axis]) / vol.extent[axis]
    inside = np.all((o[..., :2] > vol.box_min[:2] + 1e-6) & (o[..., :2] < vol.box_max[:2] - 1e-6), axis=-1)
    np.testing.assert_allclose(img[..., 0][inside], t[inside], atol=1e-4)
    np.testing.assert_array_equal(img[..., 3], inside.astype(np.float32))
    assert np.all(img[~inside] == 0)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_mip_minip_xray_of_ramp(ctx, renderer, projection):
    # Along any ray the ramp's t is linear: max/min at the ends, mean = average of the ends.
    vol = ramp_volume((9, 11, 13), axis="z", spacing=(1.0, 0.8, 0.6))
    cam = Camera.fit(vol.extent, width=24, height=24, azimuth=35.0, elevation=30.0,
                     projection=projection)
    o, d, s0, s1 = ray_box(cam, vol.box_min, vol.box_max)
    inside = away_from_silhouette((s1 - s0) > 0)
    t0 = (o[..., 2] + s0 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    t1 = (o[..., 2] + s1 * d[..., 2] - vol.box_min[2]) / vol.extent[2]
    expect = {"mip": np.maximum(t0, t1), "minip": np.minimum(t0, t1), "xray": 0.5 * (t0 + t1)}
    for slicing in ("3d", "2d"):
        for mode, want in expect.items():
            img = render(vol, cam, None, compositing=mode, slicing=slicing, slices=9, renderer=renderer).image
            err = np.abs(img[..., 0] - want)[inside]
            assert err.max() < 1e-4, (slicing, mode, err.max())
            assert np.all(img[..., 3][inside] == 1)
            np.testing.assert_array_equal(img[..., 0], img[..., 2])


def test_mip_of_known_volume_equals_max_along_ray(ctx, renderer):
    # A separable bump: max along a z ray at (x, y) is f(x) g(y) max_z h(z), attained at a node.
    nx, ny, nz = 11, 11, 9
    x, y, z = (np.linspace(-1, 1, n) for n in (nx, ny, nz))
    data = (np.exp(-x[None, None, :] ** 2) * (0.5 + 0.5 * y[None, :, None] ** 2)
            * (0.2 + 0.8 * np.exp(-4 * (z[:, None, None] - 0.3) ** 2)))
    vol = Volume(data.astype(np.float32), spacing=(2 / (nx - 1), 2 / (ny - 1), 2 / (nz - 1)))
    cam = Camera(width=nx, height=ny, view_height=2 * (1 + 1 / (ny - 1)), distance=5.0)
    img = render(vol, cam, None, compositing="mip", scalar_range=(0.0, 1.0),
                          slicing="2d", renderer=renderer).image
    # 2d default planes sit on the data slices; pixel centres sit on the nodes (image = grid).
    want = data.max(axis=0)[::-1]                     # row 0 is +y
    # Border pixel centres lie on the box's faces (either side of rasterisation): interior only.
    np.testing.assert_allclose(img[1:-1, 1:-1, 0], want[1:-1, 1:-1], atol=1e-5)


# -- data types ----------------------------------------------------------------------------

def test_integer_and_float_uploads_give_the_same_image(ctx, renderer):
    levels = np.round(marschner_lobb(17).data * 255).astype(np.int64)       # 0..255
    tf = varied_tf()
    cam = Camera.fit((16.0, 16.0, 16.0), width=24, height=24, azimuth=30.0, elevation=20.0)
    cases = [(levels.astype(np.float32) / 255, (0.0, 1.0)),
             (levels.astype(np.uint8), (0.0, 255.0)),
             (levels.astype(np.uint16) * 257, (0.0, 65535.0)),
             (np.round(levels * (32767 / 255)).astype(np.int16), (0.0, 32767.0))]
    images = []
    for data, rng in cases:
        vol = Volume(data, spacing=(1.0, 1.0, 1.0))
        images.append(render(vol, cam, tf, scalar_range=rng, slices=24, table_size=TABLE_N, renderer=renderer).image)
    assert images[0][..., 3].max() > 0.3
    for img in images[1:]:
        # int16 rounds the levels to 1/32767 of the range: a few 1e-5 in t.  (uint8 passes
        # only because it is uploaded as R16: llvmpipe filters R8 at 8 bits, error 3e-3.)
        np.testing.assert_allclose(img, images[0], atol=1e-4)


# -- tables, reuse, validation -------------------------------------------------------------

def test_given_table_matches_baked(ctx, renderer):
    from preint.table import bake
    vol = ramp_volume((9, 9, 9), axis="x")
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=10.0)
    tf = varied_tf()
    baked = render(vol, cam, tf, slices=8, table_size=TABLE_N, renderer=renderer).image
    lmax = renderer.last_info.max_slab_length
    table = bake(tf, size=TABLE_N, length_range=(lmax / 32, lmax), num_lengths=32)
    given = render(vol, cam, tf, slices=8, table=table, renderer=renderer).image
    np.testing.assert_allclose(given, baked, atol=1e-5)
    assert renderer.last_info.table.source == "given"
    short = bake(tf, size=TABLE_N, length_range=(lmax / 64, lmax / 2), num_lengths=8)
    with pytest.raises(InputError, match="table="):
        render(vol, cam, tf, slices=8, table=short, renderer=renderer).image
    with pytest.raises(InputError, match="scalar_range"):
        render(vol, cam, tf, slices=8, table=table, scalar_range=(0, 1), renderer=renderer).image
    with pytest.raises(InputError, match="method='riemann' would ignore"):
        render(vol, cam, tf, slices=8, table=table, method="riemann", renderer=renderer).image
    # A 2D table for the full slab length: full slabs exact, entry/exit pieces first order.
    flat = bake(tf, size=TABLE_N, length=lmax)
    img2d = render(vol, cam, tf, slices=8, table=flat, renderer=renderer).image
    np.testing.assert_allclose(img2d, baked, atol=1e-2)          # first-order pieces: ~3e-3 here
    with pytest.raises(InputError, match="2D table"):
        render(vol, cam.replace(projection="perspective"), tf, slices=8, table=flat, renderer=renderer).image


def test_cached_given_table_is_kept_alive(ctx, renderer):
    """Given tables are cached by id(); a freed table's id could name a new table's contents."""
    import gc
    import weakref

    from preint.table import bake
    vol = ramp_volume((9, 9, 9), axis="x")
    cam = Camera.fit(vol.extent, width=8, height=8)
    tf = varied_tf()
    render(vol, cam, tf, slices=8, table_size=TABLE_N, renderer=renderer).image
    lmax = renderer.last_info.max_slab_length
    table = bake(tf, size=TABLE_N, length_range=(lmax / 4, lmax), num_lengths=4)
    alive = weakref.ref(table)
    render(vol, cam, tf, slices=8, table=table, renderer=renderer).image
    del table
    gc.collect()
    assert alive() is not None


def test_2d_stacks_are_not_bound_by_the_3d_texture_limit(ctx, renderer):
    """A volume longer than GL_MAX_3D_TEXTURE_SIZE still fits 2D stacks (2D/layer limits)."""
    n3d = int(ctx.info["GL_MAX_3D_TEXTURE_SIZE"])
    if n3d + 1 > min(int(ctx.info["GL_MAX_TEXTURE_SIZE"]), 1 << 15):
        pytest.skip("this driver's 2D limit is not above its 3D limit")
    tau = 0.5
    vol = constant_volume((n3d + 1, 2, 2), 0.5, spacing=(1e-3, 1.0, 1.0))
    cam = Camera(width=4, height=4, view_height=0.5, distance=5.0)     # along -z: stack axis z
    tf = constant_tf(tau)
    img = render(vol, cam, tf, method="riemann", slicing="2d", table_size=TABLE_N, renderer=renderer).image
    np.testing.assert_allclose(img[..., 3], 1 - math.exp(-tau * 1.0), atol=1e-5)   # z extent 1
    with pytest.raises(InputError, match="GL_MAX_3D_TEXTURE_SIZE"):
        render(vol, cam, tf, method="riemann", slicing="3d", table_size=TABLE_N, renderer=renderer,
               streaming=False).image


def test_rate_spacing_is_view_independent_so_tables_are_reused(ctx, renderer):
    vol = marschner_lobb(17)
    tf = varied_tf()
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=5.0)
    render(vol, cam, tf, rate=1.5, table_size=TABLE_N, renderer=renderer).image
    first = renderer.last_info
    for az in (17.0, 44.0, 71.0):
        render(vol, cam.replace(azimuth=az, elevation=az / 3), tf, rate=1.5, table_size=TABLE_N, renderer=renderer).image
        assert renderer.last_info.slab_spacing == pytest.approx(vol.spacing[0] / 1.5, rel=1e-12)
        assert renderer.last_info.table.cached
        assert renderer.last_info.slices >= first["slices"]      # the depth grows off-axis
    render(vol, cam, tf, rate=np.int64(2), table_size=TABLE_N, renderer=renderer).image  # numpy whole numbers too
    assert renderer.last_info.slab_spacing == pytest.approx(vol.spacing[0] / 2, rel=1e-12)


def test_resources_are_reused_and_info_reported(ctx, renderer):
    vol = marschner_lobb(17)
    tf = varied_tf()
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=12.0)
    render(vol, cam, tf, slices=10, table_size=TABLE_N, renderer=renderer).image
    programs, vbo, tex = dict(renderer.programs), renderer.vertex_buffer, renderer.resources.volume_tex
    render(vol, cam.replace(azimuth=13.0), tf, slices=10, table_size=TABLE_N, renderer=renderer).image
    assert renderer.programs == programs and renderer.vertex_buffer is vbo and renderer.resources.volume_tex is tex
    info = renderer.last_info
    assert info["slices"] == 10 and info["planes"] == 10
    assert info["scalar_range"] == (0.0, 1.0) and info["scalar_range_source"]
    assert info["table"]["lengths"] == 32 and info["table"]["size"] == TABLE_N
    assert "3D table" in info["table"]["length_handling"]
    render(vol, cam.replace(azimuth=13.0), tf, slices=10, table_size=TABLE_N, renderer=renderer).image
    assert renderer.last_info.table.cached
    # rate: slabs per voxel of the finest spacing across the depth.
    render(vol, cam.replace(azimuth=0.0), tf, rate=2.0, table_size=TABLE_N, renderer=renderer).image
    assert renderer.last_info.slices == math.ceil(2.0 * vol.extent[2] / vol.spacing[2] - 1e-9)
    render(vol, cam, tf, slicing="2d", table_size=TABLE_N, renderer=renderer).image
    assert renderer.last_info.slices == 16                    # the data slices


@pytest.mark.parametrize("option, value", [
    ("slices", 0), ("slices", 2.5), ("slices", True), ("rate", 0.0), ("rate", float("nan")),
    ("method", "mc"), ("slicing", "4d"), ("compositing", "add"), ("table_method", "x"),
    ("length_samples", 1), ("table_size", 1)])
def test_bad_options_name_the_option(ctx, renderer, option, value):
    vol = constant_volume((3, 3, 3), 0.5)
    with pytest.raises(InputError, match=f"^{option}="):
        render(vol, Camera(width=4, height=4), varied_tf(), **{option: value}, renderer=renderer).image


def test_one_call_render_and_release(ctx):
    vol = constant_volume((5, 5, 5), 0.5)
    cam = Camera(width=8, height=8, view_height=2.0, distance=10.0)
    tf = constant_tf(0.5)
    img = render(vol, cam, tf, ctx=ctx, method="riemann").image
    np.testing.assert_allclose(img[4, 4, 3], 1 - math.exp(-0.5 * 4), atol=1e-5)
    r = Renderer(ctx=ctx, target_format="f2")
    half = render(vol, cam, tf, method="riemann", renderer=r).image
    np.testing.assert_allclose(half, img, atol=2e-3)           # RGBA16F: 11-bit mantissa
    r.release()
    r.release()
    with pytest.raises(InputError, match="released"):
        render(vol, cam, tf, renderer=r).image
    # The eye may be inside the volume (issue 13): drawing starts at the near plane.
    from slicer.planning.clipping import near_depth
    inside = render(vol, cam.replace(distance=0.5), tf, ctx=ctx, method="riemann").image
    np.testing.assert_allclose(inside[4, 4, 3], 1 - math.exp(-0.5 * (2.5 - near_depth(vol))), atol=1e-5)
    with pytest.raises(InputError, match="target_format"):
        Renderer(ctx=ctx, target_format="f8")
