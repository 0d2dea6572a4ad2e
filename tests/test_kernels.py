"""preint.kernels against the float64 reference in tests/reference.py.

Tolerances: the float32 tables must be within 1e-5 (absolute, every channel) of the
reference; the kernels themselves, run into float64 output, within 1e-7 (the reference's
own error is below 1e-9, see its docstring and the closed-form tests below).
"""
import numpy as np
import pytest

from preint import kernels
from preint.table import _exact_args
from tests.reference import reference_entries, reference_table

TABLE_TOL = 1e-5
KERNEL_TOL = 1e-7


def exact64(colors, tau, lengths, kernel=kernels.bake_exact):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.zeros((lengths.shape[0], tau.shape[0], tau.shape[0], 4))
    kernel(np.ascontiguousarray(colors, dtype=np.float64), np.ascontiguousarray(tau, dtype=np.float64),
           lengths, *_exact_args(), out)
    return out


def exact32(colors, tau, lengths):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.zeros((lengths.shape[0], tau.shape[0], tau.shape[0], 4), dtype=np.float32)
    kernels.bake_exact(colors, tau, lengths, *_exact_args(), out)
    return out


def approx64(colors, tau, lengths):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.zeros((lengths.shape[0], tau.shape[0], tau.shape[0], 4))
    kernels.bake_approx(colors, tau, lengths, out)
    return out


def _random_tf(seed, n, scale):
    rng = np.random.default_rng(seed)
    return rng.random((n, 3)), rng.random(n) * scale


def _spiky_tf(n):
    rng = np.random.default_rng(7)
    tau = np.zeros(n)
    tau[[3, 4, 11, n - 1]] = [100.0, 0.0, 40.0, 60.0]
    tau[0] = 25.0
    colors = np.zeros((n, 3))
    colors[::2] = rng.random((len(colors[::2]), 3))
    return colors, tau


# name, colors, tau, lengths: tau * d reaches 100 in "dense" and in "spiky".
CASES = {
    "random": (*_random_tf(1, 20, 4.0), [0.3, 2.0, 12.0]),
    "spiky": (*_spiky_tf(20), [0.05, 1.0]),
    "dense": (*_random_tf(2, 16, 100.0), [1.0]),
    "ramp": (np.linspace(0, 1, 18)[:, None] * [1.0, 0.5, 0.2], np.linspace(0.0, 50.0, 18), [2.0]),
}


@pytest.fixture(scope="module")
def references():
    return {name: reference_table(c, t, L) for name, (c, t, L) in CASES.items()}


# ---------------------------------------------------------------- reference sanity

def test_reference_constant_tf_matches_closed_form():
    colors = np.tile([0.2, 0.5, 0.9], (5, 1))
    for tau_value, d in ((0.0, 1.0), (0.7, 2.0), (100.0, 1.0)):
        tau = np.full(5, tau_value)
        ref = reference_table(colors, tau, [d])
        alpha = -np.expm1(-d * tau_value)
        assert np.abs(ref[0, ..., 3] - alpha).max() < 1e-12
        assert np.abs(ref[0, ..., :3] - colors[0] * alpha).max() < 1e-9


def test_reference_linear_tau_constant_colour_is_colour_times_alpha():
    colors = np.tile([0.3, 0.6, 1.0], (6, 1))
    tau = np.array([0.0, 3.0, 10.0, 1.0, 50.0, 0.0])
    ref = reference_table(colors, tau, [1.5])
    assert np.abs(ref[0, ..., 3] - (1 - np.exp(-1.5 * _mean_tau(tau)))).max() < 1e-12
    assert np.abs(ref[0, ..., :3] - ref[0, ..., 3:] * colors[0]).max() < 1e-9


def _mean_tau(tau):
    """Mean of the piecewise-linear tau along every (i, j) ramp: exact by the trapezoid rule."""
    n = tau.shape[0]
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (tau[1:] + tau[:-1]))])
    mean = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            mean[i, j] = tau[i] if i == j else (cum[j] - cum[i]) / (j - i)
    return mean


def test_reference_converged():
    colors, tau = _random_tf(3, 8, 60.0)
    coarse = reference_table(colors, tau, [1.0])
    fine = reference_table(colors, tau, [1.0], points=80001)
    assert np.abs(coarse - fine).max() < 1e-9


# ---------------------------------------------------------------- exact kernel

@pytest.mark.parametrize("name", list(CASES))
def test_exact_table_within_tolerance(name, references):
    colors, tau, lengths = CASES[name]
    ref = references[name]
    err32 = np.abs(exact32(colors, tau, lengths) - ref)
    err64 = np.abs(exact64(colors, tau, lengths) - ref)
    assert err32.max() < TABLE_TOL
    assert err64.max() < KERNEL_TOL
    # The parts the issue names, checked on their own so a failure says which.
    n = tau.shape[0]
    upper = np.triu(np.ones((n, n), bool), 1)
    for part in (upper, upper.T, np.eye(n, dtype=bool)):
        assert err64[:, part].max() < KERNEL_TOL
    for edge in (err64[:, 0], err64[:, -1], err64[:, :, 0], err64[:, :, -1]):
        assert edge.max() < KERNEL_TOL


@pytest.mark.parametrize("depth", [0.0, 1e-6, 0.019, 0.099, 0.49, 0.99, 1.99, 2.01, 7.0, 19.9, 20.1, 60.0, 500.0])
@pytest.mark.parametrize("share", [0.0, 0.3, 1.0])
def test_single_interval_every_quadrature_regime(depth, share):
    # One TF interval (m = 1) with optical depth Phi(1) = depth, split share : 1 - share
    # between its ends: walks every Gauss-Legendre rule, the panels and the cut-off.
    tau = np.array([2 * depth * share, 2 * depth * (1 - share)])
    colors = np.array([[1.0, 0.0, 0.25], [0.0, 1.0, 0.75]])
    got = exact64(colors, tau, [1.0])[0]
    for i, j in ((0, 1), (1, 0)):
        ref = reference_entries(colors, tau, 1.0, [i], [j], points=40001)[0]
        assert np.abs(got[i, j] - ref).max() < 1e-8


def test_zero_extinction_gives_zero():
    colors, _ = _random_tf(4, 12, 1.0)
    out = exact64(colors, np.zeros(12), [1.0, 5.0])
    assert np.abs(out).max() == 0.0


def test_premultiplied_colour_between_alpha_times_colour_bounds():
    colors, tau = _random_tf(9, 30, 50.0)
    out = exact64(colors, tau, [0.01, 1.0, 30.0])
    assert out.min() >= 0.0
    assert (out[..., :3] - out[..., 3:] * colors.max(axis=0)).max() <= 1e-15
    assert (out[..., :3] - out[..., 3:] * colors.min(axis=0)).min() >= -1e-15


def test_windows_equal_bruteforce_composite():
    colors, tau = _random_tf(5, 41, 20.0)
    lengths = [0.5, 3.0]
    fast = exact64(colors, tau, lengths)
    slow = exact64(colors, tau, lengths, kernel=kernels.bake_bruteforce)
    assert np.abs(fast - slow).max() < 1e-13
    naive = exact64(colors, tau, lengths, kernel=kernels.bake_entrywise)
    assert np.abs(fast - naive).max() < 1e-13


def test_parallel_driver_equals_serial_path():
    colors, tau = _random_tf(6, 37, 10.0)
    lengths = [0.1, 1.0, 4.0]
    par = exact64(colors, tau, lengths)
    ser = exact64(colors, tau, lengths, kernel=kernels.bake_exact_serial)
    assert np.array_equal(par, ser)


# ---------------------------------------------------------------- approx kernel

def test_integral_functions_match_quadrature():
    colors, tau = _random_tf(8, 9, 5.0)
    big_t, big_k = kernels.integral_functions(colors, tau)
    x = np.linspace(0, 8, 8 * 2000 + 1)
    t = np.interp(x, np.arange(9), tau)
    want_t = [np.trapezoid(t[: 2000 * p + 1], x[: 2000 * p + 1]) for p in range(9)]
    assert np.abs(big_t - want_t).max() < 1e-12
    for ch in range(3):
        c = np.interp(x, np.arange(9), colors[:, ch])
        want = [np.trapezoid((c * t)[: 2000 * p + 1], x[: 2000 * p + 1]) for p in range(9)]
        assert np.abs(big_k[:, ch] - want).max() < 1e-6


@pytest.mark.parametrize("name", ["random", "spiky", "ramp"])
def test_approx_against_reference_and_exact(name):
    colors, tau, lengths = CASES[name]
    ref = reference_table(colors, tau, lengths, method="approx")
    approx = approx64(colors, tau, lengths)
    assert np.abs(approx - ref).max() < 1e-9 * max(1.0, np.abs(ref).max())
    exact = exact64(colors, tau, lengths)
    # Same opacity (both integrate tau exactly); colour without self-attenuation is larger.
    assert np.abs(approx[..., 3] - exact[..., 3]).max() < 1e-12
    assert (approx[..., :3] - exact[..., :3]).min() > -1e-12


def test_approx_overshoots_where_exact_does_not():
    colors = np.ones((4, 3))
    tau = np.full(4, 10.0)
    approx = approx64(colors, tau, [1.0])
    exact = exact64(colors, tau, [1.0])
    assert approx[..., :3].max() == pytest.approx(10.0)  # d c tau, unclamped
    assert exact[..., :3].max() < 1.0
