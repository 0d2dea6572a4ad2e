"""Adaptive per-brick slab spacing (slicer.planning.adaptive): coverage, exactness, the spacing rule.

References: the uniform bricked frame (every brick at ``m = 1``), closed forms (constant
volume ``1 - exp(-tau chord)``, a linear ramp's float64 integral), the same frame with
every brick at ``m = 1`` (coverage: a constant volume does not depend on where its slabs
are cut, so any lost or doubled slab at a brick face shows), and a float64 loop over the
TF samples for the spacing rule.  Mixed spacings are forced per brick (``brick_steps=``).
"""
import functools
import numpy as np
import pytest

from preint import get_preset
from preint.errors import InputError
from slicer.planning.adaptive import brick_steps
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Clipping, Isosurfaces, Sampling

# All Sampling() here: adaptive frames draw one slab per fragment: the uniform frames they are compared with too.
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import constant_volume, ct_head, ramp_volume

from .test_renderer import (TABLE_N, away_from_silhouette as _away_from_silhouette,
                            constant_tf as _constant_tf,
                            ramp_reference as _ramp_reference,
                            ray_box as _ray_box,
                            varied_tf as _tf)


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(48, 48, 28))


@pytest.fixture(scope="module")
def big_head():
    """Large enough for 8-cell bricks of air and of plateaus beyond an apron of several slabs."""
    return ct_head(shape=(96, 96, 56))


def _same_but_entry_pixels(img, base, tol=1e-6, entry_tol=2e-5, entry_pixels=4):
    """Max abs error within ``tol`` except at most ``entry_pixels`` pixels within ``entry_tol``.

    Where a plane crosses a ray at the box's entry, the rasteriser may or may not give the
    pixel to a brick's polygon edge there (its subpixel snapping of the edge depends on the
    polygon's other vertices), so the cap ends one plane later (docs/bricks.md): the bricked
    frame itself differs from the unbricked one there.
    """
    err = np.abs(img - base).max(axis=-1)
    return (err > tol).sum() <= entry_pixels and err.max() <= entry_tol, (err.max(), (err > tol).sum())


def _cams(vol, size=64):
    return [Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0,
                       target=vol.center),
            Camera.fit(vol.extent, width=size, height=size, azimuth=200.0, elevation=-25.0,
                       projection="perspective", fov=35.0, target=vol.center)]


def _grid(vol, cells):
    return tuple(len(range(0, max(n - 1, 1), cells)) for n in vol.shape_xyz)


def _checker(vol, cells, steps=(1, 4)):
    """Brick steps alternating between ``steps`` like a 3D checkerboard (every face mixed)."""
    nx, ny, nz = _grid(vol, cells)
    b = np.arange(nx * ny * nz)
    parity = (b % nx + b // nx % ny + b // (nx * ny)) % 2
    return np.where(parity == 0, steps[0], steps[1]).astype(np.int64)


def _ones(vol, cells):
    return np.ones(int(np.prod(_grid(vol, cells))), np.int64)


# -- all bricks at m = 1: the uniform bricked frame ------------------------------------------

@pytest.mark.parametrize("options", [
    dict(), dict(compositing="under"), dict(method="riemann"), dict(compositing="mip"),
    dict(compositing="minip"), dict(compositing="xray"), dict(lighting=True),
    dict(lighting=True, method="riemann")])
def test_every_brick_at_one_is_the_uniform_bricked_frame(ctx, renderer, head, options):
    light = Lighting() if options.pop("lighting", False) else None
    comp = options.get("compositing", "over")
    tf = get_preset("ct-bone") if comp in ("over", "under") else None
    cls = Classification(tf=tf, table_size=128, lighting=light)
    for cam in _cams(head):
        base = renderer.render(head, cam, cls, Sampling(bricks=8, **options)).image
        for kw, steps in ((dict(adaptive_max=1), None), (dict(), _ones(head, 8))):
            frame = renderer.render(head, cam, cls, Sampling(bricks=8, adaptive=0.01, **kw, **options),
                                    brick_steps=steps)
            assert set(frame.info.bricks.steps) == {1}
            ok, err = _same_but_entry_pixels(frame.image, base)
            assert ok, (cam.projection, kw, err)


# -- closed forms with mixed spacings ------------------------------------------------------

def test_constant_volume_with_mixed_steps_is_one_minus_exp_tau_chord(ctx, renderer):
    vol = constant_volume((19, 15, 23), 0.5, spacing=(1.0, 1.5, 0.7))
    tau, color = 0.3, np.array([0.8, 0.5, 0.2])
    cls = Classification(tf=_constant_tf(tau, color), table_size=TABLE_N)
    steps = _checker(vol, 4)
    for view in (dict(), dict(azimuth=90.0), dict(azimuth=27.0, elevation=-33.0),
                 dict(azimuth=150.0, elevation=40.0, projection="perspective", fov=40.0)):
        cam = Camera.fit(vol.extent, width=32, height=32, **view)
        _, _, s0, s1 = _ray_box(cam, vol.box_min, vol.box_max)
        alpha = 1 - np.exp(-tau * (s1 - s0))
        inside = _away_from_silhouette((s1 - s0) > 0)
        for method in ("preint", "riemann"):
            for compositing in ("over", "under"):
                frame = renderer.render(vol, cam, cls, Sampling(method=method, compositing=compositing,
                                                                bricks=4, adaptive=0.01), brick_steps=steps)
                assert frame.info.bricks.steps == {1: 60, 4: 60}
                img = frame.image
                assert np.abs(img[..., 3] - alpha)[inside].max() < 1e-4, (view, method, compositing)
                rgb = np.abs(img[..., :3] - alpha[..., None] * color)[inside]
                assert rgb.max() < 1e-4, (view, method, compositing)


def test_linear_ramp_with_mixed_steps_stays_exact(ctx, renderer):
    vol = ramp_volume((9, 9, 17), axis="z")
    tf = _tf()
    cls = Classification(tf=tf, table_size=TABLE_N)
    for view in (dict(elevation=90.0), dict(azimuth=30.0, elevation=60.0),
                 dict(azimuth=-40.0, elevation=25.0, projection="perspective", fov=30.0)):
        cam = Camera.fit(vol.extent, width=32, height=32, **view)
        ref, ok = _ramp_reference(cam, vol, tf)
        inside = _away_from_silhouette(ok)
        for compositing in ("over", "under"):
            for steps in ((1, 4), (2, 8), (8, 1)):
                img = renderer.render(vol, cam, cls, Sampling(compositing=compositing, bricks=4, adaptive=0.01),
                                      brick_steps=_checker(vol, 4, steps)).image
                err = np.abs(img - ref)[inside].max()
                assert err < 1e-3, (view, compositing, steps, err)


def test_scalar_modes_with_mixed_steps_on_a_ramp(ctx, renderer):
    """xray (trapezoid: exact for the linear scalar), mip and minip (the ends) do not depend on
    where a ramp's rays are cut: mixed steps give the frame with every brick at one (xray to
    5e-5: llvmpipe's trilinear weights have 8 fractional bits, so the ramp between nodes is
    a staircase of 1/256 node steps and the trapezoid sees it where the samples move)."""
    vol = ramp_volume((17, 13, 21), axis="z")
    for view in (dict(azimuth=30.0, elevation=25.0), dict(azimuth=-50.0, elevation=10.0,
                                                          projection="perspective", fov=35.0)):
        cam = Camera.fit(vol.extent, width=32, height=32, **view)
        for comp in ("xray", "mip", "minip"):
            s = Sampling(compositing=comp, bricks=4, adaptive=0.01)
            ones = renderer.render(vol, cam, None, s, brick_steps=_ones(vol, 4)).image
            img = renderer.render(vol, cam, None, s, brick_steps=_checker(vol, 4, (1, 8))).image
            assert ones[..., 0].max() > 0.3
            tol = 5e-5 if comp == "xray" else 1e-6
            assert np.abs(img - ones).max() <= tol, (view, comp, np.abs(img - ones).max())


# -- coverage: no slab lost or doubled at brick faces ----------------------------------------

_COVERAGE_VIEWS = [dict(), dict(azimuth=90.0), dict(elevation=90.0), dict(azimuth=45.0),
                   dict(azimuth=27.0, elevation=-33.0), dict(azimuth=150.0, elevation=40.0, roll=10.0),
                   dict(azimuth=20.0, elevation=10.0, projection="perspective", fov=40.0),
                   dict(azimuth=0.0, elevation=0.0, projection="perspective", fov=30.0)]


@pytest.mark.parametrize("clipping", [None, Clipping(crop=(2.3, 14.6, 1.0, 11.2, 3.0, 19.5)),
                                      Clipping(planes=[Clipping.plane((9.0, 7.0, 11.0), (1.0, 0.4, -0.3))])])
def test_mixed_steps_cover_every_ray_once(ctx, renderer, clipping):
    vol = constant_volume((17, 13, 21), 0.5, spacing=(1.0, 1.0, 1.0))
    cls = Classification(tf=_constant_tf(0.4), table_size=TABLE_N)
    for view in _COVERAGE_VIEWS:
        cam = Camera.fit(vol.extent, width=40, height=40, **view)
        for rate in (1.0, 0.7):
            kw = dict(bricks=4, adaptive=0.01, rate=rate, clipping=clipping)
            ones = renderer.render(vol, cam, cls, Sampling(**kw), brick_steps=_ones(vol, 4)).image
            assert ones[..., 3].max() > 0.5
            for steps in ((1, 4), (4, 1), (2, 8)):
                img = renderer.render(vol, cam, cls, Sampling(**kw), brick_steps=_checker(vol, 4, steps)).image
                err = np.abs(img - ones).max(axis=-1)
                # A lost or doubled slab changes alpha by ~0.3 here.  Measured: <= 1e-6 but for
                # single pixels at the region's boundary (6.6e-5 on a perspective silhouette,
                # 7.4e-5 at the crop box's front face seen head-on), left to the rasteriser.
                assert err.max() <= 1e-4, (view, rate, steps, err.max())


def test_mixed_steps_with_the_eye_inside(ctx, renderer):
    vol = constant_volume((17, 13, 21), 0.5, spacing=(1.0, 1.0, 1.0))
    cls = Classification(tf=_constant_tf(0.4), table_size=TABLE_N)
    cam = Camera(width=40, height=40, projection="perspective", fov=60.0,
                 target=tuple(vol.center + np.array([2.0, -1.0, 1.0])), distance=3.0, azimuth=30.0,
                 elevation=15.0)
    assert np.all(np.abs(cam.eye - vol.center) < 0.5 * np.asarray(vol.extent))
    kw = dict(bricks=4, adaptive=0.01)
    ones = renderer.render(vol, cam, cls, Sampling(**kw), brick_steps=_ones(vol, 4)).image
    img = renderer.render(vol, cam, cls, Sampling(**kw), brick_steps=_checker(vol, 4)).image
    assert ones[..., 3].max() > 0.3
    assert np.abs(img - ones).max() <= 1e-4


# -- the spacing rule, skipping, other modes ---------------------------------------------------

def _steps_reference(raw_min, raw_max, lo, hi, colors, tau, full_slab, tol, m_max):
    out = []
    n = len(tau)
    for a, b in zip(raw_min, raw_max):
        t0, t1 = np.clip([(a - lo) / (hi - lo), (b - lo) / (hi - lo)], 0, 1)
        j = np.arange(int(np.floor(t0 * (n - 1))), int(np.ceil(t1 * (n - 1))) + 1)
        dc = (colors[j].max(axis=0) - colors[j].min(axis=0)).max()
        err = full_slab * max(tau[j].max() - tau[j].min(), tau[j].max() * dc)
        m = m_max
        while m > 1 and m * err > tol:
            m //= 2
        out.append(m)
    return np.array(out)


def test_spacing_rule_matches_a_loop_over_the_tf_samples():
    rng = np.random.default_rng(4)
    colors, tau = get_preset("ct-bone").sample(256)
    raw_min = rng.uniform(-1000, 2000, 500)
    raw_max = raw_min + rng.exponential(300, 500)
    raw_max[:20] = raw_min[:20]                           # flat bricks
    for tol in (1e-3, 0.02, 0.3):
        s = Sampling(bricks=8, adaptive=tol, adaptive_max=16)
        got = brick_steps(raw_min, raw_max, (-1000.0, 2000.0), s, 0.7, samples=(colors, tau))
        ref = _steps_reference(raw_min, raw_max, -1000.0, 2000.0, colors, tau, 0.7, tol, 16)
        assert np.array_equal(got, ref), tol
        assert set(np.unique(got)) <= {1, 2, 4, 8, 16}


def test_skipping_changes_no_adaptive_pixel(ctx, renderer, big_head):
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    head = big_head
    for cam in _cams(head):
        for options in (dict(), dict(compositing="under"), dict(method="riemann")):
            kw = dict(bricks=8, adaptive=0.05, **options)
            full = renderer.render(head, cam, cls, Sampling(skip_empty=False, **kw)).image
            frame = renderer.render(head, cam, cls, Sampling(**kw))
            assert frame.info.bricks.skipped > 0 and len(frame.info.bricks.steps) > 1, frame.info.bricks
            assert np.abs(frame.image - full).max() <= 1e-6, (cam.projection, options)


def test_adaptive_frames_draw_fewer_fragments_and_stay_close(ctx, gl_session, big_head):
    cls = Classification(tf=get_preset("ct-skin"), table_size=128)
    cam = _cams(big_head)[0]
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        base = r.render(big_head, cam, cls, Sampling(bricks=8, skip_empty=False))
        frame = r.render(big_head, cam, cls, Sampling(bricks=8, skip_empty=False, adaptive=0.05))
        ref = r.render(big_head, cam, cls, Sampling(bricks=8, rate=8.0))
    steps = frame.info.bricks.steps
    assert steps.get(8, 0) > 0 and steps.get(1, 0) > 0, steps
    assert frame.info.fragments < 0.8 * base.info.fragments, (frame.info.fragments, base.info.fragments)
    # Against a converged frame (8x the rate) the adaptive frame errs little more than uniform.
    err, err_uniform = (float(np.abs(f.image - ref.image).max()) for f in (frame, base))
    assert err <= err_uniform + 0.02, (err, err_uniform)


def test_termination_iso_and_clipping_with_adaptive_spacing(ctx, renderer, head):
    cam = _cams(head)[1]
    cls = Classification(tf=get_preset("ct-skin"), table_size=128)
    kw = dict(bricks=8, adaptive=0.05)
    ref = renderer.render(head, cam, cls, Sampling(**kw)).image
    term = renderer.render(head, cam, cls, Sampling(termination=True, termination_epsilon=1e-6, **kw)).image
    assert np.abs(term - ref).max() <= 1e-4
    iso = Classification(iso=Isosurfaces(values=[300.0]))
    steps = _checker(head, 8, (1, 1))
    base = renderer.render(head, cam, iso, Sampling(compositing="iso", bricks=8)).image
    img = renderer.render(head, cam, iso, Sampling(compositing="iso", **kw), brick_steps=steps).image
    assert np.abs(img - base).max() <= 2e-5
    crop = Clipping(crop=(5.0, 40.0, 4.0, 44.0, 2.0, 25.0), planes=[Clipping.plane(head.center, (0.3, 1.0, 0.2))])
    ones = renderer.render(head, cam, cls, Sampling(clipping=crop, **kw), brick_steps=_ones(head, 8)).image
    uni = renderer.render(head, cam, cls, Sampling(clipping=crop, bricks=8)).image
    assert np.abs(ones - uni).max() <= 2e-5


# -- options ------------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, words", [
    (dict(adaptive=0.0, bricks=8), "adaptive=0.0"), (dict(adaptive=-1, bricks=8), "tolerance > 0"),
    (dict(adaptive=float("nan"), bricks=8), "finite"), (dict(adaptive="x", bricks=8), "adaptive='x'"),
    (dict(adaptive=True, bricks=8), "adaptive=True"),
    (dict(adaptive=0.01), "bricks=None"), (dict(adaptive=0.01, bricks=8, jitter=True), "jitter"),
    (dict(adaptive=0.01, bricks=8, streaming=True), "streaming"),
    (dict(adaptive=0.01, bricks=8, filter="cubic"), "filter='cubic'"),
    (dict(adaptive=0.01, bricks=8, split="nodes"), "split='nodes'"),
    (dict(adaptive=0.01, bricks=8, adaptive_max=3), "power of two"),
    (dict(adaptive=0.01, bricks=8, adaptive_max=128), "adaptive_max=128"),
    (dict(adaptive_max=0), "adaptive_max=0"), (dict(adaptive_max=2.0), "adaptive_max=2.0")])
def test_adaptive_options_are_validated(kw, words):
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace(".", r"\.")):
        Sampling(**kw)


def test_adaptive_refusals_at_render(ctx, renderer, head):
    cam = _cams(head, size=16)[0]
    cls = Classification(tf=get_preset("ct-bone"), table_size=64)
    s = Sampling(bricks=8, adaptive=0.01)
    with pytest.raises(InputError, match="brick_steps must be"):
        renderer.render(head, cam, cls, s, brick_steps=np.full(3, 2))
    with pytest.raises(InputError, match="brick_steps must be"):
        renderer.render(head, cam, cls, s, brick_steps=np.full(len(_ones(head, 8)), 16))
    with pytest.raises(InputError, match="block= does not combine with adaptive"):
        renderer.render(head, cam, cls, s, block=((0, 0, 0), (1, 1, 1)))
    from preint import bake
    table = bake(get_preset("ct-bone"), size=32, length_range=(0.1, 10.0), num_lengths=4)
    with pytest.raises(InputError, match="given table= has none"):
        renderer.render(head, cam, Classification(table=table), s)


def test_texel_exact_with_adaptive_spacing(ctx, renderer, head):
    """texel_exact (trilinear in the shader) changes only value_at: mixed steps still cover every
    ray once on a constant volume, and every brick at one is the uniform texel-exact frame."""
    vol = constant_volume((17, 13, 21), 0.5, spacing=(1.0, 1.0, 1.0))
    cls = Classification(tf=_constant_tf(0.4), table_size=TABLE_N)
    cam = Camera.fit(vol.extent, width=40, height=40, azimuth=27.0, elevation=-33.0)
    s = Sampling(bricks=4, adaptive=0.01, texel_exact=True)
    ones = renderer.render(vol, cam, cls, s, brick_steps=_ones(vol, 4)).image
    img = renderer.render(vol, cam, cls, s, brick_steps=_checker(vol, 4)).image
    assert np.abs(img - ones).max() <= 1e-4
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    cam = _cams(head)[1]
    base = renderer.render(head, cam, cls, Sampling(bricks=8, texel_exact=True)).image
    frame = renderer.render(head, cam, cls, Sampling(bricks=8, adaptive=0.01, adaptive_max=1, texel_exact=True))
    ok, err = _same_but_entry_pixels(frame.image, base)
    assert ok, err
