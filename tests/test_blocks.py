"""Block renders (slicer.planning.blocks): blocks composited in visibility order are the whole bricked frame.

Reference: the single-process bricked frame of the same Sampling (float premultiplied
images before any background); tolerance 1e-6 (float32 rounding of the regrouped
"over"; measured <= 4.2e-7).  Every compositing mode, both projections, jitter,
lighting, skipping on and off, thick slabs (blocks that draw no plane at a cap pixel).
"""
import functools
import numpy as np
import pytest

from preint import get_preset
from preint.errors import InputError
from slicer.planning.blocks import Block, composite, ordered_blocks, split_blocks
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

# All Sampling() here: one slab per fragment unless a test says (packed blocks:
# test_composited_blocks_equal_the_bricked_frame's pack).
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.gl.passes import finish
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import ct_head

TOL = 1e-6
WINDOW_TOL = 1e-4
#: Block renders cut each brick's planes to its box grown by half a pixel (geometric plane
#: ownership, slicer.planning.adaptive.ownership) where a whole frame cuts them at the box: at the volume's
#: silhouette the two polygons' edges snap differently, so a plane whose point lies a hair
#: outside the box (measured: 5e-4 voxel) is drawn in one and not in the other (<= 7.7e-5 at
#: <= 3 pixels of 48², the 40x40x24 phantom in perspective).
EDGE_PIXELS, EDGE_TOL = 4, 1e-4


def assert_blocks_match(image, whole, tol, what):
    """``image`` within ``tol`` of ``whole`` but at <= EDGE_PIXELS silhouette pixels (EDGE_TOL there)."""
    err = np.abs(np.asarray(image) - whole).max(axis=-1)
    over = int((err > tol).sum())
    assert over <= EDGE_PIXELS and err.max() <= max(tol, EDGE_TOL), (what, over, float(err.max()))


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(48, 48, 28))


def _cams(vol, size=48):
    return [Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0,
                       target=vol.center),
            Camera.fit(vol.extent, width=size, height=size, azimuth=200.0, elevation=-25.0,
                       projection="perspective", fov=35.0, target=vol.center)]


def _blocks_image(renderer, vol, cam, cls, sampling, splits, *, reverse=False, texture="volume"):
    blocks = ordered_blocks(vol, cam, sampling.bricks, splits)
    if reverse:
        blocks = blocks[::-1]
    images = [renderer.render(vol, cam, cls, sampling, block=b, block_texture=texture).image
              for b in blocks]
    return finish(composite(images, sampling.compositing), sampling.compositing), len(blocks)


@pytest.mark.parametrize("options", [
    dict(), dict(skip_empty=False), dict(jitter=True, seed=3), dict(compositing="under"),
    dict(method="riemann"), dict(compositing="mip"), dict(compositing="minip"),
    dict(compositing="xray"), dict(lighting=Lighting()), dict(slices=5, bricks=4)])
@pytest.mark.parametrize("pack", [1, 3])
def test_composited_blocks_equal_the_bricked_frame(ctx, renderer, head, options, pack):
    """Every mode, one slab per fragment and packed (measured <= 6e-7 at 1, 3 and 4 per fragment
    on this phantom: plane ownership is geometric in block renders, slicer.planning.blocks)."""
    options = dict(options, slabs_per_fragment=pack)
    light = options.pop("lighting", None)
    comp = options.get("compositing", "over")
    cls = Classification(tf=get_preset("ct-bone") if comp in ("over", "under") else None,
                         table_size=128, lighting=light)
    sampling = Sampling(**{"bricks": 8, **options})
    for cam in _cams(head):
        whole = renderer.render(head, cam, cls, sampling).image
        assert whole[..., 3].max() > 0.3
        for splits in ((2, 1, 1), (2, 2, 2), (3, 2, 1)):
            image, n = _blocks_image(renderer, head, cam, cls, sampling, splits)
            assert n == np.prod(splits)
            assert_blocks_match(image, whole, TOL, (options, cam.projection, splits))
        # Window textures: the texture coordinate (i - lo + 0.5) / w rounds differently from
        # (i + 0.5) / n (measured <= 1.4e-5): the bricked-vs-unbricked tolerance.
        image, _ = _blocks_image(renderer, head, cam, cls, sampling, (2, 2, 1), texture="window")
        assert_blocks_match(image, whole, WINDOW_TOL, (options, cam.projection))
        # texel_exact filters in the shader from the node index: window blocks then read the
        # whole texture's values and only the regrouped "over" rounds (the volume-texture bound).
        exact = Sampling(**{"bricks": 8, **options, "texel_exact": True})     # packs if pack > 1
        whole_exact = renderer.render(head, cam, cls, exact).image
        image, _ = _blocks_image(renderer, head, cam, cls, exact, (2, 2, 1), texture="window")
        assert_blocks_match(image, whole_exact, TOL, (options, cam.projection))


@pytest.mark.parametrize("lit", [False, True])
def test_a_window_block_reads_only_its_nodes_and_apron(ctx, renderer, head, lit):
    """Voxels outside the block's window (nodes + apron) changed: the block's image is the same."""
    from slicer.planning.bricks import apron_nodes, brick_grid
    from slicer.planning.frameplan import plan
    from slicer.model.volume import Volume
    cls = Classification(tf=get_preset("ct-bone"), table_size=128, lighting=Lighting() if lit else None)
    sampling = Sampling(bricks=8, jitter=True, seed=2)
    cam = _cams(head)[1]
    block = ((1, 0, 1), (3, 2, 2))
    grid = brick_grid(head, 8)
    apron = np.asarray(apron_nodes(2 * plan(head, cam, sampling).full_slab, head.spacing))
    inside = [(grid.node_lo[:, a] >= block[0][a] * 8) & (grid.node_lo[:, a] <= block[1][a] * 8)
              for a in range(3)]
    keep = inside[0] & inside[1] & inside[2]
    lo = np.maximum(grid.node_lo[keep].min(axis=0) - apron, 0)
    hi = grid.node_hi[keep].max(axis=0) + apron
    poisoned = np.full_like(head.data, 1800)
    sl = (slice(lo[2], hi[2] + 1), slice(lo[1], hi[1] + 1), slice(lo[0], hi[0] + 1))
    poisoned[sl] = head.data[sl]
    other = Volume(poisoned, affine=head.affine, name="poisoned")
    clean = renderer.render(head, cam, cls, sampling, block=block).image
    assert clean[..., 3].max() > 0.1
    assert np.abs(renderer.render(other, cam, cls, sampling, block=block).image - clean).max() == 0
    # ... and the poison is visible where the window does not cover: the test can fail.
    whole = renderer.render(other, cam, cls, sampling, block=((0, 0, 0), (5, 5, 3))).image
    assert np.abs(whole - renderer.render(head, cam, cls, sampling, block=((0, 0, 0), (5, 5, 3))).image).max() > 0.1


def test_block_order_matters(ctx, renderer, head):
    """The test above can fail: blocks composited back to front are far off."""
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    sampling = Sampling(bricks=8)
    cam = _cams(head)[0]
    whole = renderer.render(head, cam, cls, sampling).image
    image, _ = _blocks_image(renderer, head, cam, cls, sampling, (2, 2, 1), reverse=True)
    assert np.abs(image - whole).max() > 0.05


def test_a_block_draws_only_its_bricks(ctx, renderer, head):
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    sampling = Sampling(bricks=8, skip_empty=False)
    cam = _cams(head)[0]
    whole = renderer.render(head, cam, cls, sampling)
    part = renderer.render(head, cam, cls, sampling, block=((0, 0, 0), (2, 5, 3)))
    assert part.info.bricks.drawn == 3 * 6 * 4 < whole.info.bricks.drawn
    assert part.info.bricks.total == whole.info.bricks.total


def test_over_is_associative_for_any_grouping():
    rng = np.random.default_rng(1)
    alpha = rng.uniform(0, 1, (5, 8, 8, 1))
    images = np.concatenate([rng.uniform(0, 1, (5, 8, 8, 3)) * alpha, alpha], axis=-1)
    left = composite(images, "over")
    grouped = composite([composite(images[:2], "over"), composite(images[2:], "over")], "over")
    assert np.abs(left - grouped).max() <= 1e-6
    # Closed form of two layers: C = C_f + (1 - a_f) C_b.
    two = composite(images[:2], "over")
    assert np.allclose(two, images[0] + (1 - images[0][..., 3:]) * images[1], atol=1e-7)


def test_split_blocks_cover_the_grid_once():
    blocks = split_blocks((5, 3, 2), (2, 2, 3))
    assert len(blocks) == 2 * 2 * 2          # z has 2 bricks: 3 parts become 2
    seen = np.zeros((2, 3, 5), int)
    for b in blocks:
        seen[b.lo[2]:b.hi[2] + 1, b.lo[1]:b.hi[1] + 1, b.lo[0]:b.hi[0] + 1] += 1
    assert (seen == 1).all()


@pytest.mark.parametrize("sampling, block, words", [
    (Sampling(), ((0, 0, 0), (0, 0, 0)), "bricked"),
    (Sampling(bricks=8, termination=True), ((0, 0, 0), (0, 0, 0)), "termination"),
    (Sampling(bricks=8), ((0, 0, 0), (9, 0, 0)), "brick grid"),
    (Sampling(bricks=8), "all", "b_lo"),
])
def test_bad_blocks_are_refused(ctx, renderer, head, sampling, block, words):
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    with pytest.raises(InputError, match=words):
        renderer.render(head, _cams(head)[0], cls, sampling, block=block)


def test_bad_compositing_of_blocks_is_refused():
    with pytest.raises(InputError, match="compositing"):
        composite([np.zeros((2, 2, 4))], "iso")
    with pytest.raises(InputError, match="at least one"):
        composite([], "over")
    with pytest.raises(InputError, match="blocks"):
        ordered_blocks(ct_head(shape=(16, 16, 16)), None, 8, (2, 0, 1))
    assert Block((0, 0, 0), (1, 1, 1)).hi == (1, 1, 1)
