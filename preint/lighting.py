"""Back-weighted pre-integration tables for shaded pre-integrated rendering (docs/lighting.md).

With a lighting factor linear along a segment, ``I(ω) = (1 − ω) I_f + ω I_b``
(``ω ∈ [0, 1]`` front to back), the shaded colour of the segment is exactly
``I_f C_front + I_b C_back`` with

    C_back = d ∫₀¹ c τ ω e^{−d ∫₀^ω τ} dω,   C_front = C − C_back,

and likewise a white term with ``W_back = d ∫₀¹ τ ω e^{..} dω`` (``W = α``).
The table ``rgba[k, i, j] = (C_back, W_back)`` has the layout of the main table
(``docs/conventions.md``).  It is baked together with the main table, in the same pass
and by the same segment and window code (:func:`preint.table.bake_lit_arrays`,
:mod:`preint.kernels`): entry ``(i, i + m)`` composites ``m`` equal elementary segments,
and a composite carries, besides ``(C, T)``, the moments ``M = Σ_q T_{<q} (q C_q + Cb_q)``
(and ``M_w`` for ``α``), so that the window's back-weighted value is ``M / m``.  "A over
B" (A with ``a`` elementary segments)::

    C = C_A + T_A C_B,  T = T_A T_B,  M = M_A + T_A (M_B + a C_B).

Unshaded TFs need none of this: ``I_f = I_b = 1`` gives ``C_front + C_back = C``.
"""
from __future__ import annotations

__all__ = ["bake_back_weighted"]


def bake_back_weighted(colors, extinction, *, lengths, with_main=False):
    """Exact back-weighted table of a sampled TF (see :func:`preint.table.bake_lit_arrays`).

    Parameters
    ----------
    colors : (n, 3) array_like
        Linear RGB at the TF samples.
    extinction : (n,) array_like
        τ per world unit at the samples (>= 0).
    lengths : (L,) array_like
        Segment lengths in world units (> 0).
    with_main : bool
        Also return the plain table computed alongside (identical to
        :func:`preint.table.bake_arrays` with ``method="exact"``).

    Returns
    -------
    back : (L, n, n, 4) float32 ndarray
        ``(C_back rgb, W_back)`` per ``[k, i, j]`` (front sample i, back sample j).
    main : (L, n, n, 4) float32 ndarray
        Only with ``with_main``.
    """
    from .table import bake_lit_arrays

    main, back = bake_lit_arrays(colors, extinction, lengths=lengths)
    return (back, main) if with_main else back


# --------------------------------------------------------------------------- live re-bakes

@njit(cache=True)
def _window_range(seq, m, lo, hi, pre, suf, main_k, back_k, backward):
    """Windows ``lo..hi`` of :func:`_windows` only, from the same blocks (same arithmetic)."""
    count = seq.shape[0]
    if hi < lo:
        return
    first = (lo // m) * m
    last = min(((hi + m - 1) // m) * m, count - 1)
    for start in range(first, last + 1, m):
        end = min(start + m, count) - 1
        for ch in range(8):
            pre[start, ch] = seq[start, ch]
            suf[end, ch] = seq[end, ch]
        for q in range(start + 1, end + 1):
            _over(pre, q - 1, q - start, seq, q, pre, q)
        for p in range(end - 1, start - 1, -1):
            _over(seq, p, 1, suf, p + 1, suf, p)
    tmp = np.empty((1, 8))
    for p in range(lo, hi + 1):
        i, j = (count - p, count - p - m) if backward else (p, p + m)
        if p % m == 0:
            _store(suf, p, m, main_k, back_k, i, j)
        else:
            block_end = (p // m) * m + m - 1
            _over(suf, p, block_end - p + 1, pre, p + m - 1, tmp, 0)
            _store(tmp, 0, m, main_k, back_k, i, j)


@njit(cache=True)
def _window_patch(seq, m, qa, qb, scratch, main_k, back_k, backward):
    """Every window of ``m`` rows holding one of the changed rows ``qa..qb``.

    As :func:`preint.kernels._window_patch`: windows longer than the change are
    (rows before) over (changed rows) over (rows after), from suffixes and prefixes
    built once; shorter ones use the full bake's blocks.
    """
    count = seq.shape[0]
    lo = max(qa - m + 1, 0)
    hi = min(qb, count - m)
    if hi < lo:
        return
    if m <= qb - qa + 1:
        _window_range(seq, m, lo, hi, scratch[0], scratch[1], main_k, back_k, backward)
        return
    left, mid_pre, mid_suf, right = scratch[0], scratch[1], scratch[2], scratch[3]
    for ch in range(8):
        mid_pre[qa, ch] = seq[qa, ch]
        mid_suf[qb, ch] = seq[qb, ch]
    for q in range(qa + 1, qb + 1):
        _over(mid_pre, q - 1, q - qa, seq, q, mid_pre, q)
    for p in range(qb - 1, qa - 1, -1):
        _over(seq, p, 1, mid_suf, p + 1, mid_suf, p)
    if qa - 1 >= lo:
        for ch in range(8):
            left[qa - 1, ch] = seq[qa - 1, ch]
        for p in range(qa - 2, lo - 1, -1):
            _over(seq, p, 1, left, p + 1, left, p)
    end = hi + m - 1
    if end > qb:
        for ch in range(8):
            right[qb + 1, ch] = seq[qb + 1, ch]
        for q in range(qb + 2, end + 1):
            _over(right, q - 1, q - qb - 1, seq, q, right, q)
    tmp = np.empty((1, 8))
    for p in range(lo, hi + 1):
        q = p + m - 1
        if p >= qa:                 # starts in the change, ends after it (m > its width)
            _over(mid_suf, p, qb - p + 1, right, q, tmp, 0)
        elif q <= qb:               # starts before the change, ends in it
            _over(left, p, qa - p, mid_pre, q, tmp, 0)
        else:
            _over(left, p, qa - p, mid_pre, qb, tmp, 0)
            _over(tmp, 0, qb - p + 1, right, q, tmp, 0)
        i, j = (count - p, count - p - m) if backward else (p, p + m)
        _store(tmp, 0, m, main_k, back_k, i, j)


@njit(cache=True, parallel=True)
def rebake_back_kernel(colors, tau, lengths, ells, seg_index, gx, gw, panel, cut, lo, hi, seg_f, seg_b,
                       main, back):
    """Update ``main`` and ``back`` (L, n, n, 4) after the TF changed at samples ``lo..hi``.

    Like :func:`preint.kernels.rebake_exact`: ``seg_f``/``seg_b`` (U, n-1, 8)
    float64 keep the elementary segments of the last bake at the distinct lengths
    ``ells`` (``seg_index[k, m]``: the row of ``lengths[k] / m``); only the changed
    intervals' segments and the windows holding them are recomputed (``lo = 0,
    hi = n - 1``: everything, as :func:`bake_back_kernel`).
    """
    n = tau.shape[0]
    n1 = n - 1
    pa = max(lo - 1, 0)
    pb = min(hi, n - 2)
    for u in prange(ells.shape[0]):
        fwd = seg_f[u]
        bwd = seg_b[u]
        for p in range(pa, pb + 1):
            _pair(ells[u], tau[p], tau[p + 1], colors[p], colors[p + 1], gx, gw, panel, cut, fwd, p, bwd,
                  n1 - 1 - p)
    for idx in prange(lengths.shape[0] * n):
        k = idx // n
        m = idx % n
        if m == 0:
            d = lengths[k]
            one = np.empty((1, 8))
            for i in range(lo, hi + 1):
                _elementary(d, tau[i], tau[i], colors[i], colors[i], gx, gw, panel, cut, one, 0)
                _store(one, 0, 1, main[k], back[k], i, i)
            continue
        u = seg_index[k, m]
        scratch = np.empty((4, n1, 8))
        _window_patch(seg_f[u], m, pa, pb, scratch, main[k], back[k], False)
        _window_patch(seg_b[u], m, n1 - 1 - pb, n1 - 1 - pa, scratch, main[k], back[k], True)
