"""The quality target (slicer.planning.quality) against hand-computed errors."""
import math

import numpy as np
import pytest

from benchmarks import metrics
from preint.errors import InputError
from slicer.planning.quality import (DEFAULT_TARGET, QualityTarget, frame_error, meets,
                                     psnr_from_mse)


def _covered(h, w, alpha=0.5):
    ref = np.zeros((h, w, 4))
    ref[...] = (0.2, 0.3, 0.1, alpha)
    return ref


def test_constant_error_of_one_step_gives_20_log10_255():
    ref = _covered(20, 36)
    img = ref + 1.0 / 255.0                      # every channel of every pixel one 8-bit step off
    err = frame_error(img, ref)
    assert err.psnr_db == pytest.approx(20.0 * math.log10(255.0), abs=1e-9)
    assert err.rms == pytest.approx(1.0 / 255.0, rel=1e-12)
    assert err.worst_tile_rms == pytest.approx(1.0 / 255.0, rel=1e-12)
    assert err.covered == 20 * 36 and err.worst_tile == (0, 0)   # all tiles tie: the first
    assert meets(err, DEFAULT_TARGET) is False                    # 48.13 dB < 50 dB
    assert meets(err, QualityTarget(48.0, 2.0 / 255.0)) is True


def test_one_bad_tile_is_found_with_its_position():
    ref = _covered(64, 80)
    img = ref.copy()
    img[32:48, 48:64, 0] += 0.04                 # one channel of the tile at row 32, col 48
    err = frame_error(img, ref)
    assert err.worst_tile == (32, 48)
    # In that tile: one channel of four off by 0.04 -> RMS 0.04 / 2; over the image 1 of 20 tiles.
    assert err.worst_tile_rms == pytest.approx(0.02, rel=1e-12)
    assert err.rms == pytest.approx(0.02 / math.sqrt(20), rel=1e-12)
    assert err.psnr_db == pytest.approx(10 * math.log10(1 / (0.02 ** 2 / 20)), abs=1e-9)
    assert not meets(err, QualityTarget(30.0, 2.0 / 255.0))      # the PSNR passes, the tile fails
    assert err.psnr_db > 30.0


def test_partial_edge_tiles_count_with_their_own_pixels():
    ref = _covered(20, 21)                       # tiles of 16: the last row 4 high, the last column 5 wide
    img = ref.copy()
    img[19, 20, 3] += 0.1                        # the bottom-right pixel, in a 4 x 5 tile
    err = frame_error(img, ref)
    assert err.worst_tile == (16, 16)
    assert err.worst_tile_rms == pytest.approx(math.sqrt(0.01 / (4 * 20)), rel=1e-12)
    small = frame_error(img, ref, tile=4)        # another tile size, and its own position
    assert small.worst_tile == (16, 20) and small.tile == 4
    assert small.worst_tile_rms == pytest.approx(math.sqrt(0.01 / (4 * 4)), rel=1e-12)


def test_uncovered_pixels_are_ignored():
    ref = _covered(32, 32)
    ref[:, :16, 3] = 1.0 / 255.0                 # the left half at the threshold: not covered
    img = ref.copy()
    img[:, :16] += 0.5                           # large errors where the reference is empty
    img[:, 16:, 1] += 0.01
    err = frame_error(img, ref)
    assert err.covered == 32 * 16
    assert err.worst_tile in ((0, 16), (16, 16)) and err.worst_tile[1] == 16
    assert err.rms == pytest.approx(0.005, rel=1e-12)
    assert err.psnr_db == pytest.approx(20 * math.log10(1 / 0.005), abs=1e-9)
    # With a lower threshold the left half counts, and it dominates.
    assert frame_error(img, ref, coverage_alpha=0.0).worst_tile[1] == 0


def test_a_tile_scores_only_its_covered_pixels():
    ref = _covered(16, 16)
    ref[:, 8:, 3] = 0.0                          # half of the one tile is empty
    img = ref.copy()
    img[:, :8, 2] += 0.02
    err = frame_error(img, ref)
    assert err.covered == 128
    assert err.worst_tile_rms == pytest.approx(0.01, rel=1e-12)   # not diluted by the empty half


def test_empty_coverage_is_a_clear_result():
    ref = np.zeros((8, 8, 4))
    img = np.full((8, 8, 4), 0.3)
    err = frame_error(img, ref)
    assert err.empty and err.covered == 0 and err.worst_tile is None
    assert err.psnr_db == math.inf and err.rms == 0.0 and err.worst_tile_rms == 0.0
    assert meets(err, DEFAULT_TARGET)
    exact = frame_error(_covered(8, 8), _covered(8, 8))
    assert exact.psnr_db == math.inf and exact.worst_tile_rms == 0.0 and not exact.empty


def test_default_target_and_the_scaling_rule():
    assert DEFAULT_TARGET.psnr_db == 50.0 and DEFAULT_TARGET.worst_tile_rms == 2.0 / 255.0
    assert DEFAULT_TARGET.tile == 16 and DEFAULT_TARGET.coverage_alpha == 1.0 / 255.0
    assert QualityTarget.at(50.0) == DEFAULT_TARGET
    # The tile bound scales with the image RMS the PSNR allows: 10 dB is a factor sqrt(10).
    assert QualityTarget.at(40.0).worst_tile_rms == pytest.approx(2.0 / 255.0 * math.sqrt(10), rel=1e-12)
    assert QualityTarget.at(60.0).worst_tile_rms == pytest.approx(2.0 / 255.0 / math.sqrt(10), rel=1e-12)
    for db in (30.0, 45.0, 50.0, 64.0):
        t = QualityTarget.at(db)
        # The ratio of the tile bound to the image RMS at the bound is the default's (2.48).
        assert t.worst_tile_rms / 10 ** (-db / 20) == pytest.approx(2.0 / 255.0 / 10 ** -2.5, rel=1e-12)
    assert QualityTarget.at(1.0).worst_tile_rms == 1.0           # capped at the largest RMS
    assert QualityTarget.at(45.0, tile=8).tile == 8


@pytest.mark.parametrize("kwargs, name", [
    (dict(psnr_db=0.0, worst_tile_rms=0.01), "psnr_db"),
    (dict(psnr_db=math.inf, worst_tile_rms=0.01), "psnr_db"),
    (dict(psnr_db="high", worst_tile_rms=0.01), "psnr_db"),
    (dict(psnr_db=50.0, worst_tile_rms=0.0), "worst_tile_rms"),
    (dict(psnr_db=50.0, worst_tile_rms=1.5), "worst_tile_rms"),
    (dict(psnr_db=50.0, worst_tile_rms=math.nan), "worst_tile_rms"),
    (dict(psnr_db=50.0, worst_tile_rms=0.01, tile=0), "tile"),
    (dict(psnr_db=50.0, worst_tile_rms=0.01, tile=2.5), "tile"),
    (dict(psnr_db=50.0, worst_tile_rms=0.01, tile=True), "tile"),
    (dict(psnr_db=50.0, worst_tile_rms=0.01, coverage_alpha=1.0), "coverage_alpha"),
    (dict(psnr_db=50.0, worst_tile_rms=0.01, coverage_alpha=-0.1), "coverage_alpha"),
])
def test_validation_names_the_parameter(kwargs, name):
    with pytest.raises(InputError, match=f"^{name}="):
        QualityTarget(**kwargs)


def test_bad_images_and_mismatched_targets_are_input_errors():
    with pytest.raises(InputError, match="same shape"):
        frame_error(np.zeros((4, 4, 4)), np.zeros((4, 5, 4)))
    with pytest.raises(InputError, match="RGBA"):
        frame_error(np.zeros((4, 4, 3)), np.zeros((4, 4, 3)))
    with pytest.raises(InputError, match="NaN"):
        frame_error(np.full((4, 4, 4), np.nan), np.zeros((4, 4, 4)))
    with pytest.raises(InputError, match="^tile="):
        frame_error(np.zeros((4, 4, 4)), np.zeros((4, 4, 4)), tile=-1)
    with pytest.raises(InputError, match="tile=8"):
        meets(frame_error(_covered(4, 4), _covered(4, 4), tile=8), DEFAULT_TARGET)


def test_one_psnr_formula_for_benchmarks_and_the_target():
    assert psnr_from_mse(1e-4) == pytest.approx(40.0, abs=1e-12)
    assert psnr_from_mse(1e-4, peak=10.0) == pytest.approx(60.0, abs=1e-12)
    assert psnr_from_mse(0.0) == math.inf
    # Where everything is covered the two PSNRs are the same number.
    rng = np.random.default_rng(3)
    ref = _covered(24, 40)
    img = ref + rng.normal(0.0, 0.01, ref.shape)
    assert frame_error(img, ref).psnr_db == pytest.approx(metrics.psnr(img, ref), abs=1e-9)
