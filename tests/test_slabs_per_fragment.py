"""Sampling(slabs_per_fragment=n): packed frames are the unpacked frame, drawing 1/n of the planes.

References: the unpacked frame (``slabs_per_fragment=1``) of the same options, the packed
frames of other ``n`` (jitter), the closed form ``1 - exp(-tau chord)`` of a constant volume
(no slab lost or doubled where a packed segment is cut), the unbricked packed frame, the
frame plan's own plane count and the occlusion query's fragment count.

Scenes: the Marschner-Lobb volume with a smooth TF (tight float-rounding bounds everywhere)
and the synthetic CT head (sharp tissue edges: a few interior pixels are sensitive to the
last bits of a sample position; the unpacked frame itself moves there by the same amount
when the camera turns by 1e-5 degrees, see ``_HEAD_PIXELS``).
"""
import math

import numpy as np
import pytest

from preint import get_preset
from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.planning.frameplan import plan, resolve_slabs_per_fragment, segment_cuts
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Clipping, Isosurfaces, Sampling
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import constant_volume, ct_head, marschner_lobb

from .test_streaming import stream_cameras as _cams    # an oblique orthographic and a perspective camera
from .test_streaming import CASES as STREAM_CASES, SMALL_BUDGET, stream_classification as _stream_classification
from .test_streaming import render_within_budget as _render_budget

#: Float rounding: the packed fragment cuts its slabs analytically where the unrasterised
#: planes lie, the unpacked one reads interpolated plane attributes.
TOL = 2e-5


@pytest.fixture(scope="module")
def ml():
    return marschner_lobb(33)


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(48, 48, 28))


def _smooth_tf():
    return TransferFunction([0.0, 0.3, 0.65, 1.0],
                            [[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 1.0], [1.0, 1.0, 0.2]],
                            [0.05, 0.35, 0.1, 0.25])


def _classification(options, tf):
    """``options`` less ``lighting``, and the Classification for its compositing mode."""
    options = dict(options)
    light = Lighting() if options.pop("lighting", False) else None
    comp = options.get("compositing", "over")
    if comp == "iso":
        return options, Classification(iso=Isosurfaces(values=[0.5]))
    return options, Classification(tf=tf if comp in ("over", "under") else None, table_size=128,
                                   lighting=light)


def _err(img, base, tol=TOL):
    """Per-pixel max abs difference: ``(max, pixels over tol)``."""
    err = np.abs(img - base).max(axis=-1)
    return float(err.max()), int((err > tol).sum())


# -- packed = unpacked on a smooth scene ---------------------------------------------------------

_MODES = [dict(), dict(compositing="under"), dict(method="riemann"), dict(lighting=True),
          dict(lighting=True, method="riemann", compositing="under"), dict(compositing="mip"),
          dict(compositing="minip"), dict(compositing="xray"), dict(compositing="iso"),
          dict(compositing="iso", split="nodes"), dict(split="nodes", lighting=True),
          dict(slicing="2d"), dict(slicing="2d", method="riemann", compositing="under"),
          dict(slicing="2d", lighting=True), dict(slicing="2d", compositing="xray"),
          dict(slicing="2d", compositing="mip")]


@pytest.mark.parametrize("options", _MODES, ids=lambda o: "-".join(f"{k}={v}" for k, v in o.items()) or "over")
def test_packed_frames_are_the_unpacked_frame(ctx, renderer, ml, options):
    options, cls = _classification(options, _smooth_tf())
    for cam in _cams(ml, size=40):
        frames = {n: renderer.render(ml, cam, cls, Sampling(slabs_per_fragment=n, **options)).image
                  for n in (1, 2, 3, 4, 8, 16)}
        assert frames[1][..., 3].max() > 0.3
        for n in (2, 3, 4, 8, 16):
            err, over = _err(frames[n], frames[1])
            # Where a plane's polygon edge crosses a pixel centre (the box's silhouette, and inside
            # the image where rays leave the box through a plane's outline) the unpacked frame
            # has the rasteriser decide whether the next plane ends the segment; the packed one
            # cuts analytically.  Measured (1600 pixels): at most 8 pixels over 2e-5, all at
            # 3.8e-5 (3D orthographic "over", the same pixels for every n); 7.2e-5 (2D mip);
            # iso up to 5.3e-5 (5.5e-4 at 64 px: a hit found one plane apart).
            bound = 1e-3 if options.get("compositing") == "iso" else 1e-4
            assert over <= 10 and err <= bound, (options, cam.projection, n, err, over)
        for n in (3, 4, 8, 16):
            # Packed frames cut at the same planes.  Measured <= 1.1e-5 but one pixel (2.4e-5
            # minip, 2.2e-5 iso, 7.2e-5 2D mip: llvmpipe's 8-bit filter weights, where a
            # last-bit move of a coordinate steps the filtered value).
            err, over = _err(frames[n], frames[2])
            assert over <= 1 and err <= 1e-4, (options, cam.projection, n, err, over)


# Pixels of the CT head whose last bits matter: the unpacked frame turned by 1e-5 degrees moves
# by up to 2.1e-4 at 11 pixels (lit, 64 px), the packed frames by up to 3.1e-4 at <= 9.
_HEAD_PIXELS, _HEAD_TOL = 12, 5e-4


@pytest.mark.parametrize("options", [dict(), dict(lighting=True), dict(lighting=True, method="riemann"),
                                     dict(lighting=True, slicing="2d"), dict(method="riemann", slicing="2d",
                                                                              compositing="under"),
                                     dict(lighting=True, split="nodes")],
                         ids=["over", "lit", "lit-riemann", "lit-2d", "riemann-2d-under", "lit-nodes"])
def test_packed_head_frames_are_the_unpacked_frame_in_bulk(ctx, renderer, head, options):
    options, cls = _classification(options, get_preset("ct-bone"))
    for cam in _cams(head, size=64):
        base = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=1, **options)).image
        for n in (2, 4, 8):
            err, over = _err(renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, **options)).image, base)
            # Measured: unlit 3.8e-5 at 1 pixel (2D riemann: 8.6e-5 at 4); lit up to 3.1e-4 (2D),
            # 2.6e-4 (3D) at <= 8 pixels; every other pixel within 2e-5.
            assert over <= _HEAD_PIXELS and err <= _HEAD_TOL, (options, cam.projection, n, err, over)


# -- jitter ------------------------------------------------------------------------------------

@pytest.mark.parametrize("options", [dict(), dict(method="riemann"), dict(compositing="xray"),
                                     dict(slicing="2d"), dict(lighting=True, split="nodes")],
                         ids=["over", "riemann", "xray", "2d", "lit-nodes"])
def test_jittered_packed_frames_agree_with_each_other(ctx, renderer, ml, head, options):
    """Packed jittered frames cut their caps at the same (jittered) planes: n=2 and n=4 agree.
    The unpacked jittered cap is split in two equal halves instead (FramePlan.cap_pieces), so
    the unpacked frame differs from both wherever the cap sees the volume: it is not the reference."""
    for vol, tf in ((ml, _smooth_tf()), (head, get_preset("ct-soft-tissue"))):
        opts, cls = _classification(options, tf)
        for cam in _cams(vol):
            two, four = (renderer.render(vol, cam, cls, Sampling(jitter=True, seed=3, slabs_per_fragment=n,
                                                                 **opts)).image for n in (2, 4))
            err, over = _err(four, two)
            if vol is ml:
                # Measured <= 7.8e-7 (against the unpacked frame: up to 2e-2 at ~1300 pixels, xray).
                assert err <= TOL, (options, cam.projection, err)
            elif "lighting" not in options:
                # Measured 3.5e-5 at 2 pixels (riemann), 2.9e-5 at 1 (2D), else <= 1e-5.
                assert over <= 4 and err <= 1e-4, (options, cam.projection, err, over)
            else:
                # Measured 5.3e-5 at 4 pixels (the head's sensitive pixels, as unjittered).
                assert over <= _HEAD_PIXELS and err <= _HEAD_TOL, (options, cam.projection, err, over)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("slicing", ["3d", "2d"])
@pytest.mark.parametrize("method", ["riemann", "preint"])
def test_jittered_packed_constant_volume_is_the_closed_form(ctx, renderer, projection, slicing, method):
    """No slab lost or doubled at the packed cuts (jittered planes, the cap's end, the exit)."""
    color, tau = np.array([0.8, 0.5, 0.2]), 0.7
    vol = constant_volume((9, 10, 11), 0.5)
    tf = TransferFunction([0.0, 1.0], [color] * 2, [tau, tau])
    cam = Camera.fit(vol.extent, width=48, height=40, azimuth=33, elevation=21, projection=projection)
    o, d = cam.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (vol.box_min - o) / d, (vol.box_max - o) / d
    near = np.maximum(np.nanmax(np.minimum(a, b), axis=-1), 0.0)
    chord = np.maximum(np.nanmin(np.maximum(a, b), axis=-1) - near, 0.0)
    hit = np.pad(chord > 0, 1)
    inside = np.ones_like(chord, bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            inside &= hit[dy:dy + chord.shape[0], dx:dx + chord.shape[1]]
    alpha = 1.0 - np.exp(-tau * chord)
    for n in (2, 3, 5):
        img = render(vol, cam, tf, method=method, slicing=slicing, slices=7, jitter=True, seed=3,
                     slabs_per_fragment=n, renderer=renderer).image
        # As test_jitter's unpacked bound: riemann exact for a constant TF at any segment length;
        # the pre-integrated table is linear in length between its nodes.  Slabs are about 2
        # units deep at tau 0.7: a lost or doubled one is far outside either bound.
        tol = 2e-5 if method == "riemann" else 1e-3
        assert np.abs(img[..., 3] - alpha)[inside].max() <= tol, n
        assert np.abs(img[..., :3] - alpha[..., None] * color)[inside].max() <= tol, n


# -- clipping, bricks, skipping, termination ------------------------------------------------------

_CROP = Clipping(crop=(5.0, 40.0, 4.0, 44.0, 2.0, 25.0))


def _oblique(head):
    return Clipping(planes=[Clipping.plane(head.center, (0.3, 1.0, 0.2))])


def test_packed_clipped_frames_are_the_unpacked_frame(ctx, renderer, head):
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    both = Clipping(crop=_CROP.crop, planes=_oblique(head).planes)
    for cam in _cams(head):
        for clipping in (_CROP, _oblique(head), both):
            base = renderer.render(head, cam, cls, Sampling(clipping=clipping, slabs_per_fragment=1)).image
            for n in (2, 4):
                err, over = _err(renderer.render(head, cam, cls, Sampling(clipping=clipping,
                                                                          slabs_per_fragment=n)).image, base)
                # The region's cut ends a packed segment as it ends an unpacked one.  Measured
                # 3.6e-5 at one pixel, else <= 2e-5.
                assert over <= 2 and err <= 1e-4, (cam.projection, clipping, n, err, over)


@pytest.mark.parametrize("options, n", [(dict(bricks=8), 2), (dict(bricks=4, method="riemann"), 4),
                                        (dict(bricks=8, compositing="under"), 3),
                                        (dict(bricks=8, compositing="mip"), 4),
                                        (dict(bricks=4, lighting=True), 2), (dict(bricks=8, clipping="oblique"), 8)],
                         ids=["over", "riemann-4", "under", "mip", "lit-4", "oblique"])
def test_packed_bricked_frames(ctx, renderer, head, options, n):
    options, cls = _classification(options, get_preset("ct-bone"))
    if options.get("clipping") == "oblique":
        options["clipping"] = _oblique(head)
    unbricked = {k: v for k, v in options.items() if k != "bricks"}
    skipped = 0
    for cam in _cams(head):
        base = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=1, **options)).image
        frame = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, **options))
        skipped += frame.info.bricks.skipped
        err, over = _err(frame.image, base)
        # As the unbricked frames (test_packed_head_frames_are_the_unpacked_frame_in_bulk);
        # measured 8.0e-5 at 1 pixel (lit), else <= 2e-5.
        assert over <= _HEAD_PIXELS and err <= _HEAD_TOL, (options, cam.projection, err, over)
        # The bricked-vs-unbricked bound (test_bricks); measured <= 3.4e-5 packed.
        flat = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, **unbricked)).image
        assert np.abs(frame.image - flat).max() <= 1e-4, (options, cam.projection)
        # The skipping apron grows by n slabs: skipping changes no pixel (measured: 0 exactly;
        # 106 / 67 bricks skipped lit-4, 32 / 17 riemann-4, 5 / 2 over).
        full = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, skip_empty=False, **options))
        assert full.info.bricks.skipped == 0
        assert np.abs(frame.image - full.image).max() <= 1e-6, (options, cam.projection)
    if options.get("compositing") != "mip" and n <= 4:
        # ct-bone's air bricks (mip skips by bound instead; an apron of 8 slabs reaches past
        # every air brick of this small head).
        assert skipped > 0


@pytest.mark.parametrize("options, n", [(dict(), 2), (dict(bricks=8), 4), (dict(compositing="under", bricks=8), 3),
                                        (dict(bricks=8, clipping="oblique"), 8)],
                         ids=["flat", "bricks", "under", "oblique"])
def test_packed_termination_stays_within_epsilon(ctx, renderer, head, options, n):
    options = dict(options)
    if options.get("clipping") == "oblique":
        options["clipping"] = _oblique(head)
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    for cam in _cams(head):
        ref = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=1, **options)).image
        exact = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, termination=True,
                                                         termination_epsilon=1e-6, **options)).image
        # test_adaptive's terminated-vs-full bound for epsilon 1e-6 (measured <= 1.5e-5, the
        # packed rounding).
        assert np.abs(exact - ref).max() <= 1e-4, (options, cam.projection)
        frame = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, termination=True, **options))
        full = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=n, **options)).image
        err = np.abs(frame.image - full).max()
        # The default epsilon 1/512 is what a terminated pixel may leave out (measured 1.4e-3 to
        # 1.9e-3), and termination did happen (over 1e-4).
        assert 1e-4 < err <= 1.0 / 512 + 1e-4, (options, cam.projection, err)


# -- fewer fragments --------------------------------------------------------------------------------

def test_packed_frames_shade_about_one_nth_of_the_plane_fragments(ctx, gl_session, ml, head):
    """The occlusion count is cap + planes (test_bricks: the cap is one fragment per covered
    pixel): the planes' share drops by about n."""
    vols = ((ml, Classification(tf=_smooth_tf(), table_size=128)),
            (head, Classification(tf=get_preset("ct-bone"), table_size=128)))
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        for vol, cls in vols:
            for cam in _cams(vol, size=40):
                for options in (dict(), dict(slicing="2d"), dict(bricks=8, skip_empty=False)):
                    base = r.render(vol, cam, cls, Sampling(slabs_per_fragment=1, **options))
                    covered = int((base.image[..., 3] > 0).sum())
                    planes = base.info.fragments - covered
                    assert planes > 10 * covered
                    for n in (2, 8):
                        frame = r.render(vol, cam, cls, Sampling(slabs_per_fragment=n, **options))
                        ratio = planes / (frame.info.fragments - covered)
                        # Measured ratio / n: 0.92-1.005 Marschner-Lobb, 0.89-0.98 head 3D, 0.69
                        # head 2D n=8 (ceil(planes / n) planes drawn, not of the planes' mean area).
                        assert 0.6 * n <= ratio <= 1.1 * n, (vol.shape_xyz, cam.projection, options, n, ratio)


# -- the frame plan -------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 3, 4, 8, 16])
def test_frame_plan_draws_planes_zero_mod_n(head, n):
    for cam in _cams(head):
        for options in (dict(), dict(slicing="2d"), dict(rate=0.7, bricks=8), dict(clipping=_CROP)):
            fp = plan(head, cam, Sampling(slabs_per_fragment=n, **options))
            one = plan(head, cam, Sampling(slabs_per_fragment=1, **options))
            assert fp.slabs_per_fragment == n and one.slabs_per_fragment == 1 and one.drawn_planes == one.planes
            assert fp.planes == one.planes and fp.drawn_planes == math.ceil(one.planes / n)
            np.testing.assert_array_equal(fp.depths, one.depths)         # depths holds every plane
            assert fp.n_cap == one.n_cap and np.array_equal(fp.vertices[:fp.n_cap], one.vertices[:one.n_cap])
            if n > 1:
                assert fp.n_planes < one.n_planes, (options, n)
            else:
                assert fp.n_planes == one.n_planes


def test_packed_segment_cuts_name_the_skipped_planes(head):
    """A packed jittered cap is cut at the planes, not in two equal halves (FramePlan.cap_pieces)."""
    assert "skipped planes" in segment_cuts(Sampling(slabs_per_fragment=2))
    assert "skipped planes" not in segment_cuts(Sampling(slabs_per_fragment=1))
    cam = _cams(head)[0]
    assert plan(head, cam, Sampling(jitter=True, slabs_per_fragment=1)).cap_pieces == 2
    assert plan(head, cam, Sampling(jitter=True, slabs_per_fragment=2)).cap_pieces == 1


# -- refusals ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, words", [
    (dict(slabs_per_fragment=0), "slabs_per_fragment=0 must be a whole number >= 1"),
    (dict(slabs_per_fragment=17), "slabs_per_fragment=17 is over the limit of 16"),
    (dict(slabs_per_fragment=2.5), "slabs_per_fragment=2.5 must be a whole number"),
    (dict(slabs_per_fragment=True), "slabs_per_fragment=True must be a whole number"),
    (dict(slabs_per_fragment="2"), "slabs_per_fragment='2' must be a whole number"),
    (dict(slabs_per_fragment=2, adaptive=0.01, bricks=8), "slabs_per_fragment=2 does not combine with adaptive")])
def test_slabs_per_fragment_is_validated(kw, words):
    with pytest.raises(InputError, match=words.replace(".", r"\.")):
        Sampling(**kw)


def test_whole_floats_are_taken():
    assert Sampling(slabs_per_fragment=2.0).slabs_per_fragment == 2
    assert type(Sampling(slabs_per_fragment=np.int64(3)).slabs_per_fragment) is int
    assert Sampling().slabs_per_fragment == "auto" and resolve_slabs_per_fragment(Sampling()) == 4


def test_auto_packs_four_where_packing_applies(ctx, renderer, head):
    """"auto" (the default): 4 slabs per fragment (block renders too); 1 with adaptive and texel_exact."""
    assert resolve_slabs_per_fragment(Sampling(bricks=8)) == 4 and resolve_slabs_per_fragment(Sampling(bricks=8, adaptive=0.1)) == 1
    assert resolve_slabs_per_fragment(Sampling(texel_exact=True)) == 1 and resolve_slabs_per_fragment(Sampling(slabs_per_fragment=2, bricks=8)) == 2
    cam = _cams(head, size=24)[0]
    cls = Classification(tf=get_preset("ct-bone"), table_size=64)
    auto = renderer.render(head, cam, cls, Sampling())
    four = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=4)).image
    assert auto.info.slabs_per_fragment == 4 and np.array_equal(auto.image, four)
    assert renderer.render(head, cam, cls, Sampling(bricks=8)).info.slabs_per_fragment == 4
    block = renderer.render(head, cam, cls, Sampling(bricks=8), block=((0, 0, 0), (1, 1, 1)))
    assert block.info.slabs_per_fragment == 4


def test_auto_streamed_packed_frames(ctx, renderer, head):
    cam = _cams(head, size=16)[0]
    cls = Classification(tf=get_preset("ct-bone"), table_size=64, lighting=Lighting())
    memory = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=2)).image
    renderer.memory_budget_bytes = 300_000          # the gradients alone take 518 400 bytes
    try:
        streamed = renderer.render(head, cam, cls, Sampling(slabs_per_fragment=2))
        assert streamed.info.streaming is not None and streamed.info.slabs_per_fragment == 2
        # Bricked and windowed against one texture: the streaming tests' lit bound.
        assert np.abs(streamed.image - memory).max() <= 2e-4
    finally:
        renderer.memory_budget_bytes = 2 ** 31
    assert renderer.render(head, cam, cls, Sampling(slabs_per_fragment=2)).info.streaming is None


# -- streamed frames --------------------------------------------------------------------------------


#: test_streaming's small budget, grown for windows that reach 3 slabs more (a lit jittered
#: window of 8-cell bricks is 0.20 MiB).
BUDGET = 3 * SMALL_BUDGET // 2


@pytest.mark.parametrize("case", list(STREAM_CASES))
def test_packed_streamed_frames_are_the_packed_in_memory_frames(renderer, case):
    """Windows reach n slabs further: with texel_exact a packed streamed frame (windows evicted)
    is the packed in-memory frame within issue 11's 1e-6 (measured: equal, or one float32 ulp
    at a few pixels, 6e-8, where the streamed cap's program rounds the loop's cut positions
    differently; unpacked frames are equal bit for bit, tests/test_streaming.py)."""
    vol = ct_head(shape=(40, 36, 30))            # test_streaming's head: SMALL_BUDGET evicts windows
    spec, kw = STREAM_CASES[case]
    cls = _stream_classification(spec)
    for cam in _cams(vol):
        memory = renderer.render(vol, cam, cls, Sampling(bricks=8, texel_exact=True, slabs_per_fragment=3, **kw))
        assert memory.info.streaming is None
        small = _render_budget(renderer, vol, cam, cls,
                               Sampling(bricks=8, streaming=True, texel_exact=True, slabs_per_fragment=3, **kw),
                               BUDGET)
        assert small.info.streaming.uploaded_bytes > BUDGET              # windows were evicted
        assert small.info.slabs_per_fragment == 3
        assert np.abs(small.image - memory.image).max() <= 1e-6, case
