"""Streamed bricks (slicer.gl.streaming): window textures, the LRU within the budget, the streamed draw.

References: the in-memory renderer (one texture).  A streamed frame draws the same
segments with the same data; what differs is the texture coordinate of a node index,
``(i - lo + 0.5) / shape`` of a window against ``(i + 0.5) / n`` of the whole texture,
which float32 rounds differently (the sampler's texel position moves by ~ulp(n), 2.4e-6
texels at n = 40).  So: a window that is the whole volume gives the in-memory image bit
for bit in every mode; a padded whole-volume window (only the mapping shifted) differs by
as much as real brick windows do; streamed frames with and without eviction are
identical; and streamed frames match in-memory ones to that rounding (stated tolerances).
"""
import functools
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from preint import get_preset
from preint.errors import InputError
from slicer.planning.bricks import brick_grid, brick_ranges
from slicer.model.camera import Camera
from slicer.numeric.gradients import node_gradients
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

# All Sampling() here: streamed and in-memory frames compared bit for bit and by windows: one slab per fragment
# (packed streamed frames: test_slabs_per_fragment).
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.engine.renderer import Renderer
from slicer.gl.gllimits import GlLimits
from slicer.gl.streaming import (WindowCache, brick_window, read_block, texture_footprint, upload_window,
                              window_apron, window_gradients, window_nbytes)
from slicer.io.synthetic import ct_head
from slicer.model.volume import Volume

#: Streamed vs in-memory: float32 texture-coordinate rounding (module docstring), amplified by
#: the TF's slope (classifying) and the normal's 1/|g| (lit).  Measured here: mip/minip/xray
#: <= 1.9e-6, over/under 3.5e-6, Riemann 1.1e-5, lit 3.6e-5.
ROUNDING_SCALAR = 5e-6
ROUNDING_UNLIT = 3e-5
ROUNDING_LIT = 1e-4
SMALL_BUDGET = 200_000          # bytes: ~6 brick windows of 8^3 bricks; 8 of ~150 drawn fit


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(40, 36, 30))


def stream_cameras(vol, size=48):
    return [Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0, target=vol.center),
            Camera.fit(vol.extent, width=size, height=size, azimuth=200.0, elevation=-25.0,
                       projection="perspective", fov=35.0, target=vol.center)]


CASES = {
    "over": (dict(tf="ct-bone"), dict()),
    "under": (dict(tf="ct-bone"), dict(compositing="under")),
    "riemann": (dict(tf="ct-bone"), dict(method="riemann")),
    "lit-jitter-nodes": (dict(tf="ct-bone", lighting=True), dict(jitter=True, split="nodes")),
    "lit-riemann-under": (dict(tf="ct-skin", lighting=True), dict(method="riemann", compositing="under")),
    "mip": (dict(), dict(compositing="mip")),
    "minip": (dict(), dict(compositing="minip")),
    "xray": (dict(), dict(compositing="xray")),
    "xray-jitter": (dict(), dict(compositing="xray", jitter=True)),
}


def stream_classification(spec):
    if "tf" not in spec:
        return Classification()
    return Classification(tf=get_preset(spec["tf"]), table_size=64,
                          lighting=Lighting() if spec.get("lighting") else None)


def render_within_budget(renderer, vol, cam, cls, sampling, budget):
    renderer.memory_budget_bytes = budget
    try:
        return renderer.render(vol, cam, cls, sampling)
    finally:
        renderer.memory_budget_bytes = 2 ** 31


@pytest.mark.parametrize("case", list(CASES))
def test_streamed_frames_match_in_memory_frames(renderer, head, case):
    spec, kw = CASES[case]
    cls = stream_classification(spec)
    tol = ROUNDING_LIT if spec.get("lighting") else ROUNDING_UNLIT if "tf" in spec else ROUNDING_SCALAR
    for cam in stream_cameras(head):
        memory = renderer.render(head, cam, cls, Sampling(bricks=8, **kw))
        assert memory.info.streaming is None
        small = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, streaming=True, **kw), SMALL_BUDGET)
        info = small.info.streaming
        assert info.reason == "streaming=True" and info.budget_bytes == SMALL_BUDGET
        # More went up in this frame than the cache can hold (windows were evicted), and the
        # cache never held more than the budget.
        assert info.uploaded_bytes > SMALL_BUDGET
        assert info.cached_bytes <= info.peak_bytes <= SMALL_BUDGET
        assert renderer._windows.nbytes <= SMALL_BUDGET
        np.testing.assert_allclose(small.image, memory.image, rtol=0, atol=tol)
        # The LRU changes nothing: a budget that holds every window gives the same bits.
        large = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, streaming=True, **kw), 2 ** 28)
        assert np.array_equal(large.image, small.image)


@pytest.mark.parametrize("case", list(CASES))
def test_texel_exact_streamed_frames_are_the_in_memory_frames_bit_for_bit(renderer, head, case):
    """With texel_exact, a window reads the whole texture's values: the same image, every bit.

    Against the texture unit's filtering (in memory) the image moves by the same float32
    rounding of the sampler's position as streamed frames do (the tolerances above).
    """
    spec, kw = CASES[case]
    cls = stream_classification(spec)
    tol = ROUNDING_LIT if spec.get("lighting") else ROUNDING_UNLIT if "tf" in spec else ROUNDING_SCALAR
    for cam in stream_cameras(head):
        unit = renderer.render(head, cam, cls, Sampling(bricks=8, **kw))
        memory = renderer.render(head, cam, cls, Sampling(bricks=8, texel_exact=True, **kw))
        assert memory.info.streaming is None
        assert memory.info.texel_exact and not unit.info.texel_exact
        small = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, streaming=True, texel_exact=True, **kw),
                        SMALL_BUDGET)
        assert small.info.streaming.uploaded_bytes > SMALL_BUDGET        # windows were evicted
        assert np.array_equal(small.image, memory.image), np.abs(small.image - memory.image).max()
        assert np.abs(memory.image - unit.image).max() <= tol


@pytest.mark.parametrize("case", list(CASES))
def test_a_whole_volume_window_is_bit_identical(renderer, head, case):
    """One brick: its window is the whole volume (the same mapping), so every bit agrees."""
    spec, kw = CASES[case]
    cls = stream_classification(spec)
    for cam in stream_cameras(head):
        memory = renderer.render(head, cam, cls, Sampling(bricks=64, **kw)).image
        streamed = renderer.render(head, cam, cls, Sampling(bricks=64, streaming=True, **kw))
        assert streamed.info.streaming.uploads + streamed.info.streaming.hits >= 1
        assert np.array_equal(streamed.image, memory)


def test_the_residual_is_the_coordinate_mapping_alone(ctx, renderer, head, monkeypatch):
    """The whole volume in one window padded by 3 nodes (only lo/shape change) differs like bricks do."""
    from slicer.gl import streaming
    cls = stream_classification(dict(tf="ct-bone"))
    cam = stream_cameras(head)[0]
    memory = renderer.render(head, cam, cls, Sampling(bricks=64)).image
    padded = Volume(np.pad(head.data, 3, mode="edge"), spacing=head.spacing)
    with ctx:                 # current again after the renderer's frame
        window = upload_window(ctx, padded, (0, 0, 0), tuple(n - 1 for n in padded.shape_xyz))
    window.lo = (-3, -3, -3)
    monkeypatch.setattr(streaming.StreamDraw, "_window", lambda self, b: window)
    try:
        shifted = renderer.render(head, cam, cls, Sampling(bricks=64, streaming=True)).image
    finally:
        window.release()
    diff = float(np.abs(shifted - memory).max())
    assert 0 < diff <= ROUNDING_UNLIT


def test_window_gradients_equal_the_whole_volume_gradients(head):
    full = node_gradients(head.data, head.spacing)
    for lo, hi in [((0, 0, 0), (39, 35, 29)), ((3, 5, 7), (20, 30, 29)), ((0, 1, 2), (5, 6, 7)),
                   ((30, 20, 10), (39, 35, 20)), ((38, 34, 28), (39, 35, 29))]:
        win = window_gradients(head, lo, hi)
        assert np.array_equal(win, full[lo[2]:hi[2] + 1, lo[1]:hi[1] + 1, lo[0]:hi[0] + 1])


class _Lazy:
    """A lazy array-like (the shared interface): shape, dtype, ndim and 3-slice reads, recorded."""

    def __init__(self, arr):
        self._arr, self.shape, self.dtype, self.ndim = arr, arr.shape, arr.dtype, 3
        self.reads = []

    def __getitem__(self, index):
        assert isinstance(index, tuple) and len(index) == 3 and all(isinstance(s, slice) for s in index)
        self.reads.append(index)
        return np.array(self._arr[index])


def test_reads_touch_only_their_region(head):
    lazy = _Lazy(head.data)

    class Vol:        # read_block and window_gradients need data, shape_xyz and spacing only
        data, shape_xyz, spacing = lazy, head.shape_xyz, head.spacing

    block = read_block(Vol, (3, 4, 5), (10, 12, 14))
    assert np.array_equal(block, head.data[5:15, 4:13, 3:11]) and block.flags.c_contiguous
    assert lazy.reads == [(slice(5, 15), slice(4, 13), slice(3, 11))]
    grid = brick_grid(head, 8)
    lo, hi = brick_ranges(lazy, grid, (2, 2, 2))
    ref_lo, ref_hi = brick_ranges(head.data, grid, (2, 2, 2))
    assert np.array_equal(lo, ref_lo) and np.array_equal(hi, ref_hi)
    # brick_ranges reads z windows of whole slices, each once.
    assert all(r[1] == slice(None) and r[2] == slice(None) for r in lazy.reads[1:])


def test_brick_ranges_stream_a_memory_map(tmp_path, head):
    path = tmp_path / "head.npy"
    np.save(path, head.data)
    mapped = np.load(path, mmap_mode="r")
    grid = brick_grid(head, 8)
    for apron in [(0, 0, 0), (2, 3, 1)]:
        got = brick_ranges(mapped, grid, apron)
        # float64 brute force over each brick's widened box
        n = np.asarray(head.shape_xyz)
        for b in range(0, grid.n, 7):
            a = np.maximum(grid.node_lo[b] - apron, 0)
            e = np.minimum(grid.node_hi[b] + apron, n - 1)
            box = head.data[a[2]:e[2] + 1, a[1]:e[1] + 1, a[0]:e[0] + 1].astype(np.float64)
            assert got[0][b] == box.min() and got[1][b] == box.max()


def test_a_volume_over_the_3d_texture_limit_streams(renderer, head):
    """GpuResources.limits lowered to 32 texels per axis (an honest stand-in for a small GPU)."""
    cls = Classification(tf=get_preset("ct-bone"), table_size=32)      # the table fits 32 too
    cam = stream_cameras(head)[0]
    real = renderer.resources.limits
    renderer.resources.limits = replace(real, max_3d_texture_size=32)
    renderer.resources.release()     # limits are checked when a texture is made, not when cached
    try:
        frame = renderer.render(head, cam, cls, Sampling())
        with pytest.raises(InputError, match="GL_MAX_3D_TEXTURE_SIZE of 32"):
            renderer.render(head, cam, cls, Sampling(streaming=False))
    finally:
        renderer.resources.limits = real
    assert "GL_MAX_3D_TEXTURE_SIZE (32)" in frame.info.streaming.reason
    memory = renderer.render(head, cam, cls, Sampling(bricks=frame.info.bricks.size))
    assert frame.info.bricks.size + 1 + 2 * max(frame.info.streaming.apron) <= 32
    np.testing.assert_allclose(frame.image, memory.image, rtol=0, atol=ROUNDING_UNLIT)


def test_a_volume_over_the_budget_streams_within_it(renderer, head):
    cls = stream_classification(dict(tf="ct-bone", lighting=True))
    cam = stream_cameras(head)[1]
    budget = 300_000                     # the gradients alone take 518 400 bytes
    first = render_within_budget(renderer, head, cam, cls, Sampling(), budget)
    second = render_within_budget(renderer, head, cam, cls, Sampling(), budget)
    memory = renderer.render(head, cam, cls, Sampling(bricks=first.info.bricks.size)).image
    for frame in (first, second):
        info = frame.info.streaming
        assert "gradient texture" in info.reason and info.peak_bytes <= budget
    np.testing.assert_allclose(first.image, memory, rtol=0, atol=ROUNDING_LIT)
    assert np.array_equal(first.image, second.image)
    # A budget holding every window: the second frame uploads nothing.
    renderer._windows.release()
    a = render_within_budget(renderer, head, cam, cls, Sampling(streaming=True, bricks=8), 2 ** 28).info.streaming
    b = render_within_budget(renderer, head, cam, cls, Sampling(streaming=True, bricks=8), 2 ** 28).info.streaming
    assert a.uploads > 0 and a.uploaded_bytes > 0 and b.uploads == 0 and b.uploaded_bytes == 0
    assert b.hits == a.uploads + a.hits


def test_empty_bricks_are_never_uploaded(renderer, head):
    cls = stream_classification(dict(tf="ct-bone"))
    if renderer._windows is not None:
        renderer._windows.release()
    frame = render_within_budget(renderer, head, stream_cameras(head)[0], cls, Sampling(bricks=8, streaming=True), 2 ** 28)
    assert frame.info.bricks.skipped > 0
    empty = renderer._stream.empty
    grid = renderer._bricks.grid(head, 8)
    apron = frame.info.streaming.apron
    empty_windows = {brick_window(grid, b, apron, head.shape_xyz) for b in np.flatnonzero(empty)}
    full_windows = {brick_window(grid, b, apron, head.shape_xyz) for b in np.flatnonzero(~empty)}
    held = set(renderer._windows.windows)
    assert held and held <= full_windows and not held & empty_windows
    assert frame.info.streaming.uploads == len(held)


def test_window_cache_lru_and_budget(ctx, head):
    lo_hi = [((0, 0, 0), (9, 9, 9)), ((8, 0, 0), (17, 9, 9)), ((16, 0, 0), (25, 9, 9))]
    limits = GlLimits.of(ctx)
    per = window_nbytes(head, *lo_hi[0], limits=limits)        # 10^3 nodes of 16-bit texels
    lit_bytes = window_nbytes(head, *lo_hi[0], gradient=True, limits=limits)
    assert per >= 2000 and lit_bytes >= 14000
    cache = WindowCache(ctx, 2 * per, limits=limits)
    for lo, hi in lo_hi:
        cache.window(head, lo, hi)
        # Evicted windows count until ctx.finish() lets the driver free them.
        assert cache.nbytes + cache.pending_bytes <= 2 * per
    assert list(cache.windows) == [lo_hi[1], lo_hi[2]]            # the first went out
    assert cache.finishes == 1 and cache.pending_bytes == 0
    cache.window(head, *lo_hi[1])                                  # a hit: now most recent
    cache.window(head, *lo_hi[0])
    assert list(cache.windows) == [lo_hi[1], lo_hi[0]] and cache.hits == 1 and cache.uploads == 4
    assert cache.nbytes == cache.peak_bytes == 2 * per
    cache.set_budget(lit_bytes + per)
    lit = cache.window(head, *lo_hi[0], gradient=True)             # lit: again, with gradients
    assert lit.gradient is not None and cache.nbytes == lit_bytes + per
    assert list(cache.windows) == [lo_hi[1], lo_hi[0]] and cache.uploads == 5
    cache.set_budget(lit_bytes)                                    # a smaller budget evicts at once
    assert list(cache.windows) == [lo_hi[0]] and cache.nbytes == lit_bytes
    cache.release()
    assert cache.nbytes == 0 and not cache.windows
    with pytest.raises(InputError, match=r"memory budget of 0\.00 MiB cannot hold one brick window"):
        WindowCache(ctx, 100).window(head, (0, 0, 0), (9, 9, 9))


def test_texture_footprint_is_what_llvmpipe_takes(ctx):
    """llvmpipe pads rows to 64 bytes and layers to 4 rows; measured in RssAnon (15 %)."""
    limits = GlLimits.of(ctx)
    assert texture_footprint((43, 43, 43), 2) == 43 ** 3 * 2
    if limits.max_texture_bytes is None:
        pytest.skip("llvmpipe's texture layout")
    assert texture_footprint((43, 43, 43), 2, limits) == 128 * 44 * 43
    assert texture_footprint((32, 8, 3), 2, limits) == 64 * 8 * 3
    # A fresh process: here freed textures of earlier tests would be reused by the heap.
    code = ("from slicer.gl.context import create_context\n"
            "from benchmarks.bench_stream import rss_anon_bytes\n"
            "import numpy as np\n"
            "ctx = create_context(); data = np.zeros((43, 43, 43), np.uint16)\n"
            "before = rss_anon_bytes()\n"
            "t = [ctx.texture3d((43, 43, 43), 1, data, dtype='nu2') for _ in range(400)]\n"
            "print(rss_anon_bytes() - before)\n")
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr
    grown = int(out.stdout.split()[-1])
    assert 0.85 <= grown / (400 * texture_footprint((43, 43, 43), 2, limits)) <= 1.15


def test_window_apron_covers_the_cap(head):
    assert window_apron(1.0, (1.0, 1.0, 1.0), jitter=False) == (3, 3, 3)
    assert window_apron(1.0, (1.0, 0.5, 2.0), jitter=True) == (4, 7, 3)


def test_streaming_option_is_validated():
    with pytest.raises(InputError, match=r"streaming='yes' must be True, False or None"):
        Sampling(streaming="yes")
    with pytest.raises(InputError, match="streaming=True works with slicing='3d'"):
        Sampling(streaming=True, slicing="2d")
    assert Sampling(streaming=True, termination=True).termination is True
    assert Sampling(streaming=np.bool_(True)).streaming is True and Sampling().streaming is None


@pytest.mark.parametrize("compositing", ["over", "under"])
def test_streamed_frames_terminate_early_within_epsilon(gl_session, head, compositing):
    """Termination with streamed bricks: groups of bricks front to back, opaque pixels marked
    between groups; every pixel within epsilon of the full streamed frame, fewer fragments.

    Measured (40x36x30 phantom, ct-skin, 8-cell bricks, rate 4, K = 16, 48², over and under):
    max abs 1.5e-2 (orthographic) and 1.0e-2 (perspective) at eps = 1/64 (bound: eps);
    fragments 0.60 and 0.50 of the unterminated streamed frame (0.61 in memory).
    """
    cls = stream_classification(dict(tf="ct-skin"))
    eps = 1.0 / 64.0
    with Renderer(ctx=gl_session, count_fragments=True) as r:
        for cam in stream_cameras(head):
            kw = dict(bricks=8, compositing=compositing, rate=4.0, termination_every=16)
            full = render_within_budget(r, head, cam, cls, Sampling(**kw), 2 ** 28)
            assert full.info.streaming is None and full.image[..., 3].max() > 0.9
            plain = render_within_budget(r, head, cam, cls, Sampling(streaming=True, **kw), SMALL_BUDGET)
            term = render_within_budget(r, head, cam, cls, Sampling(streaming=True, termination=True,
                                                        termination_epsilon=eps, **kw), SMALL_BUDGET)
            assert term.info.streaming.uploaded_bytes > SMALL_BUDGET          # windows evicted
            np.testing.assert_allclose(plain.image, full.image, rtol=0, atol=ROUNDING_UNLIT)
            assert np.abs(term.image - plain.image).max() <= eps
            assert term.info.fragments < 0.75 * plain.info.fragments, (term.info.fragments, plain.info.fragments)
            # Auto streaming (a budget the volume does not fit) terminates too.
            auto = render_within_budget(r, head, cam, cls, Sampling(termination=True, termination_epsilon=eps, **kw), 50_000)
            assert auto.info.streaming is not None
            assert np.abs(auto.image - full.image).max() <= eps + ROUNDING_UNLIT


def test_a_volume_over_the_real_3d_texture_limit_streams(ctx, renderer):
    """One node more than this driver's GL_MAX_3D_TEXTURE_SIZE: refused unstreamed, exact streamed."""
    import math
    from slicer.io.synthetic import constant_volume
    from .test_renderer import TABLE_N, constant_tf as _constant_tf
    n3d = int(ctx.info["GL_MAX_3D_TEXTURE_SIZE"])
    tau = 0.5
    vol = constant_volume((n3d + 1, 2, 2), 0.5, spacing=(1e-3, 1.0, 1.0))
    cam = Camera(width=4, height=4, view_height=0.5, distance=5.0)     # along -z: z extent 1
    cls = Classification(tf=_constant_tf(tau), table_size=TABLE_N)
    with pytest.raises(InputError, match="GL_MAX_3D_TEXTURE_SIZE"):
        renderer.render(vol, cam, cls, Sampling(method="riemann", slices=8, streaming=False))
    frame = renderer.render(vol, cam, cls, Sampling(method="riemann", slices=8))
    assert "GL_MAX_3D_TEXTURE_SIZE" in frame.info.streaming.reason
    np.testing.assert_allclose(frame.image[..., 3], 1 - math.exp(-tau * 1.0), atol=1e-5)


def test_a_memory_mapped_npy_streams_like_the_array(tmp_path, renderer, head):
    """load_volume keeps the .npy a memory map; its streamed frame is the array's, bit for bit."""
    import slicer
    path = tmp_path / "head.npy"
    np.save(path, head.data)
    loaded = slicer.load_volume(path)
    mapped = Volume(loaded.data, affine=head.affine)     # the phantom's orientation, same map
    base = mapped.data
    while not isinstance(base, np.memmap) and getattr(base, "base", None) is not None:
        base = base.base
    assert isinstance(base, np.memmap)
    cls = stream_classification(dict(tf="ct-bone"))
    cam = stream_cameras(head)[1]
    a = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, streaming=True), SMALL_BUDGET).image
    b = render_within_budget(renderer, mapped, cam, cls, Sampling(bricks=8, streaming=True), SMALL_BUDGET).image
    assert np.array_equal(a, b)
    assert mapped.fraction_outside(-500, 500) == head.fraction_outside(-500, 500) > 0


def test_a_lazy_volume_streams_like_the_array(renderer, head):
    """Volume of a lazy array-like (the shared interface): same bits, reads of windows and z slabs only."""
    lazy = _Lazy(head.data)
    vol = Volume(lazy, affine=head.affine)
    cls = stream_classification(dict(tf="ct-bone", lighting=True))
    cam = stream_cameras(head)[0]
    a = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, streaming=True), 2 ** 28).image
    lazy.reads.clear()
    b = render_within_budget(renderer, vol, cam, cls, Sampling(bricks=8, streaming=True), 2 ** 28).image
    assert np.array_equal(a, b)
    whole = (slice(0, 30), slice(0, 36), slice(0, 40))
    assert lazy.reads and whole not in lazy.reads


@pytest.mark.parametrize("case", ["over", "under", "mip", "xray"])
def test_streamed_clipped_frames_match_in_memory_frames(renderer, head, case):
    """A crop box and a clip plane: the cap lies inside the box (every brick may hold it)."""
    from slicer.model.options import Clipping
    spec, kw = CASES[case]
    cls = stream_classification(spec)
    clip = Clipping(crop=(4, 33, 3, 30, 2, 26), planes=[Clipping.plane(head.center, (1.0, 0.3, 0.2))])
    tol = ROUNDING_UNLIT if "tf" in spec else ROUNDING_SCALAR
    for cam in stream_cameras(head):
        memory = renderer.render(head, cam, cls, Sampling(bricks=8, clipping=clip, **kw)).image
        streamed = render_within_budget(renderer, head, cam, cls, Sampling(bricks=8, clipping=clip, streaming=True, **kw),
                           SMALL_BUDGET).image
        assert memory[..., 3].max() > 0
        np.testing.assert_allclose(streamed, memory, rtol=0, atol=tol)


def test_few_slices_through_a_streamed_volume_are_refused_not_bricked_to_dust(renderer, head):
    """A thick slab needs a wide apron: when no brick edge brings a window under an eighth of
    the budget, the frame is refused at once (it used to shrink bricks to 2 cells: for a 1024³
    volume at 8 slices that planned 2^27 bricks and 24 GiB of arrays)."""
    cam = stream_cameras(head, size=16)[0]
    cls = Classification(tf=get_preset("ct-bone"), table_size=64)
    renderer.memory_budget_bytes = 84_000            # the R16 volume takes 86 400 bytes: it streams
    try:
        with pytest.raises(InputError, match=r"streams bricks .*slabs of .* world units "
                                             r"need an apron of \d+ nodes.*more slices"):
            renderer.render(head, cam, cls, Sampling(slices=2))
        frame = renderer.render(head, cam, cls, Sampling(rate=1))   # thin slabs: small windows
        assert frame.info.streaming is not None and frame.info.bricks.size >= 2
    finally:
        renderer.memory_budget_bytes = 2 ** 31
