"""Baseline of benchmarks/bench_lit_bake.py: the back-weighted bake before issue 8.

A verbatim copy of ``preint/lighting.py`` as it was (its own segment, "over" and window
kernels, 8-node Gauss-Legendre panels), so the one-pass bake can be timed against the
two separate bakes a lit frame used to pay for.  Benchmark-only; not product code.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from preint.errors import InputError

__all__ = ["bake_back_weighted"]

PANEL_DEPTH = 1.0
CUT = 40.0
GAUSS_NODES = 8


@njit(cache=True)
def _root(ell, t0, t1, phi):
    """``u`` with ``ell (t0 u + (t1 − t0) u²/2) = phi`` (the stable root of the quadratic)."""
    b = ell * t0
    return 2.0 * phi / (b + math.sqrt(max(b * b + 2.0 * phi * ell * (t1 - t0), 0.0)))


@njit(cache=True)
def _elementary(ell, t0, t1, c0, c1, gx, gw, panel, cut, seq, row):
    """One segment with τ and colour linear (``c0``/``c1`` (3,) arrays) over length ``ell``.

    Writes ``seq[row] = (C rgb, T, Cb rgb, Wb)``: colour, transmittance and the
    ω-weighted colour and opacity.
    """
    phi1 = 0.5 * ell * (t0 + t1)
    for ch in range(8):
        seq[row, ch] = 0.0
    seq[row, 3] = math.exp(-phi1)
    if phi1 == 0.0:
        return
    depth = min(phi1, cut)
    count = max(1, int(math.ceil(depth / panel)))
    u_a = 0.0
    dt = t1 - t0
    for p in range(count):
        if p == count - 1 and depth == phi1:
            u_b = 1.0
        else:
            u_b = min(_root(ell, t0, t1, (p + 1) * depth / count), 1.0)
        h = u_b - u_a
        for g in range(gx.shape[0]):
            u = u_a + h * gx[g]
            w = h * gw[g] * ell * (t0 + dt * u) * math.exp(-ell * u * (t0 + 0.5 * dt * u))
            for ch in range(3):
                c = c0[ch] + (c1[ch] - c0[ch]) * u
                seq[row, ch] += w * c
                seq[row, 4 + ch] += w * c * u
            seq[row, 7] += w * u
        u_a = u_b


@njit(cache=True)
def _pair(ell, t0, t1, c0, c1, gx, gw, panel, cut, fwd, rf, bwd, rb):
    """Both traversals of one TF interval: forwards into ``fwd[rf]``, backwards into ``bwd[rb]``.

    Within one panel (optical depth <= ``panel``) the backward integrand needs no
    exponentials of its own: ``Φ_b(u) = Φ(1) − Φ(1 − u)`` and the nodes are symmetric,
    so ``e^{−Φ_b(1 − u_g)} = e^{−Φ(1)} / e^{−Φ(u_g)}``.
    """
    phi1 = 0.5 * ell * (t0 + t1)
    if phi1 > panel or phi1 == 0.0:
        _elementary(ell, t0, t1, c0, c1, gx, gw, panel, cut, fwd, rf)
        _elementary(ell, t1, t0, c1, c0, gx, gw, panel, cut, bwd, rb)
        return
    e1 = math.exp(-phi1)
    dt = t1 - t0
    for ch in range(8):
        fwd[rf, ch] = 0.0
        bwd[rb, ch] = 0.0
    for g in range(gx.shape[0]):
        u = gx[g]
        e = math.exp(-ell * u * (t0 + 0.5 * dt * u))
        tau = ell * (t0 + dt * u)
        wf = gw[g] * tau * e              # forward at u
        wb = gw[g] * tau * e1 / e         # backward at 1 - u (same τ, same colour)
        v = 1.0 - u
        for ch in range(3):
            c = c0[ch] + (c1[ch] - c0[ch]) * u
            fwd[rf, ch] += wf * c
            fwd[rf, 4 + ch] += wf * c * u
            bwd[rb, ch] += wb * c
            bwd[rb, 4 + ch] += wb * c * v
        fwd[rf, 7] += wf * u
        bwd[rb, 7] += wb * v
    fwd[rf, 3] = e1
    bwd[rb, 3] = e1


@njit(cache=True)
def _over(a, ia, na, b, ib, out, io):
    """``out[io] = a[ia] over b[ib]`` for (C, T, M, Mw) rows, ``a`` of ``na`` segments; may alias."""
    ta = a[ia, 3]
    for ch in range(3):
        out[io, 4 + ch] = a[ia, 4 + ch] + ta * (b[ib, 4 + ch] + na * b[ib, ch])
        out[io, ch] = a[ia, ch] + ta * b[ib, ch]
    out[io, 7] = a[ia, 7] + ta * (b[ib, 7] + na * (1.0 - b[ib, 3]))
    out[io, 3] = ta * b[ib, 3]


@njit(cache=True)
def _store(src, p, m, main_k, back_k, i, j):
    for ch in range(3):
        main_k[i, j, ch] = src[p, ch]
        back_k[i, j, ch] = src[p, 4 + ch] / m
    main_k[i, j, 3] = 1.0 - src[p, 3]
    back_k[i, j, 3] = src[p, 7] / m


@njit(cache=True)
def _windows(seq, m, pre, suf, main_k, back_k, backward):
    """Every ``m`` consecutive rows of ``seq`` composited, stored as entries ``(p, p + m)``.

    With ``backward`` row ``q`` is interval ``n − 2 − q`` walked downwards and window
    ``p`` is entry ``(n − 1 − p, n − 1 − p − m)``.  Per block of ``m`` rows: prefix and
    suffix composites; a window is a suffix over the next block's prefix.
    """
    count = seq.shape[0]
    for start in range(0, count, m):
        end = min(start + m, count) - 1
        for ch in range(8):
            pre[start, ch] = seq[start, ch]
            suf[end, ch] = seq[end, ch]
        for q in range(start + 1, end + 1):
            _over(pre, q - 1, q - start, seq, q, pre, q)
        for p in range(end - 1, start - 1, -1):
            _over(seq, p, 1, suf, p + 1, suf, p)
    tmp = np.empty((1, 8))
    for p in range(count - m + 1):
        i, j = (count - p, count - p - m) if backward else (p, p + m)
        if p % m == 0:
            _store(suf, p, m, main_k, back_k, i, j)
        else:
            block_end = (p // m) * m + m - 1
            _over(suf, p, block_end - p + 1, pre, p + m - 1, tmp, 0)
            _store(tmp, 0, m, main_k, back_k, i, j)


@njit(cache=True)
def _length_offset(colors, tau, d, m, gx, gw, panel, cut, main_k, back_k):
    """All entries with ``|j − i| = m`` of one length ``d``."""
    n = tau.shape[0]
    if m == 0:
        one = np.empty((1, 8))
        for i in range(n):
            _elementary(d, tau[i], tau[i], colors[i], colors[i], gx, gw, panel, cut, one, 0)
            _store(one, 0, 1, main_k, back_k, i, i)
        return
    ell = d / m
    fwd = np.empty((n - 1, 8))
    bwd = np.empty((n - 1, 8))
    for p in range(n - 1):
        _pair(ell, tau[p], tau[p + 1], colors[p], colors[p + 1], gx, gw, panel, cut, fwd, p, bwd,
              n - 2 - p)
    pre = np.empty((n - 1, 8))
    suf = np.empty((n - 1, 8))
    _windows(fwd, m, pre, suf, main_k, back_k, False)
    _windows(bwd, m, pre, suf, main_k, back_k, True)


@njit(cache=True, parallel=True)
def bake_back_kernel(colors, tau, lengths, gx, gw, panel, cut, main, back):
    """Fill ``main`` and ``back`` (L, n, n, 4); parallel over (length, |j − i|) pairs (disjoint entries)."""
    n = tau.shape[0]
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        _length_offset(colors, tau, lengths[k], idx % n, gx, gw, panel, cut, main[k], back[k])


def bake_back_weighted(colors, extinction, *, lengths, with_main=False):
    """Exact back-weighted table of a sampled TF.

    Parameters
    ----------
    colors : (n, 3) array_like
        Linear RGB at the TF samples.
    extinction : (n,) array_like
        τ per world unit at the samples (>= 0).
    lengths : (L,) array_like
        Segment lengths in world units (> 0).
    with_main : bool
        Also return the plain table computed alongside (same as
        :func:`preint.table.bake_arrays` with ``method="exact"``, to ~1e-9).

    Returns
    -------
    back : (L, n, n, 4) float32 ndarray
        ``(C_back rgb, W_back)`` per ``[k, i, j]`` (front sample i, back sample j).
    main : (L, n, n, 4) float32 ndarray
        Only with ``with_main``.
    """
    colors = np.ascontiguousarray(colors, dtype=np.float64)
    tau = np.ascontiguousarray(extinction, dtype=np.float64)
    lengths = np.ascontiguousarray(np.atleast_1d(lengths), dtype=np.float64)
    n = tau.shape[0] if tau.ndim == 1 else -1
    if n < 2 or colors.shape != (n, 3):
        raise InputError(f"bake_back_weighted needs colours (n, 3) and extinction (n,) with n >= 2, "
                         f"got {colors.shape} and {tau.shape}; pass tf.sample(n)")
    if not (np.all(np.isfinite(tau)) and np.all(tau >= 0) and np.all(np.isfinite(colors))):
        raise InputError("bake_back_weighted extinction must be finite and >= 0 and colours finite; "
                         "fix the TF's control points")
    if lengths.ndim != 1 or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise InputError(f"bake_back_weighted lengths must be positive finite world lengths, "
                         f"got {lengths!r}")
    gx, gw = np.polynomial.legendre.leggauss(GAUSS_NODES)
    gx, gw = 0.5 * (gx + 1.0), 0.5 * gw
    main = np.empty((len(lengths), n, n, 4), dtype=np.float32)
    back = np.empty_like(main)
    bake_back_kernel(colors, tau, lengths, gx, gw, PANEL_DEPTH, CUT, main, back)
    return (back, main) if with_main else back
