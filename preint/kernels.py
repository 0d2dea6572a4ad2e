"""Numba kernels that bake pre-integration tables from a sampled transfer function.

Only arithmetic lives here: inputs are plain float64 arrays, already validated by
:mod:`preint.table`.  Everything is in *sample-index* units: the TF is given at samples
``0..n-1`` with colour ``c`` and extinction ``tau`` linear between them.  A table entry
``(k, i, j)`` is a ray segment of length ``lengths[k]`` along which the sample index runs
linearly from ``i`` to ``j``; for ``m = |j - i| > 0`` that segment crosses ``m`` TF
intervals, each over the same length ``lengths[k] / m``.

Exact method, in two steps:

1. *Elementary segments*: one TF interval, traversed forwards or backwards over length
   ``l``, with ``tau`` and ``c`` linear along it.  Integrating by parts gives
   ``C = c0 - c1 exp(-Phi(1)) + (c1 - c0) I`` with ``I = int_0^1 exp(-Phi(u)) du``, so only
   the smooth integral ``I`` needs (Gauss-Legendre) quadrature.
2. *Windows*: entry ``(i, i + m)`` is the front-to-back "over" composite of the ``m``
   consecutive segments starting at interval ``i``.  "Over" is associative but not
   invertible, so the fixed-width windows are built from per-block prefix and suffix
   composites (blocks of width ``m``): O(1) per window, O(n) per (length, m), O(n^2 L) in
   all.

The back-weighted table of shaded rendering (docs/lighting.md, :func:`bake_exact_lit`)
rides along the same two steps: each elementary segment also carries its moments
``(Cb rgb, Wb)`` (one more integral, ``J1``, from the same nodes) and "over" carries
``M = M_a + T_a (M_b + n_a C_b)``; a window's back-weighted entry is ``M / m``.  The
helpers take the back table (or ``None``) as their switch, so the plain bake compiles
without any of it.

Composites are carried as ``(R, G, B, T)`` with ``T`` the transmittance (``T = 1 - alpha``):
"over" is then ``C = C_a + T_a C_b``, ``T = T_a T_b``, and the product keeps ``T`` accurate
when ``alpha`` is close to 1.

Fastmath: ``{'contract', 'arcp', 'reassoc'}`` (FMA contraction, reciprocal multiply,
reassociation).  Measured side by side (benchmark TF, 256^2 x 64 table): 8-11 % faster
than IEEE-strict on one and on two threads (0.295 vs 0.321 s, 0.151 vs 0.170 s), with the
same max error against the reference (8.6e-11 in float64).  ``nnan``/``ninf`` stay off:
the kernels must not assume away NaN or infinity.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

FASTMATH = {'contract', 'arcp', 'reassoc'}


@njit(cache=True, fastmath=FASTMATH)
def _expm1_tiny(x):
    """``exp(x) - 1`` for ``|x| <= 0.125``: degree-8 Taylor, relative error < 2e-13."""
    return x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x * (
        1.0 / 720.0 + x * (1.0 / 5040.0 + x * (1.0 / 40320.0))))))))


@njit(cache=True, fastmath=FASTMATH)
def _expm1_small(x):
    """``exp(x) - 1`` for ``|x| <= 2`` without a libm call, accurate also near 0.

    Taylor on ``x/8`` (relative remainder 0.25^10/11! = 2.4e-14), then three squarings in
    the form ``(1 + a)^2 - 1 = a (2 + a)``: relative error below 1e-12.  About three
    times cheaper than ``math.exp`` here, and it keeps ``1 - exp(-Phi)`` exact to rounding.
    """
    y = 0.125 * x
    a = y * (1.0 + y * (0.5 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y * (1.0 / 120.0 + y * (
        1.0 / 720.0 + y * (1.0 / 5040.0 + y * (1.0 / 40320.0 + y * (1.0 / 362880.0 + y * (1.0 / 3628800.0))))))))))
    a = a * (2.0 + a)
    a = a * (2.0 + a)
    return a * (2.0 + a)


@njit(cache=True, fastmath=FASTMATH)
def _depth_root(ell, t0, t1, phi):
    """The ``u`` in [0, 1] with ``Phi(u) = phi`` (``0 <= phi <= Phi(1)``), by the stable root."""
    b = ell * t0
    return 2.0 * phi / (b + math.sqrt(b * b + 2.0 * phi * ell * (t1 - t0)))


@njit(cache=True, fastmath=FASTMATH)
def _quad_panels(ell, t0, t1, phi_end, u_end, rx, rw, rn, panel, lit):
    """``int_0^u_end exp(-Phi(u)) du`` and ``int_0^u_end u exp(-Phi(u)) du`` over panels.

    ``Phi(u) = ell (t0 u + (t1 - t0) u^2 / 2)`` and ``Phi(u_end) = phi_end``; the panels
    have equal optical depth ``<= panel`` and each uses the last (largest) Gauss-Legendre
    rule.  The second integral serves the back-weighted moments only (0 if ``lit`` is None).
    """
    a = 0.5 * (t1 - t0)
    last = rn.shape[0] - 1
    count = int(math.ceil(phi_end / panel))
    total = 0.0
    total_u = 0.0
    u_a = 0.0
    for q in range(count):
        u_b = u_end if q == count - 1 else _depth_root(ell, t0, t1, (q + 1) * phi_end / count)
        h = u_b - u_a
        for g in range(rn[last]):
            u = u_a + h * rx[last, g]
            e = h * rw[last, g] * math.exp(-ell * u * (t0 + a * u))
            total += e
            if lit is not None:
                total_u += e * u
        u_a = u_b
    return total, total_u


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _thin_integrals(ell, t0, t1, phi1, rx, rw, rn, rr, lit):
    """``(e1, J_f, J_b, J1_f, J1_b)`` of a segment of small depth ``phi1 <= min(rr[-1], 2)``.

    ``J = int_0^1 (1 - exp(-Phi)) du`` and ``J1 = int_0^1 u (1 - exp(-Phi)) du`` per
    direction (``J1`` only when ``lit`` is not None), from expm1 at the nodes: no cancellation.
    ``Phi_bwd(u) = Phi(1) - Phi(1 - u)`` and the nodes are symmetric, so the backward
    integrand at node g is ``exp(-Phi(1)) exp(+Phi(u_g))``: both from the same Phi(u_g).
    """
    tiny = phi1 <= 0.125
    am1 = _expm1_tiny(-phi1) if tiny else _expm1_small(-phi1)
    r = 0
    while phi1 > rr[r]:
        r += 1
    a = 0.5 * (t1 - t0)
    sum_down = 0.0  # sum w (exp(-Phi_g) - 1)
    sum_up = 0.0  # sum w (exp(+Phi_g) - 1)
    sum_w = 0.0
    # The same sums weighted by u (forward) and 1 - u (backward), for the moments.
    sum_down_u = 0.0
    sum_up_v = 0.0
    sum_w_v = 0.0
    # Two loops (not a branch per node): the hot path of the plain bake.
    if tiny:
        for g in range(rn[r]):
            u = rx[r, g]
            phi = ell * u * (t0 + a * u)
            down = _expm1_tiny(-phi)
            up = _expm1_tiny(phi)
            sum_down += rw[r, g] * down
            sum_up += rw[r, g] * up
            sum_w += rw[r, g]
            if lit is not None:
                sum_down_u += rw[r, g] * u * down
                sum_up_v += rw[r, g] * (1.0 - u) * up
                sum_w_v += rw[r, g] * (1.0 - u)
    else:
        for g in range(rn[r]):
            u = rx[r, g]
            phi = ell * u * (t0 + a * u)
            down = _expm1_small(-phi)
            up = _expm1_small(phi)
            sum_down += rw[r, g] * down
            sum_up += rw[r, g] * up
            sum_w += rw[r, g]
            if lit is not None:
                sum_down_u += rw[r, g] * u * down
                sum_up_v += rw[r, g] * (1.0 - u) * up
                sum_w_v += rw[r, g] * (1.0 - u)
    e1 = 1.0 + am1
    return (e1, -sum_down, -(e1 * sum_up + am1 * sum_w), -sum_down_u,
            -(e1 * sum_up_v + am1 * sum_w_v))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _thick_integrals(ell, t0, t1, phi1, rx, rw, rn, rr, cut, lit):
    """``(e1, J_f, J_b, J1_f, J1_b)`` as :func:`_thin_integrals`, by panels (any depth)."""
    last = rn.shape[0] - 1
    if phi1 <= cut:
        i_f, i1_f = _quad_panels(ell, t0, t1, phi1, 1.0, rx, rw, rn, rr[last], lit)
        i_b, i1_b = _quad_panels(ell, t1, t0, phi1, 1.0, rx, rw, rn, rr[last], lit)
    else:
        i_f, i1_f = _quad_panels(ell, t0, t1, cut, _depth_root(ell, t0, t1, cut), rx, rw, rn, rr[last], lit)
        i_b, i1_b = _quad_panels(ell, t1, t0, cut, _depth_root(ell, t1, t0, cut), rx, rw, rn, rr[last], lit)
    return math.exp(-phi1), 1.0 - i_f, 1.0 - i_b, 0.5 - i1_f, 0.5 - i1_b


@njit(cache=True, fastmath=FASTMATH)
def _segment_pair(ell, t0, t1, colors, p0, p1, rx, rw, rn, rr, cut, fwd, pf, bwd, pb, lit):
    """Both traversals of one TF interval over length ``ell``.

    The interval runs from sample ``p0`` to ``p1`` (``p1 = p0 + 1``, or ``p1 = p0`` for a
    constant segment): ``t0, t1`` are its extinctions and ``colors[p0], colors[p1]`` its
    colours.  Writes ``(R, G, B, T)`` of the forward traversal (``p0`` to ``p1``) into
    ``fwd[pf]`` and of the backward one into ``bwd[pb]``; unless ``lit`` is None also the
    back-weighted moments ``(Cb rgb, Wb)`` into columns 4..7 (see :func:`_moments`).

    Quadrature rules: row ``r`` of ``rx, rw`` holds ``rn[r]`` Gauss-Legendre nodes and
    weights on [0, 1] (symmetric about 1/2), good for an optical-depth range up to
    ``rr[r]`` (increasing).  Wider ranges are split into panels of range ``<= rr[-1]``.
    Beyond ``Phi = cut`` the integrand is below ``exp(-cut)`` and the quadrature stops.
    """
    phi1 = 0.5 * ell * (t0 + t1)
    if phi1 <= rr[rn.shape[0] - 1] and phi1 <= 2.0:
        e1, j_f, j_b, j1_f, j1_b = _thin_integrals(ell, t0, t1, phi1, rx, rw, rn, rr, lit)
    else:
        e1, j_f, j_b, j1_f, j1_b = _thick_integrals(ell, t0, t1, phi1, rx, rw, rn, rr, cut, lit)
    # C = c0 J + c1 (alpha - J) with 0 <= J <= alpha = 1 - exp(-Phi(1)) (as e^-Phi falls
    # from 1 to exp(-Phi(1))): clamping keeps C between min(c) alpha and max(c) alpha.
    alpha = 1.0 - e1
    j_f = min(max(j_f, 0.0), alpha)
    j_b = min(max(j_b, 0.0), alpha)
    for ch in range(3):
        c0 = colors[p0, ch]
        c1 = colors[p1, ch]
        fwd[pf, ch] = c0 * j_f + c1 * (alpha - j_f)
        bwd[pb, ch] = c1 * j_b + c0 * (alpha - j_b)
    fwd[pf, 3] = e1
    bwd[pb, 3] = e1
    if lit is not None:
        _moments(colors, p0, p1, alpha, j_f, j1_f, fwd, pf)
        _moments(colors, p1, p0, alpha, j_b, j1_b, bwd, pb)


@njit(cache=True, fastmath=FASTMATH)
def _moments(colors, front, back, alpha, j, j1, seq, row):
    """Back-weighted moments of one traversal into ``seq[row, 4:8]``.

    With colour ``c(u) = c_f + (c_b - c_f) u`` and ``dA = -d exp(-Phi(u))``, integrating
    by parts gives ``Cb = int c u dA = c_b alpha - c_f J - 2 (c_b - c_f) J1`` and
    ``Wb = int u dA = alpha - J``: the same J as the colour plus one more moment J1, all
    of order Phi for thin segments (no cancellation).
    """
    for ch in range(3):
        cf = colors[front, ch]
        cb = colors[back, ch]
        seq[row, 4 + ch] = cb * alpha - cf * j - 2.0 * (cb - cf) * j1
    seq[row, 7] = alpha - j


@njit(cache=True, fastmath=FASTMATH)
def _over(a, ia, na, b, ib, out, io, lit):
    """``out[io] = a[ia] over b[ib]`` for (R, G, B, T[, Mb rgb, Mw]) rows (``a`` in front).

    ``a`` holds ``na`` elementary segments; it weights the moments of ``b``:
    ``M = M_a + T_a (M_b + na C_b)`` (and ``Mw`` likewise with alpha).  May alias.
    Rows are passed as (array, index) pairs: slicing rows in the hot loops cost Numba
    about half the kernel's time.
    """
    ta = a[ia, 3]
    if lit is not None:
        for ch in range(3):
            out[io, 4 + ch] = a[ia, 4 + ch] + ta * (b[ib, 4 + ch] + na * b[ib, ch])
        out[io, 7] = a[ia, 7] + ta * (b[ib, 7] + na * (1.0 - b[ib, 3]))
    for ch in range(3):
        out[io, ch] = a[ia, ch] + ta * b[ib, ch]
    out[io, 3] = ta * b[ib, 3]


@njit(cache=True, fastmath=FASTMATH)
def _store(src, p, m, out_k, back_k, i, j):
    """Entry ``(i, j)`` from the composite ``src[p]`` of ``m`` segments (alpha = 1 - T)."""
    for ch in range(3):
        out_k[i, j, ch] = src[p, ch]
    out_k[i, j, 3] = 1.0 - src[p, 3]
    if back_k is not None:
        for ch in range(3):
            back_k[i, j, ch] = src[p, 4 + ch] / m
        back_k[i, j, 3] = src[p, 7] / m


@njit(cache=True, fastmath=FASTMATH)
def _windows(seq, m, pre, suf, out_k, back_k, backward):
    """Composite every ``m`` consecutive rows of ``seq`` (N, W) and store them as entries.

    Window ``p`` (rows p..p+m-1) is entry ``(p, p + m)`` of ``out_k`` (n, n, 4) (and, unless it
    is None, of ``back_k``, from columns 4..7), or with ``backward`` entry
    ``(n-1-p, n-1-p-m)``.  ``pre`` and ``suf`` (N, W) are scratch: per block of m rows,
    prefix and suffix composites; window = suffix over the next block's prefix.
    """
    # The whole range of windows: the live re-bake's ranged version with lo = 0, hi = N - m.
    _window_range(seq, m, 0, seq.shape[0] - m, pre, suf, out_k, back_k, backward)


@njit(cache=True, fastmath=FASTMATH)
def _segments(colors, tau, ell, rx, rw, rn, rr, cut, fwd, bwd_rev, lit):
    """Elementary segments of all n-1 intervals over length ``ell``.

    ``fwd[p]`` is interval p traversed forwards; ``bwd_rev[q]`` is interval ``n-2-q``
    traversed backwards, so a backward ray (decreasing index) is a forward walk in ``q``.
    """
    n1 = tau.shape[0] - 1
    for p in range(n1):
        _segment_pair(ell, tau[p], tau[p + 1], colors, p, p + 1, rx, rw, rn, rr, cut, fwd, p, bwd_rev,
                      n1 - 1 - p, lit)


@njit(cache=True, fastmath=FASTMATH)
def _diagonal(colors, tau, d, out_k):
    """Entries ``(i, i)``: constant TF over length d."""
    for i in range(tau.shape[0]):
        alpha = -math.expm1(-d * tau[i])
        for ch in range(3):
            out_k[i, i, ch] = colors[i, ch] * alpha
        out_k[i, i, 3] = alpha


@njit(cache=True, fastmath=FASTMATH)
def _diagonal_back(colors, tau, d, rx, rw, rn, rr, cut, back_k):
    """Back-weighted entries ``(i, i)``: one constant segment of length d."""
    row = np.empty((1, 8))
    for i in range(tau.shape[0]):
        _segment_pair(d, tau[i], tau[i], colors, i, i, rx, rw, rn, rr, cut, row, 0, row, 0, back_k)
        for ch in range(4):
            back_k[i, i, ch] = row[0, 4 + ch]


@njit(cache=True, fastmath=FASTMATH)
def _exact_km(colors, tau, d, m, rx, rw, rn, rr, cut, out_k, back_k):
    """All entries with ``|j - i| = m`` of one length (serial; O(n)).

    Unless ``back_k`` is None the back-weighted entries go to ``back_k`` too; ``out_k``
    gets the same values either way (the moments ride along in columns 4..7).  Numba
    compiles the None and the array case separately and prunes the ``is None`` branches,
    so the plain table pays nothing for the moments.
    """
    n = tau.shape[0]
    if m == 0:
        _diagonal(colors, tau, d, out_k)
        if back_k is not None:
            _diagonal_back(colors, tau, d, rx, rw, rn, rr, cut, back_k)
        return
    if back_k is None:
        width = 4
    else:
        width = 8
    fwd = np.empty((n - 1, width))
    bwd = np.empty((n - 1, width))
    pre = np.empty((n - 1, width))
    suf = np.empty((n - 1, width))
    _segments(colors, tau, d / m, rx, rw, rn, rr, cut, fwd, bwd, back_k)
    _windows(fwd, m, pre, suf, out_k, back_k, False)
    _windows(bwd, m, pre, suf, out_k, back_k, True)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def bake_exact(colors, tau, lengths, rx, rw, rn, rr, cut, out):
    """Exact table into ``out`` (L, n, n, 4) float32; parallel over (length, |j - i|) pairs.

    Each iteration writes only the entries of its own length and diagonal offset.
    """
    n = tau.shape[0]
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        _exact_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k], None)


@njit(cache=True, fastmath=FASTMATH)
def bake_exact_serial(colors, tau, lengths, rx, rw, rn, rr, cut, out):
    """Serial twin of :func:`bake_exact` (for testing the parallel driver)."""
    n = tau.shape[0]
    for idx in range(lengths.shape[0] * n):
        k = idx // n
        _exact_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k], None)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def bake_exact_lit(colors, tau, lengths, rx, rw, rn, rr, cut, out, back):
    """Exact main table into ``out`` and back-weighted table into ``back`` (L, n, n, 4).

    One pass: the same segments and windows as :func:`bake_exact`, carrying the moments
    of docs/lighting.md.  Parallel over (length, |j - i|) pairs, disjoint entries.
    """
    n = tau.shape[0]
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        _exact_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k], back[k])


@njit(cache=True, fastmath=FASTMATH)
def bake_exact_lit_serial(colors, tau, lengths, rx, rw, rn, rr, cut, out, back):
    """Serial twin of :func:`bake_exact_lit` (for testing the parallel driver)."""
    n = tau.shape[0]
    for idx in range(lengths.shape[0] * n):
        k = idx // n
        _exact_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k], back[k])


@njit(cache=True, fastmath=FASTMATH)
def _bruteforce_km(colors, tau, d, m, rx, rw, rn, rr, cut, out_k):
    """Like :func:`_exact_km` but composites each entry's m segments directly: O(n m)."""
    n = tau.shape[0]
    if m == 0:
        _diagonal(colors, tau, d, out_k)
        return
    fwd = np.empty((n - 1, 4))
    bwd = np.empty((n - 1, 4))
    acc = np.empty((1, 4))
    _segments(colors, tau, d / m, rx, rw, rn, rr, cut, fwd, bwd, None)
    for q in range(n - m):
        for seq, i, j in ((fwd, q, q + m), (bwd, n - 1 - q, n - 1 - q - m)):
            acc[0, :] = seq[q]
            for r in range(q + 1, q + m):
                _over(acc, 0, 1, seq, r, acc, 0, None)
            for ch in range(3):
                out_k[i, j, ch] = acc[0, ch]
            out_k[i, j, 3] = 1.0 - acc[0, 3]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def bake_bruteforce(colors, tau, lengths, rx, rw, rn, rr, cut, out):
    """O(n^3 L) twin of :func:`bake_exact`: same segments, no windows (benchmark baseline)."""
    n = tau.shape[0]
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        _bruteforce_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k])


@njit(cache=True, fastmath=FASTMATH)
def _entrywise_km(colors, tau, d, m, rx, rw, rn, rr, cut, out_k):
    """Like :func:`_exact_km` but every entry pair computes its own m segments: O(n m)."""
    n = tau.shape[0]
    if m == 0:
        _diagonal(colors, tau, d, out_k)
        return
    ell = d / m
    seg_f = np.empty((1, 4))
    seg_b = np.empty((1, 4))
    acc_f = np.empty((1, 4))
    acc_b = np.empty((1, 4))
    for q in range(n - m):
        # Entry (q, q+m) walks intervals q..q+m-1 forwards; entry (q+m, q) walks them
        # backwards, so its later-computed (higher) intervals lie in front.
        for r in range(m):
            p = q + r
            _segment_pair(ell, tau[p], tau[p + 1], colors, p, p + 1, rx, rw, rn, rr, cut, seg_f, 0, seg_b, 0,
                          None)
            if r == 0:
                acc_f[0, :] = seg_f[0, :]
                acc_b[0, :] = seg_b[0, :]
            else:
                _over(acc_f, 0, 1, seg_f, 0, acc_f, 0, None)
                _over(seg_b, 0, 1, acc_b, 0, acc_b, 0, None)
        for ch in range(3):
            out_k[q, q + m, ch] = acc_f[0, ch]
            out_k[q + m, q, ch] = acc_b[0, ch]
        out_k[q, q + m, 3] = 1.0 - acc_f[0, 3]
        out_k[q + m, q, 3] = 1.0 - acc_b[0, 3]


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def bake_entrywise(colors, tau, lengths, rx, rw, rn, rr, cut, out):
    """Naive O(n^3 L) twin of :func:`bake_exact`: each entry integrates its own segments."""
    n = tau.shape[0]
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        _entrywise_km(colors, tau, lengths[k], idx % n, rx, rw, rn, rr, cut, out[k])


@njit(cache=True, fastmath=FASTMATH)
def integral_functions(colors, tau):
    """Cumulative ``T(x) = int_0^x tau`` (n,) and ``K(x) = int_0^x c tau`` (n, 3), index units.

    Exact for the piecewise-linear sampled TF (``c tau`` is quadratic on each interval).
    """
    n = tau.shape[0]
    big_t = np.zeros(n)
    big_k = np.zeros((n, 3))
    for p in range(n - 1):
        t0 = tau[p]
        dt = tau[p + 1] - t0
        big_t[p + 1] = big_t[p] + t0 + 0.5 * dt
        for ch in range(3):
            c0 = colors[p, ch]
            dc = colors[p + 1, ch] - c0
            big_k[p + 1, ch] = big_k[p, ch] + c0 * t0 + 0.5 * (c0 * dt + t0 * dc) + dc * dt / 3.0
    return big_t, big_k


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def bake_approx(colors, tau, lengths, out):
    """Engel et al. (2001) integral-function table into ``out`` (L, n, n, 4) float32.

    No self-attenuation inside a segment, so colour can exceed alpha (and 1); not clamped.
    Parallel over (length, front sample) rows.
    """
    n = tau.shape[0]
    big_t, big_k = integral_functions(colors, tau)
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        i = idx % n
        d = lengths[k]
        for j in range(n):
            if j == i:
                alpha = -math.expm1(-d * tau[i])
                for ch in range(3):
                    out[k, i, j, ch] = d * colors[i, ch] * tau[i]
            else:
                scale = d / (j - i)
                alpha = -math.expm1(-scale * (big_t[j] - big_t[i]))
                for ch in range(3):
                    out[k, i, j, ch] = scale * (big_k[j, ch] - big_k[i, ch])
            out[k, i, j, 3] = alpha


# --------------------------------------------------------------------------- live re-bakes

@njit(cache=True, fastmath=FASTMATH)
def _window_range(seq, m, lo, hi, pre, suf, out_k, back_k, backward):
    """Windows ``lo..hi`` of :func:`_windows` only, from the same blocks (same arithmetic).

    Window ``p`` reads block ``p // m``'s suffix and the next block's prefix, so only
    the blocks from ``lo // m`` to the one holding ``hi + m - 1`` are composited.
    """
    count = seq.shape[0]
    width = seq.shape[1]
    if hi < lo:
        return
    first = (lo // m) * m
    last = min(((hi + m - 1) // m) * m, count - 1)
    for start in range(first, last + 1, m):
        end = min(start + m, count) - 1
        for ch in range(width):
            pre[start, ch] = seq[start, ch]
            suf[end, ch] = seq[end, ch]
        for q in range(start + 1, end + 1):
            _over(pre, q - 1, q - start, seq, q, pre, q, back_k)
        for p in range(end - 1, start - 1, -1):
            _over(seq, p, 1, suf, p + 1, suf, p, back_k)
    tmp = np.empty((1, width))
    for p in range(lo, hi + 1):
        if backward:
            i = count - p
            j = i - m
        else:
            i = p
            j = p + m
        if p % m == 0:
            _store(suf, p, m, out_k, back_k, i, j)
        elif back_k is None:
            q = p + m - 1
            ta = suf[p, 3]
            for ch in range(3):
                out_k[i, j, ch] = suf[p, ch] + ta * pre[q, ch]
            out_k[i, j, 3] = 1.0 - ta * pre[q, 3]
        else:
            block_end = (p // m) * m + m - 1
            _over(suf, p, block_end - p + 1, pre, p + m - 1, tmp, 0, back_k)
            _store(tmp, 0, m, out_k, back_k, i, j)


@njit(cache=True, fastmath=FASTMATH)
def _patch_parts(seq, m, qa, qb, lo, hi, scratch, back_k):
    """Suffixes of the rows before ``qa``, prefixes after ``qb``, both of ``qa..qb`` (scratch 0..3)."""
    width = seq.shape[1]
    left, mid_pre, mid_suf, right = scratch[0], scratch[1], scratch[2], scratch[3]
    for ch in range(width):
        mid_pre[qa, ch] = seq[qa, ch]
        mid_suf[qb, ch] = seq[qb, ch]
    for q in range(qa + 1, qb + 1):
        _over(mid_pre, q - 1, q - qa, seq, q, mid_pre, q, back_k)
    for p in range(qb - 1, qa - 1, -1):
        _over(seq, p, 1, mid_suf, p + 1, mid_suf, p, back_k)
    if qa - 1 >= lo:
        for ch in range(width):
            left[qa - 1, ch] = seq[qa - 1, ch]
        for p in range(qa - 2, lo - 1, -1):
            _over(seq, p, 1, left, p + 1, left, p, back_k)
    end = hi + m - 1
    if end > qb:
        for ch in range(width):
            right[qb + 1, ch] = seq[qb + 1, ch]
        for q in range(qb + 2, end + 1):
            _over(right, q - 1, q - qb - 1, seq, q, right, q, back_k)


@njit(cache=True, fastmath=FASTMATH)
def _window_patch(seq, m, qa, qb, scratch, out_k, back_k, backward):
    """Every window of ``m`` rows of ``seq`` that holds one of the changed rows ``qa..qb``.

    Windows as long as the change or shorter: :func:`_window_range` (the full bake's
    blocks).  Longer ones are (rows before ``qa``) over (the changed rows) over (rows
    after ``qb``), from parts built once (:func:`_patch_parts`), so a window costs two
    "over"s: the same composite associated differently, equal to rounding.
    """
    count = seq.shape[0]
    lo = max(qa - m + 1, 0)
    hi = min(qb, count - m)
    if hi < lo:
        return
    if m <= qb - qa + 1:
        _window_range(seq, m, lo, hi, scratch[0], scratch[1], out_k, back_k, backward)
        return
    _patch_parts(seq, m, qa, qb, lo, hi, scratch, back_k)
    left, mid_pre, mid_suf, right = scratch[0], scratch[1], scratch[2], scratch[3]
    tmp = np.empty((1, seq.shape[1]))
    for p in range(lo, hi + 1):
        q = p + m - 1
        if p >= qa:                 # starts in the change, ends after it (m > its width)
            _over(mid_suf, p, qb - p + 1, right, q, tmp, 0, back_k)
        elif q <= qb:               # starts before the change, ends in it
            _over(left, p, qa - p, mid_pre, q, tmp, 0, back_k)
        else:
            _over(left, p, qa - p, mid_pre, qb, tmp, 0, back_k)
            _over(tmp, 0, qb - p + 1, right, q, tmp, 0, back_k)
        if backward:
            _store(tmp, 0, m, out_k, back_k, count - p, count - p - m)
        else:
            _store(tmp, 0, m, out_k, back_k, p, p + m)


@njit(cache=True, fastmath=FASTMATH)
def _rebake_diagonal(colors, tau, d, lo, hi, rx, rw, rn, rr, cut, out_k, back_k):
    """Entries ``(i, i)`` for ``i`` in ``lo..hi`` as :func:`_diagonal` (and :func:`_diagonal_back`)."""
    row = np.empty((1, 8))
    for i in range(lo, hi + 1):
        alpha = -math.expm1(-d * tau[i])
        for ch in range(3):
            out_k[i, i, ch] = colors[i, ch] * alpha
        out_k[i, i, 3] = alpha
        if back_k is not None:
            _segment_pair(d, tau[i], tau[i], colors, i, i, rx, rw, rn, rr, cut, row, 0, row, 0, back_k)
            for ch in range(4):
                back_k[i, i, ch] = row[0, 4 + ch]


@njit(cache=True, fastmath=FASTMATH)
def _rebake_km(colors, tau, lengths, k, m, rx, rw, rn, rr, cut, pa, pb, lo, hi, seg_f, seg_b, u, out_k,
               back_k):
    """The changed entries with ``|j - i| = m`` of length ``k`` (segments already updated)."""
    n1 = tau.shape[0] - 1
    if m == 0:
        _rebake_diagonal(colors, tau, lengths[k], lo, hi, rx, rw, rn, rr, cut, out_k, back_k)
        return
    scratch = np.empty((4, n1, seg_f.shape[2]))
    _window_patch(seg_f[u], m, pa, pb, scratch, out_k, back_k, False)
    _window_patch(seg_b[u], m, n1 - 1 - pb, n1 - 1 - pa, scratch, out_k, back_k, True)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _rebake_segments(colors, tau, ells, rx, rw, rn, rr, cut, pa, pb, seg_f, seg_b, lit):
    """Elementary segments of intervals ``pa..pb`` at every distinct length (parallel over lengths)."""
    n1 = tau.shape[0] - 1
    for u in prange(ells.shape[0]):
        fwd = seg_f[u]
        bwd = seg_b[u]
        for p in range(pa, pb + 1):
            _segment_pair(ells[u], tau[p], tau[p + 1], colors, p, p + 1, rx, rw, rn, rr, cut, fwd, p, bwd,
                          n1 - 1 - p, lit)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def rebake_exact(colors, tau, lengths, ells, seg_index, rx, rw, rn, rr, cut, lo, hi, seg_f, seg_b, out):
    """Update ``out`` (L, n, n, 4) after the TF changed at samples ``lo..hi`` only.

    ``seg_f``/``seg_b`` (U, n-1, 4) float64 keep the elementary segments of the last
    bake at the U distinct segment lengths ``ells``; ``seg_index[k, m]`` is the row of
    length ``lengths[k] / m`` (pairs with equal ratios share one, computed once).  The
    segments of the changed intervals are recomputed, then the windows that contain one
    of them (:func:`_window_patch`).  ``lo = 0, hi = n - 1`` bakes everything (the first
    bake).  Parallel over lengths, then over (length, |j - i|) pairs; each iteration
    writes only its own rows and entries.
    """
    n = tau.shape[0]
    pa, pb = max(lo - 1, 0), min(hi, n - 2)
    _rebake_segments(colors, tau, ells, rx, rw, rn, rr, cut, pa, pb, seg_f, seg_b, None)
    for idx in prange(lengths.shape[0] * n):
        k, m = idx // n, idx % n
        _rebake_km(colors, tau, lengths, k, m, rx, rw, rn, rr, cut, pa, pb, lo, hi, seg_f, seg_b,
                   seg_index[k, m], out[k], None)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def rebake_exact_lit(colors, tau, lengths, ells, seg_index, rx, rw, rn, rr, cut, lo, hi, seg_f, seg_b, out,
                     back):
    """:func:`rebake_exact` with the back-weighted table ``back`` too (segments (U, n-1, 8))."""
    n = tau.shape[0]
    pa, pb = max(lo - 1, 0), min(hi, n - 2)
    _rebake_segments(colors, tau, ells, rx, rw, rn, rr, cut, pa, pb, seg_f, seg_b, back)
    for idx in prange(lengths.shape[0] * n):
        k, m = idx // n, idx % n
        _rebake_km(colors, tau, lengths, k, m, rx, rw, rn, rr, cut, pa, pb, lo, hi, seg_f, seg_b,
                   seg_index[k, m], out[k], back[k])
