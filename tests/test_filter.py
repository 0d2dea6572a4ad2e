"""filter="cubic"/"bspline" (Sampling.filter) on the real GL context, against the CPU reference.

Reference: :func:`slicer.reference.render_reference` with the same filter (float64 4x4x4
B-spline sums of the same float32 coefficients, cut at node planes, converged).
"""
import numpy as np
import pytest

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer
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


def _volume(dtype=np.float32):
    z, y, x = np.mgrid[0:9, 0:10, 0:11]
    data = 0.5 + 0.4 * np.sin(0.7 * x + 0.3 * y) * np.cos(0.5 * z)
    if dtype == np.uint16:
        return Volume(np.round(data * 60000).astype(np.uint16), spacing=(1.0, 1.1, 1.5), name="u16")
    return Volume(data.astype(np.float32), spacing=(1.0, 1.1, 1.5), name="smooth")


def _camera(vol):
    return Camera.fit(vol.extent, width=40, height=32, azimuth=30, elevation=20)


def test_filter_option_validated():
    assert Sampling().filter == "linear" and not Sampling().cubic
    assert Sampling(filter="bspline").cubic
    with pytest.raises(InputError, match="filter='quintic' is not known"):
        Sampling(filter="quintic")
    with pytest.raises(InputError, match="slicing='3d'"):
        Sampling(filter="cubic", slicing="2d")


@pytest.mark.parametrize("filt", ["cubic", "bspline"])
def test_gl_equals_cpu_reference(renderer, filt):
    """Max abs over RGBA, 4 slabs per voxel, node split: measured 1.5e-3 (cubic), 1.3e-3
    (bspline), as linear's 9.8e-4 against its own reference (the table's error, not the
    filter's); against the *linear* reference the cubic image differs by > 1e-2."""
    vol = _volume()
    cam = _camera(vol)
    cls = Classification(tf=_tf(), table_size=TABLE_N)
    frame = renderer.render(vol, cam, cls, Sampling(rate=4, split="nodes", filter=filt))
    assert frame.info.filter == filt
    ref, info = render_reference(vol, cam, _tf(), table_size=TABLE_N, filter=filt, tol=1e-4)
    assert info["converged"]
    assert np.max(np.abs(frame.image - ref)) < 2e-3
    linear_ref, _ = render_reference(vol, cam, _tf(), table_size=TABLE_N, tol=1e-3)
    assert np.max(np.abs(frame.image - linear_ref)) > 1e-2


def test_integer_data_and_its_scale(renderer):
    """uint16 data: the coefficient texture holds raw values (scale 1), same image as float32."""
    a, b = _volume(), _volume(np.uint16)
    cam = _camera(a)
    s = Sampling(rate=2, filter="cubic")
    img_a = renderer.render(a, cam, Classification(tf=_tf(), table_size=TABLE_N), s).image
    img_b = renderer.render(b, cam, Classification(tf=_tf(), table_size=TABLE_N,
                                                   scalar_range=(0.0, 60000.0)), s).image
    assert np.max(np.abs(img_a - img_b)) < 2e-4     # the uint16 quantisation (1/60000)


def test_lighting_uses_the_spline_gradient(renderer):
    """Lit cubic against the lit cubic reference (the spline's central differences one node
    apart): measured 1.3e-2 max abs, 3.2e-4 mean, as lit linear against its own reference
    (1.6e-2, 2.9e-4: lighting is linear along a GL segment).  Against the lit *linear*
    reference (trilinear node gradients) the mean is 8.6e-3: the gradient is the spline's."""
    vol = _volume()
    cam = _camera(vol)
    li = Lighting()
    cls = Classification(tf=_tf(), table_size=TABLE_N, lighting=li)
    img = renderer.render(vol, cam, cls, Sampling(rate=4, split="nodes", filter="cubic")).image
    ref, info = render_reference(vol, cam, _tf(), table_size=TABLE_N, filter="cubic", lighting=li,
                                 tol=1e-3)
    assert info["converged"]
    err = np.abs(img - ref)
    assert err.max() < 2e-2 and err.mean() < 6e-4
    linear_ref, _ = render_reference(vol, cam, _tf(), table_size=TABLE_N, lighting=li, tol=1e-3)
    assert np.mean(np.abs(img - linear_ref)) > 10 * err.mean()


def test_bricks_skip_with_coefficient_ranges(renderer):
    """Bricked cubic (skipping on the coefficients' ranges, apron + 1) equals unbricked."""
    z, y, x = np.mgrid[0:24, 0:24, 0:24]
    data = np.where((x - 18) ** 2 + (y - 18) ** 2 + (z - 17) ** 2 < 8, 1.0, 0.0).astype(np.float32)
    vol = Volume(data, spacing=(1.0, 1.0, 1.0), name="ball")
    cam = _camera(vol)
    tf = TransferFunction([0.0, 0.3, 1.0], [[1, 1, 1], [1, 0.5, 0.2], [0.2, 0.5, 1.0]], [0.0, 0.0, 2.0])
    cls = Classification(tf=tf, table_size=TABLE_N)
    plain = renderer.render(vol, cam, cls, Sampling(rate=2, filter="cubic")).image
    frame = renderer.render(vol, cam, cls, Sampling(rate=2, filter="cubic", bricks=8))
    assert frame.info.bricks.skipped > 0
    assert np.max(np.abs(frame.image - plain)) < 1e-4


def test_coefficient_texture_counts_in_the_budget(gl_session):
    vol = _volume()
    with Renderer(ctx=gl_session) as r:
        nodes = vol.data.size * 2          # float32 volume: fits 2x its own bytes...
        r.memory_budget_bytes = nodes * 4 // 2 + 1024
        r.render(vol, _camera(vol), Classification(tf=_tf(), table_size=TABLE_N), Sampling())
        # ...but the padded coefficients (11 + 2) x (10 + 2) x (9 + 2) x 4 bytes do not.
        r.memory_budget_bytes = 13 * 12 * 11 * 4 - 1
        with pytest.raises(InputError, match="coefficient texture.*filter='linear'"):
            r.render(vol, _camera(vol), Classification(tf=_tf(), table_size=TABLE_N),
                     Sampling(filter="cubic", streaming=False))
        # By default such a frame streams coefficient windows (tests/test_cubic_stream.py);
        # this budget holds none of them (refused when the brick edge is chosen).
        with pytest.raises(InputError, match="brick window.*at most 0.0008.* MiB.*memory_budget_bytes"):
            r.render(vol, _camera(vol), Classification(tf=_tf(), table_size=TABLE_N),
                     Sampling(filter="cubic"))


def test_terrace_measures_of_the_benchmark():
    """benchmarks.bench_filter's measures on stripes along z (image rows) of amplitude 0.1."""
    from benchmarks.bench_filter import terrace_measures
    period = 5.0
    rows = np.arange(64, dtype=np.float64)[:, None]
    image = np.ones((64, 64, 4))
    image[..., :3] = (0.5 + 0.1 * np.cos(2 * np.pi * rows / period))[..., None]
    m = terrace_measures(image, period)
    assert m["slice_locked"] == pytest.approx(0.1, abs=2e-3)
    assert m["hp_x"] < 1e-12 and m["hp_z"] > 0.06       # RMS of a 0.1 cosine: 0.0707
