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

from .table import bake_lit_arrays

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
    main, back = bake_lit_arrays(colors, extinction, lengths=lengths)
    return (back, main) if with_main else back
