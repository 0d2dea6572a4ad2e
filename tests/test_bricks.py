"""Bricked rendering (slicer.planning.bricks): same segments as unbricked, visibility order, skipping.

References: the unbricked renderer (bricks draw the same segments in the same
depth order: 1e-4 max abs, the rasteriser's snapping of sub-polygon edges aside),
closed forms (constant volume ``1 - exp(-tau chord)``, linear ramp), float64
brute force for brick ranges, emptiness and visibility order.
"""
from pathlib import Path

import functools
import numpy as np
import pytest

from preint import get_preset
from preint.errors import InputError
from slicer.planning.bricks import brick_grid, brick_ranges, empty_bricks, visibility_order
from slicer.model.camera import Camera
from slicer.planning.frameplan import box_view
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

# All Sampling() here: bricks' own mechanisms (skipping with 8-cell bricks, whose apron a
# packed frame grows 4-fold) one slab per fragment; packed bricks: test_slabs_per_fragment.
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import constant_volume, ct_head, ramp_volume

from .test_renderer import (TABLE_N, away_from_silhouette as _away_from_silhouette,
                            constant_tf as _constant_tf,
                            ramp_reference as _ramp_reference,
                            ray_box as _ray_box,
                            varied_tf as _tf)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MRI = [DATA / "mri_t1_small.nii.gz", DATA / "mri_colin27_t1.nii.gz"]


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(48, 48, 28))


def _cams(vol, size=64):
    return [Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0,
                       target=vol.center),
            Camera.fit(vol.extent, width=size, height=size, azimuth=200.0, elevation=-25.0,
                       projection="perspective", fov=35.0, target=vol.center)]


def _pair(renderer, vol, cam, cls, **sampling):
    base = renderer.render(vol, cam, cls, Sampling(**sampling)).image
    out = {}
    for comp_bricks in (8, 16):
        frame = renderer.render(vol, cam, cls, Sampling(bricks=comp_bricks, **sampling))
        assert frame.info.bricks.size == comp_bricks
        out[comp_bricks] = frame.image
    return base, out


@pytest.mark.parametrize("preset", ["ct-bone", "ct-skin", "ct-soft-tissue"])
def test_bricked_over_under_match_unbricked_on_the_phantom(ctx, renderer, head, preset):
    cls = Classification(tf=get_preset(preset), table_size=128)
    for cam in _cams(head):
        base = renderer.render(head, cam, cls, Sampling()).image
        assert base[..., 3].max() > 0.3
        for compositing in ("over", "under"):
            for size in (8, 16):
                img = renderer.render(head, cam, cls, Sampling(compositing=compositing, bricks=size)).image
                err = np.abs(img - base).max()
                assert err <= 1e-4, (preset, cam.projection, compositing, size, err)


@pytest.mark.parametrize("options", [
    dict(method="riemann"), dict(jitter=True, seed=3), dict(compositing="mip"),
    dict(compositing="minip"), dict(compositing="xray"), dict(lighting=Lighting()),
    dict(lighting=Lighting(), compositing="under", jitter=True), dict(split="nodes"),
    dict(lighting=Lighting(), method="riemann")])
def test_bricked_modes_match_unbricked(ctx, renderer, head, options):
    light = options.pop("lighting", None)
    comp = options.get("compositing", "over")
    tf = get_preset("ct-bone") if comp in ("over", "under") else None
    cls = Classification(tf=tf, table_size=128, lighting=light)
    for cam in _cams(head):
        base, bricked = _pair(renderer, head, cam, cls, **options)
        for size, img in bricked.items():
            err = np.abs(img - base).max(axis=-1)
            if options.get("jitter"):
                # Where a plane crosses the ray at the box's entry, the rasteriser's subpixel
                # snapping of a brick's (shorter) polygon edge may differ from the whole
                # polygon's, so the jittered cap ends one plane later and splits its
                # segment elsewhere: both integrate the ray, with different pieces.
                assert np.mean(err > 1e-4) <= 1e-3 and err.max() <= 2e-2, (options, cam.projection)
            else:
                assert err.max() <= 1e-4, (options, cam.projection, size)


@pytest.mark.skipif(not MRI[0].exists(), reason="needs ../shared/data (MRI scans)")
@pytest.mark.parametrize("path", MRI, ids=lambda p: p.name)
def test_bricked_matches_unbricked_on_mri(ctx, renderer, path):
    pytest.importorskip("nibabel")
    if not path.exists():
        pytest.skip(f"needs {path}")
    from slicer.io.readers import load_volume
    vol = load_volume(path)
    if max(vol.shape_xyz) > 96:
        vol = vol.downsample(int(np.ceil(max(vol.shape_xyz) / 96)))
    cls = Classification(tf=get_preset("mri-t1"), table_size=128)
    for cam in _cams(vol, size=48):
        base = renderer.render(vol, cam, cls, Sampling()).image
        for compositing in ("over", "under"):
            img = renderer.render(vol, cam, cls, Sampling(compositing=compositing, bricks=16)).image
            assert np.abs(img - base).max() <= 1e-4, (path.name, cam.projection, compositing)


def test_bricked_constant_volume_is_one_minus_exp_tau_chord(ctx, renderer):
    vol = constant_volume((19, 15, 23), 0.5, spacing=(1.0, 1.5, 0.7))
    tau, color = 0.3, np.array([0.8, 0.5, 0.2])
    cls = Classification(tf=_constant_tf(tau, color), table_size=TABLE_N)
    for view in (dict(), dict(azimuth=90.0), dict(azimuth=27.0, elevation=-33.0),
                 dict(azimuth=150.0, elevation=40.0, projection="perspective", fov=40.0)):
        cam = Camera.fit(vol.extent, width=32, height=32, **view)
        _, _, s0, s1 = _ray_box(cam, vol.box_min, vol.box_max)
        alpha = 1 - np.exp(-tau * (s1 - s0))
        inside = _away_from_silhouette((s1 - s0) > 0)
        for method in ("preint", "riemann"):
            for compositing in ("over", "under"):
                img = renderer.render(vol, cam, cls, Sampling(method=method, compositing=compositing,
                                                              bricks=4)).image
                assert np.abs(img[..., 3] - alpha)[inside].max() < 1e-4, (view, method, compositing)
                rgb = np.abs(img[..., :3] - alpha[..., None] * color)[inside]
                assert rgb.max() < 1e-4, (view, method, compositing)


def test_bricked_ramp_stays_exact(ctx, renderer):
    vol = ramp_volume((9, 9, 17), axis="z")
    tf = _tf()
    cls = Classification(tf=tf, table_size=TABLE_N)
    for view in (dict(elevation=90.0), dict(azimuth=30.0, elevation=60.0)):
        cam = Camera.fit(vol.extent, width=32, height=32, **view)
        ref, ok = _ramp_reference(cam, vol, tf)
        inside = _away_from_silhouette(ok)
        for compositing in ("over", "under"):
            img = renderer.render(vol, cam, cls, Sampling(compositing=compositing, bricks=4)).image
            assert np.abs(img - ref)[inside].max() < 1e-3, (view, compositing)


# -- empty-space skipping -------------------------------------------------------------------

@pytest.mark.parametrize("options", [
    dict(), dict(compositing="under"), dict(method="riemann"), dict(jitter=True, seed=1),
    dict(lighting=True), dict(compositing="xray"), dict(compositing="mip"), dict(compositing="minip")])
def test_skipping_empty_bricks_changes_no_pixel(ctx, renderer, head, options):
    light = Lighting() if options.pop("lighting", False) else None
    comp = options.get("compositing", "over")
    tf = get_preset("ct-bone") if comp in ("over", "under") else None
    # mip/xray skip bricks at the range's bottom (put it above the noisy air), minip at its
    # top (put it inside the soft tissue).
    ranges = {"minip": (-1000.0, -200.0), "mip": (-900.0, 2000.0), "xray": (-900.0, 2000.0)}
    cls = Classification(tf=tf, table_size=128, lighting=light, scalar_range=ranges.get(comp))
    for cam in _cams(head):
        full = renderer.render(head, cam, cls, Sampling(bricks=8, skip_empty=False, **options)).image
        frame = renderer.render(head, cam, cls, Sampling(bricks=8, **options))
        assert frame.info.bricks.skipped > 0, frame.info.bricks
        assert np.abs(frame.image - full).max() <= 1e-6, (options, cam.projection)


def test_brick_ranges_and_emptiness_against_brute_force():
    rng = np.random.default_rng(5)
    ramp = np.linspace(-1000.0, 2000.0, 17)[None, None, :] + rng.uniform(-50, 50, size=(13, 21, 17))
    data = np.clip(ramp, -1000, 2000).astype(np.int16)
    from slicer.model.volume import Volume
    vol = Volume(data, spacing=(1.0, 0.5, 2.0))
    grid = brick_grid(vol, 5)
    assert grid.counts == (4, 4, 3)
    apron = (2, 1, 0)
    lo, hi = brick_ranges(data, grid, apron)
    for b in range(grid.n):
        a0 = np.maximum(grid.node_lo[b] - apron, 0)
        a1 = np.minimum(grid.node_hi[b] + apron, np.array(vol.shape_xyz) - 1)
        block = data[a0[2]:a1[2] + 1, a0[1]:a1[1] + 1, a0[0]:a1[0] + 1].astype(np.float64)
        assert (lo[b], hi[b]) == (block.min(), block.max())
    # Emptiness: every TF sample a lookup in [t(min), t(max)] may read has zero extinction.
    ext = np.zeros(64)
    ext[60:] = 1.0
    e = empty_bricks(lo, hi, (-1000.0, 2000.0), ext)
    for b in range(grid.n):
        t0, t1 = [(v + 1000.0) / 3000.0 * 63 for v in (lo[b], hi[b])]
        reads = range(int(np.floor(t0)), int(np.ceil(t1)) + 1)
        assert e[b] == all(ext[j] == 0 for j in reads)
    assert e.any() and not e.all()


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_visibility_order_follows_every_ray(projection):
    vol = constant_volume((33, 25, 17), 0.5, spacing=(1.0, 1.3, 0.8))
    grid = brick_grid(vol, 6)
    rng = np.random.default_rng(2)
    for _ in range(6):
        cam = Camera.fit(vol.extent, width=24, height=24, azimuth=rng.uniform(0, 360),
                         elevation=rng.uniform(-80, 80), projection=projection, fov=50.0)
        view = box_view(vol, cam)
        rank = np.empty(grid.n, int)
        rank[visibility_order(grid, view, projection)] = np.arange(grid.n)
        o, d = cam.rays()
        o, d = o.reshape(-1, 3), d.reshape(-1, 3)
        s = np.linspace(0.0, 4 * cam.distance, 4000)
        for i in range(0, len(o), 7):
            pts = o[i] + s[:, None] * d[i]
            inside = np.all((pts > grid.box_min.min(0)) & (pts < grid.box_max.max(0)), axis=1)
            idx = np.clip(np.floor((pts[inside] - vol.box_min) / (6 * np.asarray(vol.spacing))),
                          0, np.array(grid.counts) - 1).astype(int)
            bricks = idx[:, 0] + grid.counts[0] * (idx[:, 1] + grid.counts[1] * idx[:, 2])
            if len(bricks) == 0:
                continue
            seq = bricks[np.r_[True, bricks[1:] != bricks[:-1]]]
            assert np.all(np.diff(rank[seq]) > 0), (projection, i)


def test_brick_options_are_checked():
    with pytest.raises(InputError, match="bricks"):
        Sampling(bricks=1)
    with pytest.raises(InputError, match="2D stacks stay unbricked"):
        Sampling(bricks=16, slicing="2d")
    with pytest.raises(InputError, match="skip_empty"):
        Sampling(bricks=16, skip_empty="yes")


# -- early ray termination ------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["ct-skin", "ct-bone"])
def test_early_termination_error_at_most_epsilon(ctx, renderer, head, preset):
    cls = Classification(tf=get_preset(preset), table_size=128)
    eps = 1.0 / 512.0
    for cam in _cams(head):
        base = renderer.render(head, cam, cls, Sampling()).image
        assert base[..., 3].max() > 1 - eps      # some pixels do terminate
        for options in (dict(), dict(bricks=8), dict(bricks=8, compositing="under"),
                        dict(bricks=8, termination_every=1), dict(method="riemann")):
            method = options.get("method", "preint")
            ref = base if method == "preint" else renderer.render(head, cam, cls, Sampling(method=method)).image
            img = renderer.render(head, cam, cls, Sampling(termination=True, **options)).image
            err = np.abs(img - ref).max()
            # What a terminated pixel leaves out is <= (1 - alpha) <= eps; 2e-6: front-to-back
            # versus back-to-front rounding.
            assert err <= eps + 2e-6, (preset, cam.projection, options, err)
        loose = renderer.render(head, cam, cls, Sampling(termination=True, termination_epsilon=0.05)).image
        assert 1e-3 < np.abs(loose - base).max() <= 0.05 + 2e-6


def test_termination_options_are_checked():
    with pytest.raises(InputError, match="termination works with compositing"):
        Sampling(termination=True, compositing="mip")
    with pytest.raises(InputError, match="termination_epsilon"):
        Sampling(termination=True, termination_epsilon=0.0)
    with pytest.raises(InputError, match="termination_every"):
        Sampling(termination=True, termination_every=0)


def test_cli_bricks_termination(ctx, tmp_path, capsys):
    from slicer.app.cli import main
    outs = []
    for extra in ([], ["--bricks", "8"], ["--bricks", "8", "--termination"]):
        out = tmp_path / f"r{len(extra)}.npy"
        assert main(["render", "synthetic:ct_head", "--tf", "ct-bone", "-o", str(out),
                     "--size", "32", "32", *extra]) == 0
        outs.append(np.load(out))
    assert np.abs(outs[1] - outs[0]).max() <= 1e-4
    assert np.abs(outs[2] - outs[0]).max() <= 1 / 512 + 2e-6
    assert main(["render", "synthetic:ct_head", "--tf", "ct-bone", "-o", str(tmp_path / "x.npy"),
                 "--bricks", "8", "--slicing", "2d"]) == 2
    assert "2D stacks stay unbricked" in capsys.readouterr().err


def test_planes_in_brick_faces_are_drawn_once():
    from types import SimpleNamespace
    from slicer.planning.bricks import brick_slices
    vol = constant_volume((9, 11, 17), 0.5, spacing=(1.0, 0.5, 0.7))
    grid = brick_grid(vol, 4)
    for axis in range(3):
        normal = np.eye(3)[axis]
        n = vol.shape_xyz[axis]
        # One plane on every node plane: brick faces, the box's faces, and the nodes between.
        fp = SimpleNamespace(normal=normal, d0=float(vol.box_min[axis]), delta=float(vol.spacing[axis]),
                             planes=n)
        order = visibility_order(grid, SimpleNamespace(view_direction=normal), "orthographic")
        verts, first, count = brick_slices(grid, order, fp, back_to_front=False)
        tri = verts.reshape(-1, 3, 3).astype(np.float64)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        depth = np.round((tri[:, 0, axis] - fp.d0) / fp.delta).astype(int)
        per_plane = np.bincount(depth, weights=area, minlength=n)
        cross = np.prod(np.delete(vol.extent, axis))
        np.testing.assert_allclose(per_plane, cross, rtol=1e-5)
        assert count.sum() == len(verts)


# -- bricks with clipping and the eye inside ----------------------------------------------------

def _clipped_scenes(vol, size=64):
    """(name, camera, Clipping or None): a crop box + an oblique plane (ortho, perspective), eye inside."""
    from slicer.model.options import Clipping
    nx, ny, nz = vol.shape_xyz
    crop = Clipping(crop=(3.5, nx - 6.2, 2.0, ny - 4.7, 1.3, nz - 3.1),
                    planes=[Clipping.plane(vol.center + np.array([2.0, -1.0, 0.5]), (0.6, -0.3, 0.74))])
    scenes = [(f"crop+plane {cam.projection}", cam, crop) for cam in _cams(vol, size)]
    for projection in ("perspective", "orthographic"):
        cam = Camera(width=size, height=size, distance=0.25 * float(np.min(vol.extent)),
                     target=vol.center + np.array([3.0, -2.0, 1.0]), view_height=0.6 * float(vol.extent[0]),
                     fov=60.0, projection=projection, azimuth=25.0, elevation=15.0)
        assert np.all(np.abs(cam.eye - vol.center) < 0.5 * np.asarray(vol.extent))   # the eye is inside
        scenes.append((f"eye inside {projection}", cam, None))
    return scenes


@pytest.mark.parametrize("preset", ["ct-bone", "ct-skin"])
def test_bricked_matches_unbricked_with_clipping_and_the_eye_inside(ctx, renderer, head, preset):
    cls = Classification(tf=get_preset(preset), table_size=128)
    for name, cam, clipping in _clipped_scenes(head):
        base = renderer.render(head, cam, cls, Sampling(clipping=clipping)).image
        assert base[..., 3].max() > 0.3 and (base[..., 3] == 0).mean() < 0.9, name
        for options in (dict(compositing="over"), dict(compositing="under"),
                        dict(termination=True, termination_epsilon=1e-6, termination_every=2)):
            for size in (8, 16):
                frame = renderer.render(head, cam, cls, Sampling(bricks=size, clipping=clipping, **options))
                b = frame.info.bricks
                assert b.drawn + b.skipped + b.outside == b.total, (name, b)
                assert size == 16 or b.outside > 0, (name, b)
                err = np.abs(frame.image - base).max()
                assert err <= 1e-4, (preset, name, options, size, err)
        # Default epsilon: what a terminated pixel leaves out is <= eps (2e-6: blend order rounding).
        img = renderer.render(head, cam, cls, Sampling(bricks=8, clipping=clipping, termination=True)).image
        assert np.abs(img - base).max() <= 1 / 512 + 2e-6, (preset, name)


@pytest.mark.parametrize("options", [
    dict(method="riemann"), dict(compositing="mip"), dict(compositing="minip"),
    dict(compositing="xray"), dict(lighting=Lighting()), dict(split="nodes"),
    dict(lighting=Lighting(), jitter=True, seed=2, compositing="under")])
def test_bricked_modes_match_unbricked_with_clipping(ctx, renderer, head, options):
    options = dict(options)
    light = options.pop("lighting", None)
    comp = options.get("compositing", "over")
    tf = get_preset("ct-bone") if comp in ("over", "under") else None
    cls = Classification(tf=tf, table_size=128, lighting=light)
    for name, cam, clipping in _clipped_scenes(head, size=48):
        base = renderer.render(head, cam, cls, Sampling(clipping=clipping, **options)).image
        for size in (8, 16):
            img = renderer.render(head, cam, cls, Sampling(bricks=size, clipping=clipping, **options)).image
            err = np.abs(img - base).max(axis=-1)
            if options.get("jitter"):
                # As test_bricked_modes_match_unbricked: a jittered cap may end one plane later.
                assert np.mean(err > 1e-4) <= 2e-3 and err.max() <= 2e-2, (options, name, size)
            else:
                assert err.max() <= 1e-4, (options, name, size, err.max())


def test_skipping_with_clipping_changes_no_pixel(ctx, renderer, head):
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    for name, cam, clipping in _clipped_scenes(head, size=48):
        for options in (dict(), dict(compositing="under"), dict(jitter=True, seed=4)):
            full = renderer.render(head, cam, cls, Sampling(bricks=8, skip_empty=False, clipping=clipping,
                                                            **options)).image
            frame = renderer.render(head, cam, cls, Sampling(bricks=8, clipping=clipping, **options))
            assert frame.info.bricks.skipped > 0, (name, frame.info.bricks)
            assert np.abs(frame.image - full).max() <= 1e-6, (name, options)
    xcls = Classification(scalar_range=(-900.0, 2000.0))
    for name, cam, clipping in _clipped_scenes(head, size=48):
        full = renderer.render(head, cam, xcls, Sampling(compositing="xray", bricks=8, skip_empty=False,
                                                         clipping=clipping)).image
        img = renderer.render(head, cam, xcls, Sampling(compositing="xray", bricks=8, clipping=clipping)).image
        assert np.abs(img - full).max() <= 1e-6, name


def test_bricks_outside_the_region_draw_nothing():
    from types import SimpleNamespace
    from slicer.planning.bricks import brick_slices
    vol = constant_volume((17, 13, 9), 0.5, spacing=(1.0, 1.0, 1.0))
    grid = brick_grid(vol, 4)
    normal = np.array([0.0, 0.0, 1.0])
    cut = np.array([[1.0, 0.0, 0.0, float(vol.box_min[0]) + 5.0]])      # keep x <= x0 + 5
    fp = SimpleNamespace(normal=normal, d0=float(vol.box_min[2]) + 0.5, delta=1.0, planes=8, polygon_cut=cut)
    order = visibility_order(grid, SimpleNamespace(view_direction=normal), "orthographic")
    verts, first, count = brick_slices(grid, order, fp, back_to_front=False)
    assert verts[:, 0].max() <= vol.box_min[0] + 5.0 + 1e-5
    beyond = grid.box_min[order, 0] >= vol.box_min[0] + 5.0
    assert count[beyond].sum() == 0 and count[~beyond].sum() == len(verts) > 0
    # The area per plane is the cut cross-section: 5 x ny.
    tri = verts.reshape(-1, 3, 3).astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    np.testing.assert_allclose(area, 8 * 5.0 * vol.extent[1], rtol=1e-5)


# -- MIP/MinIP bound skipping and the fragment count -------------------------------------------

def test_fragment_count_is_the_covered_area(ctx, gl_session):
    """A slab-free check of the occlusion count: one plane covering a known pixel area."""
    vol = constant_volume((9, 9, 9), 0.5, spacing=(1.0, 1.0, 1.0))
    cam = Camera.fit(vol.extent, width=40, height=40, elevation=0.0, azimuth=0.0)
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        frame = r.render(vol, cam, Classification(scalar_range=(0.0, 1.0)), Sampling(compositing="mip", slices=1))
        covered = int((frame.image[..., 3] > 0).sum())
        # One plane (the box's square cross-section) and the cap (its front face): 2 per covered pixel.
        assert frame.info.fragments == 2 * covered > 0
        assert Renderer(ctx=gl_session).render(vol, cam, Classification(scalar_range=(0.0, 1.0)), Sampling(
            compositing="mip", slices=1)).info.fragments is None


@pytest.mark.parametrize("compositing", ["mip", "minip"])
def test_bound_skipping_rejects_fragments_and_changes_no_pixel(ctx, gl_session, head, compositing):
    from slicer.model.options import Clipping
    cls = Classification(scalar_range=(-1000.0, 2000.0) if compositing == "mip" else (-1000.0, 100.0))
    crop = Clipping(crop=(2.5, 40.0, 3.0, 44.0, 1.0, 24.0))
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        for cam in _cams(head):
            for clipping in (None, crop):
                base = r.render(head, cam, cls, Sampling(compositing=compositing, clipping=clipping))
                full = r.render(head, cam, cls, Sampling(compositing=compositing, bricks=4, skip_empty=False,
                                                         clipping=clipping))
                frame = r.render(head, cam, cls, Sampling(compositing=compositing, bricks=4, clipping=clipping))
                b = frame.info.bricks
                assert "by bound" in b.skip_rule and b.groups > 1
                assert np.abs(frame.image - full.image).max() <= 1e-6, (cam.projection, clipping)
                # Bricked against unbricked: as test_bricked_modes_match_unbricked.
                assert np.abs(frame.image - base.image).max() <= 1e-4, (cam.projection, clipping)
                # Rejected before shading: fewer plane and cap fragments than drawing every brick
                # (the marking passes shade one fragment per pixel each).
                marks = (b.groups - 1) * cam.width * cam.height
                assert frame.info.fragments - marks < 0.97 * full.info.fragments, (
                    compositing, cam.projection, frame.info.fragments - marks, full.info.fragments)


def test_bound_groups_cover_the_bricks_in_order_with_loosest_bounds():
    from slicer.gl.boundskip import bound_groups
    rng = np.random.default_rng(7)
    count = rng.integers(0, 40, 200) * 3
    bound = np.sort(rng.uniform(0, 1, 200))[::-1]          # mip: decreasing
    groups = bound_groups(count, bound, groups=16)
    assert 1 < len(groups) <= 16
    ends = np.cumsum(count)
    starts = ends - count
    at = 0
    for first, n, g in groups:
        assert first == at and n > 0          # contiguous, nothing left out or drawn twice
        inside = (starts >= first) & (ends <= first + n) & (count > 0)
        assert inside.any() and g >= bound[inside].max()
        at = first + n
    assert at == count.sum()
    assert bound_groups(np.zeros(5, int), np.ones(5)) == ()
