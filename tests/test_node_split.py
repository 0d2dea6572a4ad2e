"""The node-plane split of pre-integrated slabs (``Sampling(split=...)``), on the real GL context.

Reference: :func:`slicer.reference.render_reference` (float64, cuts at node planes itself).
"""
import numpy as np
import pytest

from preint.errors import InputError
from preint.table import bake
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.planning.frameplan import resolve_sampling, segment_cuts
from slicer.model.options import Sampling
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render
from slicer.model.volume import Volume

TABLE_N = 64


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _tf():
    return TransferFunction([0.0, 0.3, 0.65, 1.0],
                            [[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 1.0], [1.0, 1.0, 0.2]],
                            [0.05, 1.2, 0.1, 0.8])


def _x_only_volume(n=9, seed=3):
    """Random values along x, constant in y and z: trilinear is piecewise linear along any ray."""
    rng = np.random.default_rng(seed)
    column = rng.uniform(0.0, 1.0, n)
    data = np.broadcast_to(column[:, None, None], (n, n, n)).transpose(2, 1, 0).copy()
    return Volume(data.astype(np.float32), spacing=(1.0, 1.2, 0.9), name="x-only")


def test_split_option_validated():
    # The default ("auto") resolves to the plain scheme: cheaper per frame at equal error on
    # llvmpipe (issue 12).
    assert Sampling().split == "auto" and resolve_sampling(Sampling()).split == "none"
    assert not Sampling().node_split
    assert Sampling(split="nodes").node_split
    assert not Sampling(split="nodes", method="riemann").node_split
    assert not Sampling(split="nodes", compositing="mip").node_split
    with pytest.raises(InputError, match="split='all' is not known"):
        Sampling(split="all")
    assert "node planes" in segment_cuts(Sampling(split="nodes"))
    assert "node planes" not in segment_cuts(Sampling(split="none"))


@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_piecewise_linear_scalar_is_exact_with_the_split(renderer, slicing):
    """A scalar linear between x node planes: the split's pieces are exactly linear.

    At 1 slab per voxel and an oblique view, the plain scheme straddles the kinks
    (measured 5e-2 .. 9e-2 max abs); the split leaves the table's own error (measured 5e-4 .. 6e-4).
    """
    vol = _x_only_volume()
    tf = _tf()
    cam = Camera.fit(vol.extent, width=24, height=24, azimuth=35.0, elevation=25.0)
    ref, info = render_reference(vol, cam, tf, table_size=TABLE_N, tol=1e-5)
    assert info["converged"]
    err = {}
    for split in ("nodes", "none"):
        frame = render(vol, cam, tf, slicing=slicing, rate=1.0, split=split, table_size=TABLE_N,
                       renderer=renderer)
        assert frame.info.split == split
        err[split] = float(np.max(np.abs(frame.image - ref)))
    assert err["nodes"] < 2e-3, err
    assert err["none"] > 5 * err["nodes"], err


def test_given_2d_table_turns_the_split_off(renderer):
    vol = _x_only_volume()
    tf = _tf()
    cam = Camera.fit(vol.extent, width=8, height=8)           # along z: full slabs of one length
    frame = render(vol, cam, tf, slices=8, renderer=renderer, table_size=TABLE_N)
    flat = bake(tf, size=TABLE_N, length=frame.info.max_slab_length)
    assert render(vol, cam, tf, slices=8, table=flat, renderer=renderer).info.split == "none"
    assert render(vol, cam, tf, slices=8, method="riemann", renderer=renderer).info.split is None


def test_next_nonzero_against_a_loop():
    from slicer.gl.gpu import next_nonzero

    rng = np.random.default_rng(5)
    ext = np.where(rng.random(40) < 0.6, 0.0, rng.random(40))
    ext[-3:] = 0.0
    expected = [next((k for k in range(i, 40) if ext[k] > 0), 40) for i in range(40)]
    np.testing.assert_array_equal(next_nonzero(ext), np.array(expected, np.float32))


@pytest.mark.parametrize("given", [False, True])
def test_skipping_empty_pieces_changes_no_pixel(renderer, given):
    """Pieces whose scalar stays in zero extinction skip the table: bit for bit the same image.

    The run texture is overwritten with ``next_nonzero[i] = i`` (every sample counted as
    non-empty: no piece is skipped) and the frame rendered again.
    """
    from slicer.io.synthetic import marschner_lobb

    vol = marschner_lobb(13)
    tf = TransferFunction([0.0, 0.45, 0.5, 0.55, 0.7, 1.0],
                          [[1, 1, 1], [1, 0.5, 0.2], [1, 0.8, 0.3], [0.2, 0.4, 1], [0.3, 1, 0.3], [1, 1, 1]],
                          [0.0, 0.0, 8.0, 0.0, 0.0, 3.0])
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=30, elevation=20)
    opts = dict(split="nodes", rate=1.0, renderer=renderer)
    if given:
        frame = render(vol, cam, tf, table_size=TABLE_N, **opts)
        opts["table"] = bake(tf, size=TABLE_N, length_range=(frame.info.max_slab_length / 8,
                                                              frame.info.max_slab_length), num_lengths=8)
    else:
        opts["table_size"] = TABLE_N
    skipped = render(vol, cam, tf, **opts).image
    assert skipped[..., 3].max() > 0.5
    with renderer.ctx:
        tex = list(renderer.resources.run_textures.values())[-1]      # this frame's, most recent
        runs = np.frombuffer(tex.read(), np.float32)
        assert runs[0] == np.argmax(tf.sample(TABLE_N)[1] > 0)       # the skip can fire
        tex.write(np.arange(TABLE_N, dtype=np.float32))
    every = render(vol, cam, tf, **opts).image
    np.testing.assert_array_equal(skipped, every)


def test_a_segment_of_more_pieces_than_max_pieces_is_integrated_whole(renderer):
    """One slab through a 64³ box crosses ~90 node planes (MAX_PIECES is 32): the last piece
    takes the rest, so a constant volume renders as without the split (it dropped the rest:
    alpha 0.70 instead of 0.91 at the centre)."""
    vol = Volume(np.full((64, 64, 64), 0.5, np.float32), spacing=(1 / 63,) * 3)
    tf = TransferFunction([0.0, 1.0], [[1.0, 0.5, 0.2]] * 2, [2.0, 2.0])
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=30, elevation=20)
    whole = render(vol, cam, tf, slices=1, split="none", renderer=renderer).image
    split = render(vol, cam, tf, slices=1, split="nodes", renderer=renderer).image
    np.testing.assert_allclose(split, whole, atol=1e-5)
