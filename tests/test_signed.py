"""Every stored dtype renders as its values, not its bit pattern (real-scans issue).

A CT is int16 with air at -1024; llvmpipe stores negative R16_SNORM texels as 0,
so the renderer must never rely on signed normalised textures.  Reference: the
same values stored as float32 (an R32F texture) give the same image.
"""
import numpy as np
import pytest

from preint.transfer import TransferFunction
from slicer.model.lighting import Lighting
from slicer.reference.rays import render_reference
from slicer.engine.renderer import COMPOSITING, Renderer, render
from slicer.model.volume import Volume

from benchmarks.dtype_cases import CAMERA, RANGES, SHAPE, dtype_pair, dtype_tf


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


# iso needs 3D slicing (its 2D refusal is tested in tests/test_iso.py).
MODES = [(c, s) for s in ("3d", "2d") for c in COMPOSITING if not (c == "iso" and s == "2d")]


@pytest.mark.parametrize("dtype", list(RANGES))
@pytest.mark.parametrize("compositing,slicing", MODES)
def test_dtype_matches_float32(renderer, dtype, compositing, slicing):
    stored, as_float = dtype_pair(dtype)
    lo, hi = RANGES[dtype]
    if dtype == "int8":
        assert stored.data.dtype == np.int16
    tf = dtype_tf(lo, hi) if compositing in ("over", "under") else None
    opts = dict(compositing=compositing, slicing=slicing, slices=20, table_size=64,
                scalar_range=None if tf is not None else (lo, hi))
    if compositing == "iso":
        opts["iso"] = 0.5 * (lo + hi)          # data units: the same raw value in both
    a = render(stored, CAMERA, tf, **opts, renderer=renderer).image
    b = render(as_float, CAMERA, tf, **opts, renderer=renderer).image
    assert np.max(np.abs(b)) > 0.05           # the picture is not empty
    # iso shades at the hit, whose position carries the texel format's rounding divided by the
    # scalar's slope there: measured 1.5e-4 at one pixel (int8: a 255-wide range in R16).
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-3 if compositing == "iso" else 1e-4)


def test_constant_negative_volumes_differ(renderer):
    # The reported bug: constant int16 volumes of -1024, -500 and 0 gave the same pixel.
    tf = TransferFunction([-1100.0, 100.0], [[1, 1, 1], [1, 1, 1]], [0.0, 0.5])
    pixels = []
    for value in (-1024, -500, 0):
        vol = Volume(np.full(SHAPE, value, np.int16))
        img = render(vol, CAMERA, tf, slices=16, table_size=64, renderer=renderer).image
        pixels.append(float(img[18, 20, 3]))
    tau = 0.5 * (np.array([-1024, -500, 0]) + 1100) / 1200
    assert pixels[0] < pixels[1] < pixels[2]
    # Centre ray of the orbit camera: compare with the closed form over the same chord.
    ratio = np.log1p(-np.array(pixels)) / tau
    np.testing.assert_allclose(ratio, ratio[1], rtol=2e-3)


@pytest.mark.parametrize("dtype", ["int16", "int8", "uint16"])
@pytest.mark.parametrize("method", ["preint", "riemann"])
def test_lit_dtype_matches_float32(renderer, dtype, method):
    stored, as_float = dtype_pair(dtype)
    lo, hi = RANGES[dtype]
    opts = dict(method=method, slices=20, table_size=64, lighting=Lighting())
    a = render(stored, CAMERA, dtype_tf(lo, hi), **opts, renderer=renderer).image
    b = render(as_float, CAMERA, dtype_tf(lo, hi), **opts, renderer=renderer).image
    assert np.max(b[..., 3]) > 0.05
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)


@pytest.mark.parametrize("dtype", ["int16", "uint8"])
def test_reference_dtype_matches_float32(dtype):
    stored, as_float = dtype_pair(dtype)
    lo, hi = RANGES[dtype]
    cam = CAMERA.replace(width=16, height=14)
    a, _ = render_reference(stored, cam, dtype_tf(lo, hi), table_size=64, max_halvings=0)
    b, _ = render_reference(as_float, cam, dtype_tf(lo, hi), table_size=64, max_halvings=0)
    assert np.max(b[..., 3]) > 0.05
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
