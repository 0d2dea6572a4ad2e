"""Residual table error: a scalar linear in world space against the float64 reference.

Pre-integration is exact in principle for such a field at any slice count; what is left is
the table's interpolation (front/back index, length).  Texels hold (C / α, optical depth),
see :func:`slicer.gl.gpu.depth_texels`.
"""
import numpy as np
import pytest

from preint.presets import get_preset
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.gl.gpu import back_texels, depth_texels
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render
from slicer.model.volume import Volume


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def linear_volume(n=(17, 15, 13), spacing=(1.0, 1.2, 0.9), g=(0.3, -0.25, 0.31)):
    """``0.5 + g . p / max extent`` on the nodes (inside (0, 1): the TF's clamp adds no kink)."""
    axes = [np.arange(k) * s - 0.5 * (k - 1) * s for k, s in zip(n, spacing)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    f = 0.5 + (g[0] * x + g[1] * y + g[2] * z) / max((k - 1) * s for k, s in zip(n, spacing))
    return Volume(f.transpose(2, 1, 0).astype(np.float32), spacing=spacing, name="linear")


def test_depth_texels_round_trip_and_limits():
    rng = np.random.default_rng(1)
    alpha = rng.uniform(0.0, 0.999, (2, 5, 5))
    alpha[0, 1, 2] = 0.0
    k = rng.uniform(0.0, 1.0, (2, 5, 5, 3))
    rgba = np.concatenate([k * alpha[..., None], alpha[..., None]], axis=-1)
    colors = rng.uniform(0.0, 1.0, (5, 3))
    tex = depth_texels(rgba, colors)
    back_alpha = 1.0 - np.exp(-tex[..., 3].astype(np.float64))
    np.testing.assert_allclose(back_alpha, alpha, atol=1e-6)
    np.testing.assert_allclose(tex[..., :3] * back_alpha[..., None], rgba[..., :3], atol=1e-6)
    # Empty entry: the mean colour's limit (c_front + c_back) / 2, or the nearest along back.
    np.testing.assert_allclose(tex[0, 1, 2, :3], 0.5 * (colors[1] + colors[2]), rtol=1e-6)
    np.testing.assert_allclose(depth_texels(rgba)[0, 1, 2, :3], k[0, 1, 1], rtol=1e-5)
    back = 0.3 * rgba
    bt = back_texels(back, rgba, tex)
    np.testing.assert_allclose(bt[1], 0.3 * np.concatenate([k[1], np.ones((5, 5, 1))], -1),
                               rtol=1e-5)
    np.testing.assert_allclose(bt[0, 1, 2], np.r_[0.5 * tex[0, 1, 2, :3], 0.5], rtol=1e-6)


@pytest.mark.parametrize("view", [dict(), dict(azimuth=30, elevation=20),
                                  dict(azimuth=45, elevation=35.26),
                                  dict(azimuth=30, elevation=20, projection="perspective")])
def test_linear_field_within_1e3_at_default_settings(renderer, view):
    """Default table (256, 32 lengths), smooth TF: max abs < 1e-3 at 2..64 slices.

    Measured (32² px, 45°/35°): 1e-5 for any length count 8..128 (optical depth is linear
    in length), 3.7e-5 at table size 128, 3e-6 at 512.  A field that leaves (0, 1) is
    clamped: a kink no cut follows (7.7e-4 there).  The spikes preset (peaks 1.5 TF samples
    wide) is the floor: 3.2e-2 at 256, 9.9e-3 at 512 (front/back interpolation across a peak).
    """
    vol = linear_volume()
    assert 0.0 < vol.data.min() and vol.data.max() < 1.0
    ramp = get_preset("ramp")
    tf = TransferFunction(ramp.scalars, ramp.colors, ramp.extinction * 2.0)
    cam = Camera.fit(vol.extent, width=32, height=32, **view)
    ref, info = render_reference(vol, cam, tf, table_size=256, tol=1e-6)
    assert ref[..., 3].max() > 0.8
    for slices in (2, 3, 5, 16, 64):
        img = render(vol, cam, tf, slices=slices, renderer=renderer).image
        assert np.abs(img - ref).max() < 1e-3, (slices, np.abs(img - ref).max())
