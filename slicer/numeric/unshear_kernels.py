"""Numba kernel of :mod:`slicer.numeric.unshear`: each slice of a sheared grid shifted in its own plane."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _slice_row(src, j, i0, di, fill, out_row, round_out):
    """``out_row[x] = src`` bilinear at row ``j``, column ``i0 + x di``; ``fill`` outside the slice."""
    ny, nx = src.shape
    tol = 1e-6                      # a node that lands on the slice's edge is inside
    if j < -tol or j > ny - 1 + tol:
        out_row[:] = fill
        return
    j = min(max(j, 0.0), ny - 1.0)
    j0 = min(int(math.floor(j)), ny - 2) if ny > 1 else 0
    fj = j - j0
    j1 = min(j0 + 1, ny - 1)
    for x in range(out_row.shape[0]):
        i = i0 + x * di
        if i < -tol or i > nx - 1 + tol:
            out_row[x] = fill
            continue
        i = min(max(i, 0.0), nx - 1.0)
        c0 = min(int(math.floor(i)), nx - 2) if nx > 1 else 0
        fi = i - c0
        c1 = min(c0 + 1, nx - 1)
        v = ((1.0 - fj) * ((1.0 - fi) * src[j0, c0] + fi * src[j0, c1])
             + fj * ((1.0 - fi) * src[j1, c0] + fi * src[j1, c1]))
        out_row[x] = math.floor(v + 0.5) if round_out else v


@njit(cache=True, parallel=True)
def unshear_slices(data, u01, u02, u12, shift_x, shift_y, fill, round_out, out):
    """``out[z, y, x] = data[z]`` at ``(j, i) = (y' + u12 z, x' + u01 y' + u02 z)``, with
    ``x' = x + shift_x``, ``y' = y + shift_y``: the input index of output node (x, y, z)
    under the unit upper-triangular map ``U`` (:func:`slicer.numeric.unshear.unshear`).

    Slice z of the output samples slice z of the input only (``U`` keeps k), so the
    interpolation is bilinear in that slice; ``round_out`` rounds for integer outputs.
    """
    for z in prange(out.shape[0]):
        src = data[z].astype(np.float64)
        for y in range(out.shape[1]):
            yy = y + shift_y
            _slice_row(src, yy + u12 * z, shift_x + u01 * yy + u02 * z, 1.0, fill, out[z, y],
                       round_out)
