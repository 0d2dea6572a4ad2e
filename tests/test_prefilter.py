"""The interpolating cubic B-spline prefilter (slicer.numeric.prefilter) against a float64 dense solve.

Reference: the banded system ``(c[k-1] + 4 c[k] + c[k+1]) / 6 = f[k]`` with the mirror
boundary (``c[-1] = c[1]``, ``c[n] = c[n-2]``) written as a matrix and solved by numpy.
"""
import numpy as np
import pytest

from preint.errors import InputError
from slicer.reference import kernels as k
from slicer.numeric.prefilter import HALO, POLE, bspline_weights, pad_mirror, prefilter, prefilter_block


def _dense(n):
    """The (n, n) B-spline sampling matrix with the mirror boundary."""
    a = np.zeros((n, n))
    for i in range(n):
        a[i, i] = 4 / 6
        a[i, max(i - 1, 0) if i > 0 else 1] += 1 / 6
        a[i, min(i + 1, n - 1) if i < n - 1 else n - 2] += 1 / 6
    return a


@pytest.mark.parametrize("n", [2, 3, 4, 7, 33])
def test_line_matches_dense_solve(n):
    f = np.random.default_rng(n).normal(size=n)
    c = prefilter(f[None, None, :], dtype=np.float64)[0, 0]
    assert np.max(np.abs(c - np.linalg.solve(_dense(n), f))) < 1e-10
    assert np.max(np.abs(_dense(n) @ c - f)) < 1e-12      # the interpolation condition itself


def test_volume_is_the_tensor_product_of_line_solves():
    rng = np.random.default_rng(5)
    f = rng.normal(size=(5, 6, 7))
    inv = [np.linalg.inv(_dense(n)) for n in f.shape]
    expect = np.einsum("ai,bj,ck,ijk->abc", inv[0], inv[1], inv[2], f)
    assert np.max(np.abs(prefilter(f, dtype=np.float64) - expect)) < 1e-10
    # float32 storage, float64 arithmetic per line: a few float32 roundings per axis.
    assert np.max(np.abs(prefilter(f) - expect)) < 1e-5 * np.abs(expect).max()


def test_the_spline_interpolates_at_the_nodes():
    """Cubic B-spline of the float32 coefficients at the nodes (the CPU reference kernel) == data."""
    rng = np.random.default_rng(2)
    f = rng.uniform(0, 1000, size=(6, 7, 8)).astype(np.float32)
    coef = pad_mirror(prefilter(f)).astype(np.float64)
    got = np.array([[[k.cubic_bspline(coef, x, y, z) for x in range(8)] for y in range(7)]
                    for z in range(6)])
    assert np.max(np.abs(got - f)) < 1e-5 * 1000
    # Between nodes it is not the data's linear interpolation (a test that can fail).
    mid = k.cubic_bspline(coef, 3.5, 3.0, 3.0)
    assert abs(mid - 0.5 * (f[3, 3, 3] + f[3, 3, 4])) > 1.0


def test_weights_sum_to_one_and_match_the_kernel():
    a = np.linspace(0, 1, 11)
    w = bspline_weights(a)
    assert np.allclose(sum(w), 1.0, atol=1e-15)
    for j, x in enumerate(a):
        assert [k.bspline_weight(x, q) for q in range(4)] == pytest.approx([v[j] for v in w], abs=1e-15)


@pytest.mark.parametrize("halo, bound", [(HALO, 1e-6), (8, 1e-4)])
def test_block_with_halo_matches_the_whole_volume(halo, bound):
    """Error of a block prefiltered with ``halo`` nodes, relative to max |data|.

    Measured (random normal data, 20x30x40): halo 6: 7.2e-4, 8: 5.4e-5, 10: 3.1e-6,
    11: 9.0e-7, 12: 2.2e-7 (|z|^k = 0.268^k: 3.7e-4, 2.7e-5, 1.9e-6, 5.1e-7, 1.4e-7).
    """
    d = np.random.default_rng(0).normal(size=(20, 30, 40))
    whole = prefilter(d, dtype=np.float64)
    block = prefilter_block(d, (10, 5, 3), (25, 20, 12), halo=halo, dtype=np.float64)
    err = np.max(np.abs(block - whole[3:13, 5:21, 10:26])) / np.abs(d).max()
    assert err < bound
    assert err > 0.1 * abs(POLE) ** halo        # the truncation is there, at the predicted size
    # A block at the volume's faces is exact there (the mirror is the true boundary) and
    # its pad nodes are the mirrored coefficients.
    full = prefilter_block(d, (-1, -1, -1), (40, 30, 20), halo=halo, dtype=np.float64)
    assert np.max(np.abs(full - pad_mirror(whole))) < 1e-12


def test_bad_input():
    with pytest.raises(InputError, match="dtype"):
        prefilter(np.zeros((2, 2, 2)), dtype=np.int16)
    with pytest.raises(InputError, match="NaN"):
        prefilter(np.full((2, 2, 2), np.nan))
    with pytest.raises(InputError, match="lo <= hi"):
        prefilter_block(np.zeros((4, 4, 4)), (3, 0, 0), (1, 3, 3))
