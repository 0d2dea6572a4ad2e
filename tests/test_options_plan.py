"""Option objects, the GL-free frame plan, Frame/FrameInfo, lazy volume data, display texture."""
import dataclasses
import math

import numpy as np
import pytest

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer import Camera, Classification, Frame, Lighting, Sampling, Volume, plan
from slicer.planning.frameplan import longest_chord, segment_cuts, table_lengths
from slicer.model.options import check_compatible, sized_classification, split_options
from slicer.io.synthetic import marschner_lobb, ramp_volume


def _tf():
    return TransferFunction([0.0, 1.0], [[1, 0.5, 0.2], [0.2, 0.5, 1]], [0.5, 3.0])


def _table(tf=None):
    from preint.table import bake

    return bake(tf or _tf(), size=8, length=0.5)


# -- options ------------------------------------------------------------------------------
def test_options_are_frozen_validated_and_replaced():
    s = Sampling(slices=np.int64(12), rate=2, seed=np.int64(3))
    assert (s.slices, s.rate, s.seed) == (12, 2.0, 3) and type(s.slices) is int
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.slices = 3
    assert dataclasses.replace(s, method="riemann").method == "riemann"
    with pytest.raises(InputError, match="^method="):
        dataclasses.replace(s, method="mc")         # replace validates again
    c = Classification(tf=_tf(), table_size=64.0)
    assert c.table_size == 64 and c.length_samples == "auto" and c.lighting is None
    assert sized_classification(c)[0].length_samples == 32      # "auto" with a given size: 32
    with pytest.raises(InputError, match="^lighting must be"):
        Classification(lighting="on")
    with pytest.raises(InputError, match="density=True cannot be combined with table="):
        Classification(table=object(), density=True)


def test_rules_between_the_groups():
    check_compatible(Classification(tf=_tf(), lighting=Lighting()), Sampling())
    check_compatible(Classification(tf=_tf(), lighting=Lighting()), Sampling(slicing="2d"))
    with pytest.raises(InputError, match="lighting works with compositing"):
        check_compatible(Classification(tf=_tf(), lighting=Lighting()), Sampling(compositing="mip"))
    with pytest.raises(InputError, match="needs a transfer function"):
        check_compatible(Classification(), Sampling(compositing="under"))
    check_compatible(Classification(), Sampling(compositing="mip"))
    with pytest.raises(InputError, match="table= is a pre-integration table"):
        check_compatible(Classification(tf=_tf(), table=_table()), Sampling(method="riemann"))


def test_split_options_routes_each_keyword():
    tf = _tf()
    c, s = split_options(tf, method="riemann", slices=5, table_size=16, jitter=True, density=True)
    assert c == Classification(tf=tf, table_size=16, density=True)
    assert s == Sampling(method="riemann", slices=5, jitter=True)
    with pytest.raises(InputError, match="unknown render option"):
        split_options(tf, slice=5)


# -- plan -----------------------------------------------------------------------------------
def test_plan_of_an_axis_view():
    vol = ramp_volume((9, 9, 17), axis="z")                       # extent 8 x 8 x 16
    cam = Camera(width=24, height=24, view_height=6.0, distance=30.0)
    p = plan(vol, cam, Sampling(slices=10, slabs_per_fragment=1))
    np.testing.assert_array_equal(p.normal, (0.0, 0.0, -1.0))
    assert p.delta == pytest.approx(1.6) and p.slices == p.planes == 10
    # Centred planes: half offsets from the faces when n delta = depth.
    np.testing.assert_allclose(p.depths, -8.0 + 0.8 + 1.6 * np.arange(10))
    assert p.exact_lengths and p.max_len == p.full_slab == p.delta
    assert p.n_cap == 36 and p.n_planes == 10 * 6 and p.triangles == 12 + 20
    assert p.vertices.shape == (36 + 60, 3) and p.vertices.dtype == np.float32
    assert not p.view.mirrored and p.cap_pieces == 1
    # "over": far to near (the first plane drawn is the deepest).
    assert p.vertices[36, 2] == pytest.approx(-7.2)
    under = plan(vol, cam, Sampling(slices=10, compositing="under", slabs_per_fragment=1))
    assert under.vertices[36, 2] == pytest.approx(7.2)
    # The default packs 4 slabs per fragment: planes 0, 4 and 8 are drawn.
    packed = plan(vol, cam, Sampling(slices=10))
    assert packed.slabs_per_fragment == 4 and packed.planes == 10 and packed.n_planes == 3 * 6
    np.testing.assert_allclose(packed.vertices[36:, 2].reshape(3, 6)[:, 0], [-5.6, 0.8, 7.2], atol=1e-6)
    two = plan(vol, cam, Sampling(slicing="2d"))
    assert (two.axis, two.slices, two.planes, two.stack_shape) == (2, 16, 15, (9, 9, 17))


def test_plan_lengths_grid_and_perspective():
    vol = marschner_lobb(17)
    cam = Camera.fit(vol.extent, width=16, height=16, azimuth=30.0, projection="perspective")
    p = plan(vol, cam, Sampling(rate=1.5))
    assert not p.exact_lengths and p.full_slab_length is None
    assert p.needed_len <= p.max_len < p.needed_len * 2 ** (1 / 8) * (1 + 1e-12)
    assert p.needed_len == pytest.approx(min(p.full_slab, longest_chord(vol, cam)), rel=1e-12)
    assert p.delta == pytest.approx(vol.spacing[0] / 1.5)
    np.testing.assert_allclose(table_lengths(p.max_len, 4), p.max_len * np.arange(1, 5) / 4)
    assert plan(vol, cam, Sampling(jitter=True, split="none", slabs_per_fragment=1)).cap_pieces == 2
    assert plan(vol, cam, Sampling(jitter=True, split="none")).cap_pieces == 1   # packed: cut at planes
    assert plan(vol, cam, Sampling(jitter=True, split="nodes")).cap_pieces == 1  # node split: pieces at lmax
    assert plan(vol, cam, Sampling(jitter=True, method="riemann")).cap_pieces == 1
    assert segment_cuts(Sampling(split="none", slabs_per_fragment=1)) == ("next plane", "first plane", "box exit")
    assert segment_cuts(Sampling(split="nodes", slabs_per_fragment=1)) == ("next plane", "first plane", "box exit", "node planes",
                                        "last length node")
    assert segment_cuts(Sampling(method="riemann", slabs_per_fragment=1)) == ("next plane", "first plane", "box exit")
    # The eye inside the volume (issue 13): the near plane cuts the region, no error.
    inside = plan(vol, cam.replace(distance=0.1), Sampling())
    assert inside.region.near is not None and inside.n_cap > 0 and inside.n_planes > 0


# -- frames, display texture, lazy data ---------------------------------------------------------
def test_renderer_takes_option_objects_and_returns_a_frame(ctx):
    from slicer.engine.renderer import Renderer, render

    vol = marschner_lobb(9)
    cam = Camera.fit(vol.extent, width=12, height=10, azimuth=20.0)
    c, s = Classification(tf=_tf(), table_size=32), Sampling(slices=9)
    with Renderer(ctx=ctx) as r:
        frame = r.render(vol, cam, c, s)
        assert isinstance(frame, Frame) and frame.image.shape == (10, 12, 4)
        assert frame.info.slices == 9 and frame.info.table.size == 32 and r.last_info is frame.info
        assert frame.info.as_dict()["table"]["source"] == "baked"
        same = render(vol, cam, _tf(), renderer=r, slices=9, table_size=32)
        np.testing.assert_array_equal(same.image, frame.image)
        # Left on the GPU: the render target holds the same pixels in GL row order.
        kept = r.render(vol, cam, c, s, read=False)
        assert kept.image is None
        with ctx:
            raw = np.frombuffer(kept.texture.read(), dtype=np.float32).reshape(10, 12, 4)
        np.testing.assert_array_equal(raw[::-1], frame.image)


def test_memory_mapped_data_stays_mapped_and_renders_the_same(ctx, tmp_path):
    from slicer.engine.renderer import render

    data = marschner_lobb(9).data
    path = tmp_path / "v.npy"
    np.save(path, data)
    mapped = np.load(path, mmap_mode="r")
    vol = Volume(mapped, name="mapped")
    assert np.shares_memory(vol.data, mapped)          # no copy at construction
    cam = Camera.fit(vol.extent, width=10, height=10, azimuth=15.0)
    a = render(vol, cam, _tf(), ctx=ctx, slices=8, table_size=32).image
    b = render(Volume(np.array(data)), cam, _tf(), ctx=ctx, slices=8, table_size=32).image
    np.testing.assert_array_equal(a, b)
    # Non-contiguous views too (uploaded as a contiguous copy).
    view = Volume(np.asfortranarray(data))
    np.testing.assert_array_equal(render(view, cam, _tf(), ctx=ctx, slices=8, table_size=32).image, b)
    assert math.isfinite(vol.data_range[1])


@pytest.mark.parametrize("kw, words", [
    (dict(slicing="2d"), "slicing='2d'"), (dict(filter="cubic"), "filter='cubic'"),
    (dict(filter="bspline"), "filter='bspline'")])
def test_texel_exact_is_refused_where_it_does_not_apply(kw, words):
    with pytest.raises(InputError, match="texel_exact=True works with") as err:
        Sampling(texel_exact=True, **kw)
    assert words in str(err.value)
    with pytest.raises(InputError, match="texel_exact"):
        Sampling(texel_exact="yes")
    assert Sampling(texel_exact=True).texel_exact is True
