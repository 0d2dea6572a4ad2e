"""The 2D full-slab table (``Renderer(full_slab_table=True)``, ``TABLE_2D_FULL``): full slabs of
an orthographic frame read a table baked at their one length, cut segments the 3D table's
length axis.

References: a cold bake at that length (:func:`preint.table.bake_arrays`, float64 kernels
rounded to float32 once), and the same frame drawn from the 3D table alone at a length grid
whose last node is that length exactly (so the 3D lookup of a full slab hits a node).
"""
import numpy as np
import pytest

from preint.table import bake_arrays, bake_lit_arrays
from preint.transfer import TransferFunction
from slicer.engine import renderer as renderer_module
from slicer.engine.renderer import Renderer
from slicer.gl.gpu import back_texels, depth_texels
from slicer.io.synthetic import marschner_lobb
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling
from slicer.planning.frameplan import plan

#: Frame against frame: the two lookups differ only in float32 rounding (the 3D lookup's
#: length coordinate lands within ~1e-7 of the last node; the 2D table is baked at the
#: float32 length, the 3D one at the float64 one).  Measured <= 1.7e-7 (0 for 3D unpacked).
FRAME_TOL = 1e-6


@pytest.fixture(scope="module")
def ml():
    return marschner_lobb(33)


def _tf():
    return TransferFunction([0.0, 0.3, 0.65, 1.0],
                            [[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 1.0], [1.0, 1.0, 0.2]],
                            [0.05, 0.35, 0.1, 0.25])


def _camera(vol, projection="orthographic"):
    return Camera.fit(vol.extent, width=48, height=48, azimuth=35.0, elevation=20.0,
                      projection=projection, target=vol.center)


def _cls(lit):
    return Classification(tf=_tf(), table_size=64, length_samples=8,
                          lighting=Lighting() if lit else None)


def _frames(monkeypatch, ml, cam, cls, sampling):
    """``(frame, reference)``: drawn with the full-slab table, and from the 3D table alone.

    Both 3D tables have their last length node at the full-slab length (2D stacks round
    ``lmax`` up otherwise), so that cut segments read the same table in both frames.
    """
    full = plan(ml, cam, sampling, cls).full_slab_length
    frames = []
    with monkeypatch.context() as m:
        m.setattr(renderer_module, "table_lengths", lambda max_len, n: np.linspace(full / n, full, n))
        for use in (True, False):
            with Renderer(full_slab_table=use) as r:
                frames.append(r.render(ml, cam, cls, sampling))
            assert frames[-1].info.table.length_range[1] == pytest.approx(full, rel=1e-12)
    assert frames[0].info.table.full_slab_length == float(np.float32(full))
    assert frames[1].info.table.full_slab_length is None
    return frames[0].image, frames[1].image


@pytest.mark.parametrize("slicing", ["3d", "2d"])
@pytest.mark.parametrize("lit", [False, True], ids=["unlit", "lit"])
@pytest.mark.parametrize("pack", [1, 4])
def test_full_slab_table_frame_is_the_3d_table_frame(monkeypatch, ml, slicing, lit, pack):
    """3D and 2D slicing, unlit and lit, packed or not (cut segments: caps, the box's exit)."""
    cam, cls = _camera(ml), _cls(lit)
    sampling = Sampling(slicing=slicing, slabs_per_fragment=pack)
    image, base = _frames(monkeypatch, ml, cam, cls, sampling)
    assert base[..., 3].max() > 0.3
    err = float(np.abs(image - base).max())
    assert err <= FRAME_TOL, (slicing, lit, pack, err)


@pytest.mark.parametrize("options", [dict(projection="perspective"), dict(projection="perspective", slicing="2d"),
                                     dict(split="nodes"), dict(method="riemann")],
                         ids=["perspective", "perspective-2d", "nodes", "riemann"])
def test_frames_that_do_not_use_it(ml, options):
    """Perspective (full-slab lengths vary per pixel), node split (every slab cut), Riemann."""
    options = dict(options)
    cam = _camera(ml, options.pop("projection", "orthographic"))
    with Renderer(full_slab_table=True) as r:
        frame = r.render(ml, cam, _cls(False), Sampling(**options))
    assert frame.info.table is None or frame.info.table.full_slab_length is None


def test_off_by_default(ml):
    with Renderer() as r:
        assert r.render(ml, _camera(ml), _cls(False), Sampling()).info.table.full_slab_length is None


def test_orbiting_rebakes_only_when_the_length_changes(ml):
    """Orthographic 3D slicing at a rate: the slab length is the spacing's, at any angle."""
    cls, sampling = _cls(False), Sampling()
    turned = Camera.fit(ml.extent, width=48, height=48, azimuth=80.0, elevation=-10.0, target=ml.center)
    with Renderer(full_slab_table=True) as r:
        first = r.render(ml, _camera(ml), cls, sampling).info.table
        again = r.render(ml, turned, cls, sampling).info.table
        assert not first.cached and again.cached
        assert first.full_slab_length == again.full_slab_length
        assert len(r.resources.full_tables) == 1


@pytest.mark.parametrize("lit", [False, True], ids=["unlit", "lit"])
def test_full_slab_texels_are_a_cold_bake(ml, lit):
    """The bound 2D table is :func:`depth_texels` of a cold bake at the float32 length, and its
    alpha agrees with the float64 closed form of a constant segment to float32 rounding."""
    cls = _cls(lit)
    cam = _camera(ml)
    with Renderer(full_slab_table=True) as r:
        frame = r.render(ml, cam, cls, Sampling())
        length = frame.info.table.full_slab_length
        with r.ctx:
            (main, back), _ = r.resources.full_slab_tables(cls.tf, 64, "exact", length, lit=lit)
            got = np.frombuffer(main.read(), np.float32).reshape(64, 64, 4)
            got_back = None if back is None else np.frombuffer(back.read(), np.float32).reshape(64, 64, 4)
    colors, extinction = cls.tf.sample(64)
    if lit:
        rgba, back_rgba = bake_lit_arrays(colors, extinction, lengths=[length])
        np.testing.assert_array_equal(got_back, back_texels(back_rgba, rgba, depth_texels(rgba, colors))[0])
    else:
        rgba = bake_arrays(colors, extinction, lengths=[length])
    np.testing.assert_array_equal(got, depth_texels(rgba, colors)[0])
    # Diagonal (constant scalar): alpha = 1 - exp(-tau length) in float64; within 2 float32 ulps.
    alpha = 1.0 - np.exp(-np.asarray(extinction, np.float64) * length)
    diag = rgba[0, np.arange(64), np.arange(64), 3].astype(np.float64)
    np.testing.assert_allclose(diag, alpha, rtol=0, atol=2.5e-7)
