"""Stochastic jittering: exactness on constant volumes, reproducibility, and what it does to rings.

References: closed forms for constant volumes (``α = 1 - exp(-τ chord)``,
colour ``c α``), chords from a numpy ray-box test; the wood-grain scene of
``benchmarks.quality`` against a 1024-slab pre-integrated render.
"""
import math

import numpy as np
import pytest

from benchmarks import metrics
from benchmarks.quality import wood_grain_case
from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.gl.gpu import jitter_noise
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import constant_volume, marschner_lobb

COLOR = np.array([0.8, 0.5, 0.2])
TAU = 0.7


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _chords(camera, box_min, box_max):
    o, d = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (box_min - o) / d, (box_max - o) / d
    near = np.maximum(np.nanmax(np.minimum(a, b), axis=-1), 0.0)
    far = np.nanmin(np.maximum(a, b), axis=-1)
    return np.maximum(far - near, 0.0)


def _interior(chord):
    """Pixels whose 8 neighbours also hit the box (silhouette pixels may go either way)."""
    hit = chord > 0
    pad = np.pad(hit, 1)
    out = hit.copy()
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out &= pad[dy:dy + hit.shape[0], dx:dx + hit.shape[1]]
    return out


def test_noise_is_seeded_uniform():
    a, b = jitter_noise(5), jitter_noise(5)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (64, 64) and a.dtype == np.float32
    assert 0.0 <= a.min() and a.max() < 1.0 and abs(a.mean() - 0.5) < 0.02
    assert np.abs(jitter_noise(6) - a).max() > 0.5


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("slicing", ["3d", "2d"])
@pytest.mark.parametrize("method", ["riemann", "preint"])
def test_constant_volume_unchanged_by_jitter(renderer, projection, slicing, method):
    vol = constant_volume((9, 10, 11), 0.5)
    tf = TransferFunction([0.0, 1.0], [COLOR] * 2, [TAU, TAU])
    cam = Camera.fit(vol.extent, width=48, height=40, azimuth=33, elevation=21, projection=projection)
    img = render(vol, cam, tf, method=method, slicing=slicing, slices=7, jitter=True, seed=3, renderer=renderer).image
    chord = _chords(cam, vol.box_min, vol.box_max)
    inside = _interior(chord)
    alpha = 1.0 - np.exp(-TAU * chord)
    # Riemann is exact for a constant TF at any segment length; the pre-integrated table
    # is linear in length between its 32 nodes (jittered caps sit between nodes).
    tol = 2e-5 if method == "riemann" else 1e-3
    np.testing.assert_allclose(img[..., 3][inside], alpha[inside], rtol=0, atol=tol)
    np.testing.assert_allclose(img[..., :3][inside], (alpha[..., None] * COLOR)[inside], rtol=0, atol=tol)


def test_same_seed_same_image_other_seed_other_image(renderer):
    vol = marschner_lobb(17)
    tf = TransferFunction([0.0, 0.5, 1.0], [[1, 0.5, 0.2], [0.2, 0.5, 1], [1, 1, 1]], [0.0, 2.0, 4.0])
    cam = Camera.fit(vol.extent, width=40, height=40, azimuth=20, elevation=15)
    opts = dict(method="riemann", slices=12, table_size=64)
    a = render(vol, cam, tf, jitter=True, seed=1, **opts, renderer=renderer).image
    b = render(vol, cam, tf, jitter=True, seed=1, **opts, renderer=renderer).image
    c = render(vol, cam, tf, jitter=True, seed=2, **opts, renderer=renderer).image
    plain = render(vol, cam, tf, **opts, renderer=renderer).image
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01
    assert np.abs(a - plain).max() > 0.01
    assert renderer.last_info.jitter is None


def _rings_and_noise(renderer, method, slices, jitter):
    vol, tf, cam, ring = wood_grain_case(size=96)
    ref = render(vol, cam, tf, method="preint", slices=1024, renderer=renderer).image
    img = render(vol, cam, tf, method=method, slices=slices, jitter=jitter, seed=1, renderer=renderer).image
    err = metrics.error_field(img, ref)
    period = ring(method, renderer.last_info)["period_px"]
    # Rings are vertical: what varies down a column is noise.
    noise = float(np.sqrt(np.mean((err - err.mean(axis=0, keepdims=True)) ** 2)))
    return metrics.ring_amplitude(err, period_px=period), noise


@pytest.mark.parametrize("slices", [16, 32])
def test_jitter_trades_riemann_rings_for_noise(renderer, slices):
    amp, noise = _rings_and_noise(renderer, "riemann", slices, False)
    amp_j, noise_j = _rings_and_noise(renderer, "riemann", slices, True)
    # Measured (128 px): rings 0.46 / 0.56 -> 0.003 / 0.007; noise 1e-6 -> 0.40 / 0.41.
    assert amp > 0.2 and amp_j < 0.05 * amp
    assert noise < 1e-4 and noise_j > 0.1


def test_bad_jitter_input(renderer):
    vol = constant_volume((4, 4, 4), 0.5)
    tf = TransferFunction([0.0, 1.0], [COLOR] * 2, [TAU, TAU])
    cam = Camera.fit(vol.extent, width=8, height=8)
    with pytest.raises(InputError, match="seed"):
        render(vol, cam, tf, jitter=True, seed=-1, renderer=renderer).image
    with pytest.raises(InputError, match="jitter"):
        render(vol, cam, tf, jitter="yes", renderer=renderer).image
