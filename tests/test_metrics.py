"""Benchmark metrics against known answers and published colour-science values."""
import math

import numpy as np
import pytest

from benchmarks import metrics
from preint.errors import InputError


def test_rmse_psnr_max_of_a_known_error():
    rng = np.random.default_rng(1)
    ref = rng.uniform(0, 1, (32, 48, 4))
    sign = np.where((np.indices((32, 48)).sum(axis=0) % 2) == 0, 1.0, -1.0)[..., None]
    img = ref + 0.01 * sign  # every channel off by exactly 0.01: MSE = 1e-4
    assert metrics.rmse(img, ref) == pytest.approx(0.01, rel=1e-9)
    assert metrics.psnr(img, ref) == pytest.approx(40.0, abs=1e-7)
    assert metrics.psnr(img, ref, peak=10.0) == pytest.approx(60.0, abs=1e-7)
    assert metrics.max_abs(img, ref) == pytest.approx(0.01, rel=1e-9)
    assert metrics.psnr(ref, ref) == math.inf


def test_psnr_of_gaussian_noise():
    rng = np.random.default_rng(2)
    ref = np.zeros((256, 256, 4))
    noisy = ref + rng.normal(0.0, 0.02, ref.shape)
    # sigma 0.02 -> 10 log10(1 / 4e-4) = 33.979 dB; the sample MSE is within 1% (0.04 dB).
    assert metrics.psnr(noisy, ref) == pytest.approx(33.9794, abs=0.05)


@pytest.mark.parametrize("srgb, lab", [
    # Published CIELAB (D65) of the sRGB primaries and grey (Lindbloom's calculator values).
    ((1.0, 0.0, 0.0), (53.2408, 80.0925, 67.2032)),
    ((0.0, 1.0, 0.0), (87.7347, -86.1827, 83.1793)),
    ((0.0, 0.0, 1.0), (32.2970, 79.1875, -107.8602)),
    ((1.0, 1.0, 1.0), (100.0, 0.0, 0.0)),
    ((0.5, 0.5, 0.5), (53.3890, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
])
def test_srgb_to_lab_matches_published_values(srgb, lab):
    np.testing.assert_allclose(metrics.srgb_to_lab(np.array(srgb)), lab, rtol=0, atol=2e-4)


@pytest.mark.parametrize("lab1, lab2, de", [
    # Sharma, Wu & Dalal (2005), CIEDE2000 test data (pairs 1, 2, 3, 7, 17, 18, 19, 20, 21).
    ((50, 2.6772, -79.7751), (50, 0, -82.7485), 2.0425),
    ((50, 3.1571, -77.2803), (50, 0, -82.7485), 2.8615),
    ((50, 2.8361, -74.0200), (50, 0, -82.7485), 3.4412),
    ((50, 0, 0), (50, -1, 2), 2.3669),
    ((50, 2.5, 0), (73, 25, -18), 27.1492),
    ((50, 2.5, 0), (61, -5, 29), 22.8977),
    ((50, 2.5, 0), (56, -27, -3), 31.9030),
    ((50, 2.5, 0), (58, 24, 15), 19.4535),
    ((50, 2.5, 0), (50, 3.1736, 0.5854), 1.0000),
])
def test_ciede2000_matches_sharma_test_data(lab1, lab2, de):
    assert metrics.ciede2000(np.array(lab1, float), np.array(lab2, float)) == pytest.approx(de, abs=6e-5)
    # Symmetric in its arguments.
    assert metrics.ciede2000(np.array(lab2, float), np.array(lab1, float)) == pytest.approx(de, abs=6e-5)


def test_delta_e_composites_over_the_background():
    # A half-transparent pure red over white versus its straight colour, computed by hand.
    img = np.zeros((2, 3, 4))
    img[...] = (0.5, 0.0, 0.0, 0.5)  # premultiplied: straight red, alpha 0.5
    ref = np.zeros((2, 3, 4))  # empty
    shown = metrics.linear_to_lab(np.array([1.0, 0.5, 0.5]))  # 0.5 red + 0.5 white
    white = metrics.linear_to_lab(np.ones(3))
    expected = float(np.linalg.norm(shown - white))
    got = metrics.delta_e(img, ref, background=(1, 1, 1), formula="76")
    assert got["formula"] == "CIE76"
    assert got["mean"] == pytest.approx(expected, abs=1e-12) and got["max"] == pytest.approx(expected)
    # Over black the empty pixel is black: a different, also hand-computed value.
    shown_k = metrics.linear_to_lab(np.array([0.5, 0.0, 0.0]))
    got_k = metrics.delta_e(img, ref, background=(0, 0, 0), formula="2000")
    assert got_k["mean"] == pytest.approx(float(metrics.ciede2000(shown_k, np.zeros(3))), abs=1e-12)
    assert metrics.delta_e(ref, ref)["max"] == 0.0


@pytest.mark.parametrize("angle", [0.0, 90.0, 30.0])
def test_ring_amplitude_finds_a_known_sinusoid(angle):
    rng = np.random.default_rng(3)
    rows, cols = np.indices((96, 128), dtype=float)
    period, amp = 7.3, 0.02
    u = cols * math.cos(math.radians(angle)) + rows * math.sin(math.radians(angle))
    err = amp * np.cos(2 * math.pi * u / period + 1.1) + 0.003 + rng.normal(0, 0.01, u.shape)
    # Noise 0.01 over ~12000 pixels leaves ~1.3e-4 on the amplitude.
    assert metrics.ring_amplitude(err, period_px=period, angle_deg=angle) == pytest.approx(amp, abs=8e-4)
    # At another frequency, or across the rings, the component is small.
    assert metrics.ring_amplitude(err, period_px=3.1, angle_deg=angle) < 1e-3
    assert metrics.ring_amplitude(err, period_px=period, angle_deg=angle + 90) < 2e-3
    # A mask keeps only part of the image and still finds it.
    mask = (rows > 20) & (cols < 100)
    assert metrics.ring_amplitude(err, period_px=period, angle_deg=angle, mask=mask) == pytest.approx(
        amp, abs=1e-3)


def test_error_field_and_ring_period():
    a = np.zeros((2, 2, 4))
    b = np.zeros((2, 2, 4))
    a[..., :] = (0.1, 0.2, 0.3, 0.4)
    np.testing.assert_allclose(metrics.error_field(a, b), 0.4)
    np.testing.assert_allclose(metrics.error_field(a, b, channel="luminance"),
                               0.2126729 * 0.1 + 0.7151522 * 0.2 + 0.0721750 * 0.3)
    np.testing.assert_allclose(metrics.error_field(a, b, channel="mean"), 0.25)
    assert metrics.ring_period_px(slab_spacing=0.5, tilt_deg=45.0, pixel_size=0.1) == pytest.approx(5.0)
    assert metrics.ring_period_px(slab_spacing=0.5, tilt_deg=60.0, pixel_size=0.1) == pytest.approx(
        5.0 / math.sqrt(3))


def test_bad_inputs_are_input_errors():
    with pytest.raises(InputError, match="same shape"):
        metrics.rmse(np.zeros((2, 2, 4)), np.zeros((2, 3, 4)))
    with pytest.raises(InputError, match="NaN"):
        metrics.psnr(np.full((2, 2, 4), np.nan), np.zeros((2, 2, 4)))
    with pytest.raises(InputError, match="formula"):
        metrics.delta_e(np.zeros((2, 2, 4)), np.zeros((2, 2, 4)), formula="94")
    with pytest.raises(InputError, match="period_px"):
        metrics.ring_amplitude(np.zeros((4, 4)), period_px=0)


# -- benchmarks.quality: the record machinery ---------------------------------------------------
from benchmarks import quality  # noqa: E402


def _rec(method, slices, psnr, **extra):
    rec = {"dataset": "d", "tf_digest": "x", "tf": "t", "view": "v", "table_size": 256,
           "method": method, "slices": slices, "slices_requested": slices, "rate": None,
           "slices_per_voxel": None if slices is None else slices / 32, "psnr": psnr}
    rec.update(extra)
    return rec


def test_slices_needed_interpolates_in_log_slices():
    recs = [_rec("a", s, p) for s, p in [(64, 50.0), (8, 20.0), (16, 30.0), (32, 45.0)]]
    recs += [_rec("b", s, p) for s, p in [(8, 41.0), (16, 60.0)]]
    recs += [_rec("c", s, p) for s, p in [(8, 10.0), (16, 39.9)]]
    rows = {r["method"]: r for r in quality.slices_needed(recs, psnr=40.0)}
    # Between (16, 30 dB) and (32, 45 dB): log2 s = 4 + 10/15.
    assert rows["a"]["needed"] == pytest.approx(16 * 2 ** (2 / 3), rel=1e-12)
    assert rows["a"]["status"] == "interpolated"
    assert rows["b"]["needed"] == 8 and rows["b"]["status"] == "at_first"
    assert rows["c"]["needed"] is None and rows["c"]["status"] == "never"
    per_voxel = {r["method"]: r for r in quality.slices_needed(recs, psnr=40.0, x="slices_per_voxel")}
    assert per_voxel["a"]["needed"] == pytest.approx(16 * 2 ** (2 / 3) / 32, rel=1e-12)


def test_rate_invariance_spread():
    recs = [dict(_rec("a", None, p, alpha_bias=b), rate=r, slices_requested=None)
            for r, p, b in [(2.0, 50.0, 0.001), (0.25, 30.0, -0.02), (1.0, 45.0, 0.004)]]
    (row,) = quality.rate_invariance(recs)
    assert row["rates"] == [0.25, 1.0, 2.0]
    assert row["alpha_bias"] == [-0.02, 0.004, 0.001]
    assert row["alpha_bias_spread"] == pytest.approx(0.024) and row["psnr_min"] == 30.0


def test_quality_sweep_on_the_wood_grain_scene(ctx):
    """End to end with the real GL renderer: preint beats Riemann and Riemann shows rings."""
    from slicer.engine.renderer import Renderer
    vol, tf, cam, ring = quality.wood_grain_case(n=17, size=48)
    with Renderer(ctx=ctx) as renderer:
        recs = quality.quality_sweep(vol, tf, cam, [12], renderer=renderer, ring=ring, view="tilt30",
                                     methods=["preint-3d", "riemann-3d", "preint-2d"])
        rates = quality.rate_sweep(vol, tf, cam, [0.5, 1.0], renderer=renderer, methods=["preint-3d"],
                                   reference=(np.zeros((48, 48, 4)), {"range": (0.0, 1.0), "step": 0.0,
                                              "max_change": 0.0, "converged": False, "time": 0.0}))
    by = {r["method"]: r for r in recs}
    assert set(by) == {"preint-3d", "riemann-3d", "preint-2d"}
    pre, rie = by["preint-3d"], by["riemann-3d"]
    assert pre["reference_converged"] and pre["slices"] == 12 and pre["slicing"] == "3d"
    assert pre["slab_spacing"] > 0 and pre["slices_per_voxel"] == pytest.approx(1.0 / pre["slab_spacing"])
    # The layer is thinner than a slab: Riemann misses it in stripes, pre-integration does not.
    assert pre["psnr"] > rie["psnr"] + 10.0
    assert rie["ring_amplitude"] > 0.05 > 10 * pre["ring_amplitude"]
    assert rie["ring_period_px"] == pytest.approx(
        pre["slab_spacing"] / math.tan(math.radians(30.0)) / (8.0 / 48), rel=1e-9)
    assert by["preint-2d"]["ring_amplitude"] is None and by["preint-2d"]["stack_axis"] == "z"
    # Against an empty "reference" the bias is the render's own mean opacity, at each rate.
    assert [r["rate"] for r in rates] == [0.5, 1.0]
    assert all(0.1 < r["alpha_bias"] < 1.0 for r in rates)
