"""preint.kernels against the float64 reference in benchmarks/table_reference.py.

Tolerances: the float32 tables must be within 1e-5 (absolute, every channel) of the
reference; the kernels themselves, run into float64 output, within 1e-7 (the reference's
own error is below 1e-9, see its docstring and the closed-form tests below).
"""
import numpy as np
import pytest

from preint import kernels
from preint.table import exact_kernel_args
from benchmarks.table_reference import reference_entries, reference_table

TABLE_TOL = 1e-5
KERNEL_TOL = 1e-7


def exact64(colors, tau, lengths, kernel=kernels.bake_exact):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.zeros((lengths.shape[0], tau.shape[0], tau.shape[0], 4))
    kernel(np.ascontiguousarray(colors, dtype=np.float64), np.ascontiguousarray(tau, dtype=np.float64),
           lengths, *exact_kernel_args(), out)
    return out


def exact32(colors, tau, lengths):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.zeros((lengths.shape[0], tau.shape[0], tau.shape[0], 4), dtype=np.float32)
    kernels.bake_exact(colors, tau, lengths, *exact_kernel_args(), out)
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


# ---------------------------------------------------------------- back-weighted (lit) kernel

def lit64(colors, tau, lengths, kernel=kernels.bake_exact_lit):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    shape = (lengths.shape[0], tau.shape[0], tau.shape[0], 4)
    main, back = np.zeros(shape), np.zeros(shape)
    kernel(np.ascontiguousarray(colors, dtype=np.float64), np.ascontiguousarray(tau, dtype=np.float64),
           lengths, *exact_kernel_args(), main, back)
    return main, back


def _back_reference(colors, tau, ell, forward=True, panels=2000, nodes=16):
    """(Cb rgb, Wb) of one interval by composite Gauss-Legendre in float64 (slow, clear)."""
    c0, c1, t0, t1 = colors[0], colors[1], tau[0], tau[1]
    if not forward:
        c0, c1, t0, t1 = c1, c0, t1, t0
    x, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(0.0, 1.0, panels + 1)
    u = (edges[:-1, None] + 0.5 * (x[None] + 1) * np.diff(edges)[:, None]).ravel()
    wu = (0.5 * w[None] * np.diff(edges)[:, None]).ravel()
    dens = ell * (t0 + (t1 - t0) * u) * np.exp(-ell * (t0 * u + 0.5 * (t1 - t0) * u * u)) * wu
    col = c0[None] + (c1 - c0)[None] * u[:, None]
    return np.r_[(dens[:, None] * col * u[:, None]).sum(0), (dens * u).sum()]


@pytest.mark.parametrize("depth", [0.0, 1e-6, 0.019, 0.099, 0.49, 0.99, 1.99, 2.01, 7.0, 19.9, 20.1, 60.0, 500.0])
@pytest.mark.parametrize("share", [0.0, 0.3, 1.0])
def test_back_moments_single_interval_every_quadrature_regime(depth, share):
    # As test_single_interval_every_quadrature_regime, for the back-weighted moments:
    # their J1 rides along every rule, the panels and the cut-off (tail < exp(-20)).
    tau = np.array([2 * depth * share, 2 * depth * (1 - share)])
    colors = np.array([[1.0, 0.0, 0.25], [0.0, 1.0, 0.75]])
    main, back = lit64(colors, tau, [1.0])
    for (i, j), fwd in (((0, 1), True), ((1, 0), False)):
        ref = _back_reference(colors, tau, 1.0, forward=fwd)
        assert np.abs(back[0, i, j] - ref).max() < 1e-8
    for i in range(2):       # diagonal: a constant segment of length 1
        ref = _back_reference(colors[[i, i]], tau[[i, i]], 1.0)
        assert np.abs(back[0, i, i] - ref).max() < 1e-8
        # thin segments: relative accuracy too (no cancellation)
        if 0 < tau[i] < 1e-3:
            assert abs(back[0, i, i, 3] / ref[3] - 1) < 1e-9


def test_lit_main_equals_plain_bake():
    # Same code for the main channels; fastmath lets LLVM contract them differently when
    # the moments ride along, so float64 may differ by an ulp.  The float32 tables the
    # API returns are identical.
    from preint.table import bake_arrays, bake_lit_arrays

    for colors, tau, lengths in CASES.values():
        main, _ = lit64(colors, tau, lengths)
        assert np.abs(main - exact64(colors, tau, lengths)).max() <= 2.3e-16
        main32, _ = bake_lit_arrays(colors, tau, lengths=lengths)
        assert np.array_equal(main32, bake_arrays(colors, tau, lengths=lengths, method="exact"))


def test_lit_back_within_main_and_zero_for_clear_tf():
    colors, tau = _random_tf(9, 30, 50.0)
    main, back = lit64(colors, tau, [0.01, 1.0, 30.0])
    assert back.min() >= 0.0
    assert (back - main).max() <= 1e-12
    # W_back <= alpha and, for a constant colour c, C_back = c W_back.
    _, back_c = lit64(np.tile([0.2, 0.5, 0.9], (30, 1)), tau, [0.3, 3.0])
    np.testing.assert_allclose(back_c[..., :3], back_c[..., 3:] * [0.2, 0.5, 0.9], rtol=0, atol=1e-14)
    _, back0 = lit64(colors, np.zeros(30), [1.0, 5.0])
    assert np.abs(back0).max() == 0.0


def test_lit_parallel_driver_equals_serial_path():
    colors, tau = _random_tf(6, 37, 10.0)
    lengths = [0.1, 1.0, 4.0]
    par = lit64(colors, tau, lengths)
    ser = lit64(colors, tau, lengths, kernel=kernels.bake_exact_lit_serial)
    assert np.array_equal(par[0], ser[0]) and np.array_equal(par[1], ser[1])
