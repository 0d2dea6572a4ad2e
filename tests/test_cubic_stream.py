"""filter="cubic"/"bspline" with streamed bricks and block renders: coefficient windows.

A cubic window (slicer.gl.streaming.upload_coefficient_window) holds the B-spline coefficients
of its nodes plus the spline's support (slicer.gl.streaming.coefficient_nodes), prefiltered
over the window plus prefilter.HALO nodes ("cubic") or the data themselves ("bspline").
References: the in-memory cubic frame (one whole-volume coefficient texture).  What differs:

* the coefficients, by prefilter_block's truncation (measured 2.2e-7 of max |data| at
  HALO = 12, tests/test_prefilter.py; "bspline": none);
* the texture coordinate of a node index, ``(x - lo + offset) / w`` of a window against
  ``(x + 1.5) / (n + 2)`` of the whole texture, which float32 rounds differently, as for
  linear windows (tests/test_streaming.py).

"bspline" (no prefilter error) streams with errors of the same size as "cubic", so the
coordinate rounding dominates; the tolerances below are the measured maxima (2
cameras, 48², CT phantom 40x36x30) times about 3: streamed over/under <= 5.4e-6, lit
<= 1.6e-5, mip <= 2.0e-6, xray <= 3.0e-7; window blocks <= 4.3e-6 unlit, 1.6e-5 lit (3e-7 with the
whole-volume texture, as linear blocks).
"""
from dataclasses import replace

import functools
import numpy as np
import pytest

from preint import get_preset
from slicer.engine import renderer as renderer_module
from slicer.planning.blocks import composite, ordered_blocks
from slicer.gl.gllimits import GlLimits
from slicer.gl.gpu import coefficient_data
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

# All Sampling() here: block renders and bit-for-bit streamed frames: one slab per fragment, as in test_streaming.
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.gl.passes import finish
from tests.test_blocks import assert_blocks_match  # noqa: E402
from slicer.numeric.prefilter import HALO, prefilter
from slicer.engine.renderer import Renderer
from slicer.gl.streaming import (CoefficientArray, WindowCache, coefficient_block, coefficient_nodes,
                              texture_footprint)
from slicer.io.synthetic import ct_head
from slicer.model.volume import Volume
from .test_streaming import stream_cameras as _cams

SMALL_BUDGET = 200_000          # bytes: a few 8^3-brick coefficient windows; ~150 are drawn
TOL = {"over": 2e-5, "lit": 5e-5, "mip": 6e-6, "xray": 1e-6}
BLOCK_TOL = 1e-6                # blocks from the whole-volume texture (test_blocks' TOL)
BLOCK_WINDOW_TOL = {False: 1e-5, True: 5e-5}   # coefficient window blocks: unlit / lit,
                                               # measured <= 4.3e-6 / 1.6e-5

CASES = {
    "over": (dict(tf="ct-bone"), dict()),
    "lit": (dict(tf="ct-bone", lighting=True), dict()),
    "mip": (dict(), dict(compositing="mip")),
    "xray": (dict(), dict(compositing="xray")),
}


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(40, 36, 30))


def _classification(spec):
    if "tf" not in spec:
        return Classification()
    return Classification(tf=get_preset(spec["tf"]), table_size=64,
                          lighting=Lighting() if spec.get("lighting") else None)


def _render(renderer, vol, cam, cls, sampling, budget):
    renderer.memory_budget_bytes = budget
    try:
        return renderer.render(vol, cam, cls, sampling)
    finally:
        renderer.memory_budget_bytes = 2 ** 31


def test_coefficient_blocks_are_the_whole_volume_coefficients(head):
    """Windows of coefficient nodes (pads at -1 and n included) against the whole-volume texels."""
    for filt, tol in (("cubic", 1e-6), ("bspline", 0.0)):
        full = coefficient_data(head, filt)          # nodes -1 .. n
        scale = np.abs(head.data).max()
        for lo, hi in [((0, 0, 0), (39, 35, 29)), ((3, 5, 7), (20, 30, 29)), ((30, 20, 10), (39, 35, 20))]:
            for lit in (False, True):
                clo, chi = coefficient_nodes(head, lo, hi, lit=lit)
                assert all(c == max(a - 1 - lit, -1) for c, a in zip(clo, lo))
                assert all(c == min(b + 1 + lit, n) for c, b, n in zip(chi, hi, head.shape_xyz))
                coef, read = coefficient_block(head, filt, clo, chi)
                want = full[clo[2] + 1:chi[2] + 2, clo[1] + 1:chi[1] + 2, clo[0] + 1:chi[0] + 2]
                assert coef.dtype == np.float32 and coef.shape == want.shape
                assert np.abs(coef - want).max() <= tol * scale, (filt, lo, hi)
                assert read > 0


def test_coefficient_array_is_the_prefilter_read_by_blocks(head):
    lazy = CoefficientArray(head.data)
    whole = prefilter(head.data)
    scale = np.abs(head.data).max()
    assert lazy.shape == head.data.shape and lazy.dtype == np.float32
    for sl in [np.s_[0:8, :, :], np.s_[5:17, 3:30, 0:40], np.s_[22:30, :, 35:40]]:
        err = np.abs(lazy[sl] - whole[sl]).max()
        assert err <= 1e-6 * scale, (sl, err / scale)


def test_in_memory_cubic_frames_keep_their_bits(gl_session, head, monkeypatch):
    """coef_at's window shift: with the whole texture (shift 0) the shader's previous formula
    ``(x + 1.5) / u_coef_shape`` gives the same image, bit for bit."""
    cams = _cams(head)
    runs = [(_classification(CASES[c][0]), Sampling(filter=f, bricks=b, **CASES[c][1]))
            for c in ("over", "lit", "mip") for f in ("cubic", "bspline") for b in (None, 8)]
    with Renderer(ctx=gl_session) as r:
        now = [r.render(head, cam, cls, s).image for cls, s in runs for cam in cams]
    sources = renderer_module.program_sources
    new = "((x + 1.5) - u_coef_shift) / u_coef_shape"

    def before(name, defines):
        vertex, fragment = sources(name, defines)
        assert "FILTER_CUBIC" not in defines or new in fragment
        return vertex, fragment.replace(new, "(x + 1.5) / u_coef_shape")

    monkeypatch.setattr(renderer_module, "program_sources", before)
    with Renderer(ctx=gl_session) as r:
        then = [r.render(head, cam, cls, s).image for cls, s in runs for cam in cams]
    for a, b in zip(now, then):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("filt", ["cubic", "bspline"])
@pytest.mark.parametrize("case", list(CASES))
def test_streamed_cubic_frames_match_in_memory_frames(renderer, head, filt, case):
    spec, kw = CASES[case]
    cls = _classification(spec)
    for cam in _cams(head):
        memory = renderer.render(head, cam, cls, Sampling(bricks=8, filter=filt, **kw))
        assert memory.info.streaming is None and memory.image[..., 3].max() > 0.3
        small = _render(renderer, head, cam, cls, Sampling(bricks=8, filter=filt, streaming=True, **kw),
                        SMALL_BUDGET)
        info = small.info.streaming
        # Windows were evicted (more went up than the cache holds); the cache stayed in budget.
        assert info.uploaded_bytes > SMALL_BUDGET
        assert info.cached_bytes <= info.peak_bytes <= SMALL_BUDGET
        # The streamed frame skips on the coefficients' ranges too (prefiltered per z window).
        assert small.info.bricks.skipped == memory.info.bricks.skipped
        err = np.abs(small.image - memory.image).max()
        assert err <= TOL[case], (filt, case, cam.projection, err)
        large = _render(renderer, head, cam, cls, Sampling(bricks=8, filter=filt, streaming=True, **kw), 2 ** 28)
        assert np.array_equal(large.image, small.image)


@pytest.mark.parametrize("filt", ["cubic", "bspline"])
def test_a_whole_volume_coefficient_window_is_bit_identical(renderer, head, filt):
    """One brick: its window's coefficient nodes are -1 .. n, the whole texture's mapping."""
    for case in ("over", "lit", "mip"):
        spec, kw = CASES[case]
        cls = _classification(spec)
        for cam in _cams(head):
            memory = renderer.render(head, cam, cls, Sampling(bricks=64, filter=filt, **kw)).image
            streamed = renderer.render(head, cam, cls, Sampling(bricks=64, filter=filt, streaming=True, **kw))
            assert streamed.info.streaming.uploads + streamed.info.streaming.hits >= 1
            assert np.array_equal(streamed.image, memory), (filt, case)


def test_streamed_cubic_frames_skip_on_the_coefficients(renderer, head):
    """Air around the head: the streamed frame's ranges (CoefficientArray, prefiltered per z
    window) skip the bricks the in-memory frame's (the whole-volume coefficients) skip."""
    air = Volume(np.pad(head.data, ((4, 4), (12, 12), (12, 12)), constant_values=-1000),
                 spacing=head.spacing, name="head in air")
    cls = _classification(dict(tf="ct-bone"))
    for filt in ("cubic", "bspline"):
        for cam in _cams(air):
            memory = renderer.render(air, cam, cls, Sampling(bricks=8, filter=filt))
            streamed = _render(renderer, air, cam, cls, Sampling(bricks=8, filter=filt, streaming=True),
                               SMALL_BUDGET)
            assert streamed.info.bricks.skipped == memory.info.bricks.skipped > 20
            assert np.abs(streamed.image - memory.image).max() <= TOL["over"]


def test_a_cubic_volume_over_the_budget_streams_within_it(renderer, head):
    """streaming=None: the coefficient texture (42x38x32 x 4 bytes = 204 288) is over the budget."""
    cls = _classification(dict(tf="ct-bone", lighting=True))
    cam = _cams(head)[1]
    budget = 200_000                     # holds three 16-brick windows (25^3 R32F texels, lit)
    frame = _render(renderer, head, cam, cls, Sampling(filter="cubic", bricks=16), budget)
    info = frame.info.streaming
    assert info is not None and "cubic coefficient texture (0.2 MiB)" in info.reason
    assert info.peak_bytes <= budget and info.cached_bytes <= budget
    memory = renderer.render(head, cam, cls, Sampling(filter="cubic", bricks=frame.info.bricks.size))
    assert memory.info.streaming is None
    assert np.abs(frame.image - memory.image).max() <= TOL["lit"]


def test_coefficient_windows_count_their_texture_bytes(ctx, head):
    limits = GlLimits.of(ctx)
    lo, hi = (0, 0, 0), (9, 9, 9)
    cache = WindowCache(ctx, 2 ** 24, limits=limits)
    unlit = cache.window(head, lo, hi, filter="cubic")
    lit = cache.window(head, lo, hi, gradient=True, filter="cubic")
    assert unlit.coef_lo == (-1, -1, -1) and unlit.coef_shape == (12, 12, 12)
    assert lit.coef_shape == (13, 13, 13) and lit.gradient is None     # the shader differentiates
    assert unlit.nbytes == texture_footprint((12, 12, 12), 4, limits)
    assert lit.nbytes == texture_footprint((13, 13, 13), 4, limits)
    assert cache.nbytes == unlit.nbytes + lit.nbytes and cache.uploads == 2
    assert unlit.uniforms["u_coef_shift"] == (0.0, 0.0, 0.0)
    inner = cache.window(head, (8, 8, 8), (20, 20, 20), filter="bspline")
    assert inner.coef_lo == (7, 7, 7) and inner.uniforms["u_coef_shift"] == (8.0, 8.0, 8.0)
    assert cache.window(head, lo, hi, filter="cubic") is unlit and cache.hits == 1
    cache.set_budget(lit.nbytes)         # the budget holds: least recently used out
    assert cache.nbytes <= lit.nbytes
    cache.release()


def _blocks_image(renderer, vol, cam, cls, sampling, splits, texture):
    blocks = ordered_blocks(vol, cam, sampling.bricks, splits)
    images = [renderer.render(vol, cam, cls, sampling, block=b, block_texture=texture).image for b in blocks]
    return finish(composite(images, sampling.compositing), sampling.compositing)


@pytest.mark.parametrize("filt", ["cubic", "bspline"])
@pytest.mark.parametrize("case", list(CASES))
def test_composited_cubic_blocks_equal_the_bricked_frame(renderer, head, filt, case):
    spec, kw = CASES[case]
    cls = _classification(spec)
    sampling = Sampling(bricks=8, filter=filt, **kw)
    for cam in _cams(head):
        whole = renderer.render(head, cam, cls, sampling).image
        for splits in ((2, 1, 1), (2, 2, 1)):
            assert_blocks_match(_blocks_image(renderer, head, cam, cls, sampling, splits, "volume"), whole,
                                BLOCK_TOL, (filt, case, splits))
        assert_blocks_match(_blocks_image(renderer, head, cam, cls, sampling, (2, 2, 1), "window"), whole,
                            BLOCK_WINDOW_TOL[case == "lit"], (filt, case, cam.projection))


@pytest.mark.parametrize("lit", [False, True])
def test_a_cubic_window_block_reads_only_its_nodes_apron_and_halo(renderer, head, lit):
    """Voxels changed outside the block's nodes + apron + spline support + HALO: the same block image."""
    from slicer.planning.bricks import apron_nodes, box_bricks, brick_grid
    from slicer.planning.frameplan import plan
    cls = _classification(dict(tf="ct-bone", lighting=lit))
    sampling = Sampling(bricks=8, jitter=True, seed=2, filter="cubic")
    head = ct_head(shape=(80, 72, 30))      # wider than a block's window and two halos
    cam = _cams(head)[1]
    block = ((1, 1, 0), (2, 2, 1))
    grid = brick_grid(head, 8)
    apron = np.asarray(apron_nodes(2 * plan(head, cam, sampling).full_slab, head.spacing))
    inside = box_bricks(grid, block)
    n = np.asarray(head.shape_xyz)
    lo = np.maximum(grid.node_lo[inside].min(axis=0) - apron, 0)
    hi = np.minimum(grid.node_hi[inside].max(axis=0) + apron, n - 1)
    clo, chi = coefficient_nodes(head, lo, hi, lit=lit)
    rlo = np.maximum(np.asarray(clo) - HALO, 0)
    rhi = np.minimum(np.asarray(chi) + HALO, n - 1)
    assert np.any(rlo > 0) or np.any(rhi < n - 1)         # some voxels are poisoned
    poisoned = np.full_like(head.data, 3000)           # far above the data (and the TF's bone)
    sl = (slice(rlo[2], rhi[2] + 1), slice(rlo[1], rhi[1] + 1), slice(rlo[0], rhi[0] + 1))
    poisoned[sl] = head.data[sl]
    clean_vol = head
    other = Volume(poisoned, affine=head.affine, name="poisoned")
    # The range given: the poisoned volume's own is not the clean one's.
    cls = replace(cls, scalar_range=(float(head.data.min()), float(head.data.max())))
    clean = renderer.render(clean_vol, cam, cls, sampling, block=block).image
    assert clean[..., 3].max() > 0.1
    dirty = renderer.render(other, cam, cls, sampling, block=block).image
    assert np.array_equal(dirty, clean)
    # ... and a block whose window reaches the poison reads it: the test can fail.
    wide = ((0, 0, 0), (5, 5, 2))
    assert not np.array_equal(renderer.render(other, cam, cls, sampling, block=wide).image,
                              renderer.render(clean_vol, cam, cls, sampling, block=wide).image)


def test_streamed_cubic_frames_terminate_early_within_epsilon(gl_session, head):
    """Streamed termination (groups of bricks, the opaque mark between them) with coefficient
    windows: within epsilon of the unterminated streamed cubic frame.  Measured (ct-skin, rate 4,
    K = 16, eps = 1/64, windows evicted): 1.5e-2 orthographic, 1.1e-2 perspective; fragments
    0.61 and 0.50 of the unterminated frame."""
    cls = _classification(dict(tf="ct-skin"))
    eps = 1.0 / 64.0
    cam = _cams(head)[0]
    kw = dict(bricks=8, rate=4.0, termination_every=16, filter="cubic", streaming=True)
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        plain = _render(r, head, cam, cls, Sampling(**kw), SMALL_BUDGET)
        term = _render(r, head, cam, cls, Sampling(termination=True, termination_epsilon=eps, **kw),
                       SMALL_BUDGET)
    assert plain.image[..., 3].max() > 0.9 and term.info.streaming.uploaded_bytes > SMALL_BUDGET
    assert np.abs(term.image - plain.image).max() <= eps
    assert term.info.fragments < 0.75 * plain.info.fragments


def test_a_memory_mapped_volume_streams_cubic_without_a_whole_prefilter(tmp_path, renderer, head, monkeypatch):
    """A .npy memory map streams cubic frames equal to the array's, bit for bit, and no call of
    the prefilter covers the whole volume (ranges per z window, windows with their halo)."""
    import slicer
    from slicer.numeric import prefilter as prefilter_module
    head = ct_head(shape=(24, 24, 72))      # taller than a z window of bricks and two halos
    path = tmp_path / "head.npy"
    np.save(path, head.data)
    mapped = Volume(slicer.load_volume(path).data, affine=head.affine)
    cls = _classification(dict(tf="ct-bone", lighting=True))
    cam = _cams(head)[1]
    a = _render(renderer, head, cam, cls, Sampling(bricks=8, filter="cubic", streaming=True), SMALL_BUDGET)
    sizes = []
    real = prefilter_module.filter_axis

    def counted(arr, axis, z):
        sizes.append(arr.size)
        return real(arr, axis, z)

    monkeypatch.setattr(prefilter_module, "filter_axis", counted)
    b = _render(renderer, mapped, cam, cls, Sampling(bricks=8, filter="cubic", streaming=True), SMALL_BUDGET)
    assert a.image[..., 3].max() > 0.3 and np.array_equal(a.image, b.image)
    assert sizes and max(sizes) <= 0.65 * head.data.size      # measured 0.625 (a lit window)
