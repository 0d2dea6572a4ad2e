"""Live re-bakes: a LiveTable after edits equals a fresh bake; the renderer's live tables equal a cold frame."""
import numpy as np
import pytest

from preint.errors import InputError
from preint.lighting import bake_back_weighted
from preint.rebake import LiveTable, changed_boxes, changed_samples, segment_lengths
from preint.table import bake_arrays
from preint.transfer import TransferFunction

N, LENGTHS = 40, np.linspace(0.1, 0.4, 4)      # linspace(l/L, l, L): shared segment lengths
# Tolerance of the settled table/frame against a cold bake (issue 13); measured ~1e-9 (lit
# main: other kernel) and 0 (same kernels, re-associated windows only in float64).
TOL = 1e-6


def tf_points(scalars=(0.0, 0.2, 0.45, 0.7, 1.0)):
    return TransferFunction(list(scalars),
                            [[0.1, 0.2, 0.9], [0.9, 0.6, 0.2], [0.3, 0.8, 0.4], [1.0, 0.1, 0.1],
                             [1.0, 1.0, 1.0]],
                            [0.0, 6.0, 1.0, 30.0, 3.0], domain=(0.0, 1.0))


def moved(point, by):
    s = list(tf_points().scalars)
    s[point] += by
    return tf_points(s)


EDITS = [moved(2, 0.05), moved(2, -0.1), moved(1, 0.03), moved(3, 0.02), moved(0, 0.1),
         moved(4, -0.05), tf_points()]


@pytest.mark.parametrize("lengths", [LENGTHS, np.array([0.03, 0.1, 0.35])], ids=["linspace", "uneven"])
def test_live_table_follows_edits_like_a_fresh_bake(lengths):
    live = LiveTable(*tf_points().sample(N), lengths=lengths)
    assert np.abs(live.rgba - bake_arrays(*tf_points().sample(N), lengths=lengths)).max() <= TOL
    for tf in EDITS:
        update = live.update(*tf.sample(N))
        assert update.lo is not None and 0 < update.fraction <= 1
        fresh = bake_arrays(*tf.sample(N), lengths=lengths)
        assert np.abs(live.rgba - fresh).max() <= TOL


def test_lit_live_table_follows_edits():
    live = LiveTable(*tf_points().sample(N), lengths=LENGTHS, lit=True)
    for tf in EDITS[:3]:
        live.update(*tf.sample(N))
        colors, tau = tf.sample(N)
        assert np.abs(live.rgba - bake_arrays(colors, tau, lengths=LENGTHS)).max() <= TOL
        assert np.abs(live.back - bake_back_weighted(colors, tau, lengths=LENGTHS)).max() <= TOL


def test_changed_samples_and_boxes_cover_exactly_what_changes():
    old, new = tf_points().sample(N), moved(2, 0.05).sample(N)
    lo, hi = changed_samples(old, new)
    c0, t0 = old
    c1, t1 = new
    diff = np.flatnonzero((c0 != c1).any(axis=1) | (t0 != t1))
    assert (lo, hi) == (diff[0], diff[-1]) and 0 < lo < hi < N - 1
    assert changed_samples(old, old) is None
    a, b = (bake_arrays(*x, lengths=LENGTHS) for x in (old, new))
    differs = (a != b).any(axis=(0, 3))
    marked = np.zeros((N, N), dtype=bool)
    for rows, cols in changed_boxes(lo, hi, N):
        assert not marked[rows, cols].any()           # boxes are disjoint
        marked[rows, cols] = True
    i, j = np.indices((N, N))
    assert np.array_equal(marked, (np.minimum(i, j) <= hi) & (np.maximum(i, j) >= lo))
    assert not differs[~marked].any()                  # nothing outside the boxes changed
    assert differs[marked].mean() > 0.9                # and nearly everything inside did


def test_segment_lengths_share_equal_ratios_only():
    ells, index = segment_lengths(LENGTHS, N)
    k, m = np.meshgrid(np.arange(4), np.arange(1, N), indexing="ij")
    np.testing.assert_allclose(ells[index[:, 1:]], LENGTHS[k] / m, rtol=1e-14)
    assert len(ells) < 4 * (N - 1)                     # (2, 2) shares with (1, 1), ...
    assert index[1, 2] == index[0, 1]
    uneven, _ = segment_lengths(np.array([0.03, 0.1, 0.35]), N)
    assert len(uneven) == 3 * (N - 1)


def test_no_change_recomputes_nothing_and_a_new_size_is_refused():
    live = LiveTable(*tf_points().sample(N), lengths=LENGTHS)
    before = live.rgba.copy()
    update = live.update(*tf_points().sample(N))
    assert (update.lo, update.fraction) == (None, 0.0) and np.array_equal(live.rgba, before)
    with pytest.raises(InputError, match="samples"):
        live.update(*tf_points().sample(N + 1))
    with pytest.raises(InputError, match="lengths must be finite"):
        LiveTable(*tf_points().sample(N), lengths=[-1.0])


@pytest.mark.parametrize("lit", [False, True], ids=["unlit", "lit"])
def test_live_renderer_frames_equal_a_cold_renderer(ctx, lit):
    from slicer.model.camera import Camera
    from slicer.model.lighting import Lighting
    from slicer.model.options import Classification, Sampling
    from slicer.engine.renderer import Renderer
    from slicer.io.synthetic import marschner_lobb
    volume = marschner_lobb(17)
    camera = Camera.fit(volume.extent, width=24, height=24, azimuth=30, elevation=20)
    light = Lighting() if lit else None
    sampling = Sampling(slices=12)
    with Renderer(ctx=ctx, live_tables=True) as live, Renderer(ctx=ctx) as cold:
        for k, tf in enumerate([tf_points(), moved(2, 0.05), moved(3, 0.02)]):
            cls = Classification(tf=tf, lighting=light, table_size=48, length_samples=4)
            frame = live.render(volume, camera, cls, sampling)
            fraction = frame.info.table.updated_fraction
            assert fraction == 1.0 if k == 0 else 0 < fraction < 1
            again = live.render(volume, camera, cls, sampling)
            assert again.info.table.cached and np.array_equal(again.image, frame.image)
            reference = cold.render(volume, camera, cls, sampling).image
            assert np.abs(frame.image - reference).max() <= TOL
            if k:                                       # the edit shows
                assert np.abs(frame.image - previous).max() > 1e-3
            previous = frame.image
        # Other table settings (another slice count: other lengths) bake a new live table.
        other = live.render(volume, camera, cls, Sampling(slices=7))
        assert other.info.table.updated_fraction == 1.0
        assert np.abs(other.image - cold.render(volume, camera, cls, Sampling(slices=7)).image).max() <= TOL
