"""Live re-bakes: a table that follows an edited transfer function, recomputing only what changed.

Entry ``(k, i, j)`` of an exact table depends on the TF only between samples
``i`` and ``j`` (:mod:`preint.kernels`).  An edit of one control point changes the
sampled TF on the samples between its neighbours, ``lo..hi``; the entries whose
window reaches into them are those with ``min(i, j) <= hi`` and ``max(i, j) >= lo``.
:class:`LiveTable` keeps every elementary segment of its last bake (float64, the
numbers the full bake composites) and, for a new TF, recomputes the segments of the
changed intervals and the windows holding them, from the same blocks in the same
order as the full bake: the result equals a fresh bake of the new TF (to float32
rounding).  Memory: ``2 U (n - 1)`` segments of 4 (unlit) or 8 (lit) float64, U the
distinct segment lengths (:func:`segment_lengths`: about 5000 at 256 x 32, 80/160 MiB).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import kernels
from .errors import InputError
from .table import bake_arrays, exact_kernel_args

__all__ = ["LiveTable", "Update", "changed_samples", "changed_boxes", "segment_lengths"]


@dataclass(frozen=True)
class Update:
    """What one :meth:`LiveTable.update` did.

    ``lo``/``hi``: the changed sample range (None: nothing changed); ``fraction``:
    the share of the table's entries rewritten; ``bake_ms``: the kernel's wall time.
    """

    lo: int | None
    hi: int | None
    fraction: float
    bake_ms: float


def changed_samples(old, new):
    """``(lo, hi)`` of the samples where two ``(colors (n, 3), extinction (n,))`` differ, or None."""
    (c0, t0), (c1, t1) = old, new
    diff = np.flatnonzero((np.asarray(c0) != np.asarray(c1)).any(axis=1) |
                          (np.asarray(t0) != np.asarray(t1)))
    if diff.size == 0:
        return None
    return int(diff[0]), int(diff[-1])


def changed_boxes(lo, hi, n):
    """The entries an edit of samples ``lo..hi`` changes, as ``(row slice, column slice)`` boxes.

    Rows ``i < lo`` change at columns ``j >= lo``, rows ``lo..hi`` everywhere, rows
    ``i > hi`` at columns ``j <= hi`` (``min(i, j) <= hi`` and ``max(i, j) >= lo``).
    """
    boxes = [(slice(0, lo), slice(lo, n)), (slice(lo, hi + 1), slice(0, n)),
             (slice(hi + 1, n), slice(0, hi + 1))]
    return [(r, c) for r, c in boxes if r.stop > r.start and c.stop > c.start]


class LiveTable:
    """An exact table (and, lit, its back-weighted twin) kept in step with a changing TF.

    Parameters
    ----------
    colors : (n, 3) array_like
        The first TF's colours at its n samples.
    extinction : (n,) array_like
        Its extinction per world unit (>= 0).
    lengths : (L,) array_like
        Segment lengths in world units (> 0).
    lit : bool
        Also keep the back-weighted table (:func:`preint.table.bake_lit_arrays`) for shading.

    Attributes
    ----------
    rgba : (L, n, n, 4) float32 ndarray
        The exact table of the current TF.
    back : (L, n, n, 4) float32 ndarray or None
        The back-weighted table (lit only).
    last : Update
        What the last bake or update did.
    """

    def __init__(self, colors, extinction, *, lengths, lit=False):
        # bake_arrays validates colours, extinction and lengths (one place for the rules).
        bake_arrays(np.asarray(colors)[:2], np.asarray(extinction)[:2], lengths=lengths)
        c, t = _samples(colors, extinction)
        self.lengths = np.ascontiguousarray(np.atleast_1d(lengths), dtype=np.float64)
        self.lit = bool(lit)
        n, n_l = t.shape[0], self.lengths.shape[0]
        width = 8 if self.lit else 4
        self._ells, self._seg_index = segment_lengths(self.lengths, n)
        self._seg_f = np.empty((self._ells.shape[0], n - 1, width))
        self._seg_b = np.empty_like(self._seg_f)
        self.rgba = np.empty((n_l, n, n, 4), dtype=np.float32)
        self.back = np.empty_like(self.rgba) if self.lit else None
        self._samples = (c, t)
        self.last = self._run(c, t, 0, n - 1)

    @property
    def size(self) -> int:
        return self._samples[1].shape[0]

    def update(self, colors, extinction) -> Update:
        """Follow a new sampled TF of the same size; returns what was recomputed."""
        c, t = _samples(colors, extinction)
        if t.shape[0] != self.size:
            raise InputError(f"LiveTable.update got {t.shape[0]} samples but the table has "
                             f"{self.size}; make a new LiveTable for another size")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t)) and np.all(t >= 0)):
            raise InputError("LiveTable.update needs finite colours and finite extinction >= 0")
        span = changed_samples(self._samples, (c, t))
        if span is None:
            self.last = Update(None, None, 0.0, 0.0)
        else:
            self.last = self._run(c, t, *span)
        self._samples = (c, t)
        return self.last

    def _run(self, c, t, lo, hi):
        t0 = time.perf_counter()
        args = (c, t, self.lengths, self._ells, self._seg_index, *exact_kernel_args(), lo, hi,
                self._seg_f, self._seg_b, self.rgba)
        if self.lit:
            kernels.rebake_exact_lit(*args, self.back)
        else:
            kernels.rebake_exact(*args)
        n = t.shape[0]
        fraction = 1.0 - (lo / n) ** 2 - ((n - 1 - hi) / n) ** 2
        return Update(lo, hi, fraction, 1e3 * (time.perf_counter() - t0))


def segment_lengths(lengths, n):
    """``(ells (U,), index (L, n) int64)``: the distinct elementary lengths ``lengths[k] / m``.

    For a table's lengths ``linspace(ℓ/L, ℓ, L)`` (``lengths[k] = (k + 1) lengths[0]``)
    pairs with the same reduced ratio ``(k + 1) / m`` share one length (about 40 %
    fewer at 32 x 256; they differ by rounding only); other lengths share none.
    Column ``m = 0`` (the diagonal, no segments) is 0.
    """
    n_l = lengths.shape[0]
    index = np.zeros((n_l, n), dtype=np.int64)
    steps = lengths[0] * np.arange(1, n_l + 1)
    multiples = bool(np.all(np.abs(lengths - steps) <= 1e-12 * lengths))
    seen, ells = {}, []
    for k in range(n_l):
        for m in range(1, n):
            g = math.gcd(k + 1, m)
            key = ((k + 1) // g, m // g) if multiples else (k, m)
            if key not in seen:
                seen[key] = len(ells)
                ells.append(lengths[k] / m)
            index[k, m] = seen[key]
    return np.array(ells, dtype=np.float64), index


def _samples(colors, extinction):
    c = np.ascontiguousarray(colors, dtype=np.float64)
    t = np.ascontiguousarray(extinction, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2 or c.shape != (t.shape[0], 3):
        raise InputError(f"LiveTable needs colours (n, 3) and extinction (n,) with n >= 2, got "
                         f"{c.shape} and {t.shape}; pass tf.sample(n)")
    return c, t
