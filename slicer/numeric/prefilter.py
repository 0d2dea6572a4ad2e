"""Cubic B-spline coefficients: the interpolating prefilter of ``filter="cubic"``.

The cubic B-spline ``s(x) = Σ_k c[k] β³(x - k)`` passes through the data at the
nodes only if its coefficients solve ``(c[k-1] + 4 c[k] + c[k+1]) / 6 = f[k]``.
That banded system is inverted by Unser's recursive filter (Unser, Aldroubi &
Eden 1991; Unser 1999, "Splines: a perfect fit"): with the pole
``z = sqrt(3) - 2`` (|z| = 0.268), a causal pass
``c⁺[k] = f[k] + z c⁺[k-1]`` and an anticausal pass
``c⁻[k] = z (c⁻[k+1] - c⁺[k])``, ``c = 6 c⁻``, along each axis in turn
(the B-spline is a tensor product).

Boundary condition: *mirror* (whole-sample symmetric, ``f[-k] = f[k]``,
``f[n-1+k] = f[n-1-k]``), so that ``c[-1] = c[1]`` and ``c[n] = c[n-2]``.  The
causal pass starts from the exact sum over one period ``2n - 2`` of the
mirrored signal; the anticausal pass from Unser's closed form.  The GL
texture holds one more node of mirrored coefficients on each side
(:func:`pad_mirror`), so the 4-node stencil never reads past the data.

Blocks: the filter is infinite but its impulse response decays as ``|z|^k``.
:func:`prefilter_block` filters a block read with ``halo`` extra nodes on each
side (mirror at the cut, where the true signal goes on) and keeps the block:
the error at the block's nodes is about ``|z|^halo`` of the data's scale.
tests/test_prefilter.py measures it: :data:`HALO` = 12 nodes keeps it below
1e-6 of ``max |f|`` (0.268^12 = 1.4e-7).  Bricks and chunks are prefiltered
one by one with the same coefficients as the whole volume, to that error.

The kernels work in float64 on one line at a time whatever the storage
(float32 for the GPU, float64 for the reference tests).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from preint.errors import InputError

__all__ = ["POLE", "HALO", "prefilter", "prefilter_block", "pad_mirror", "bspline_weights", "filter_axis",
           "mirror"]

#: The pole of the cubic B-spline's inverse filter, sqrt(3) - 2.
POLE = math.sqrt(3.0) - 2.0
#: Halo nodes of :func:`prefilter_block`: error below 1e-6 of max |data| (measured in the tests).
HALO = 12


@njit(cache=True)
def _filter_line(line, z):
    """In place: the cubic B-spline coefficients of ``line`` (float64, n >= 2), mirror boundary."""
    n = line.shape[0]
    if n == 1:
        return
    # Causal start: c+[0] = sum over one period (2n - 2) of the mirrored signal, z^k f~[k],
    # divided by 1 - z^(2n-2) (the periodic sum of the geometric series).
    period = 2 * n - 2
    zk = 1.0
    total = 0.0
    for k in range(period):
        j = k if k < n else period - k
        total += zk * line[j]
        zk *= z
    line[0] = total / (1.0 - zk)
    for k in range(1, n):
        line[k] += z * line[k - 1]
    # Anticausal start (Unser 1999, mirror): c-[n-1] = z / (z^2 - 1) (c+[n-1] + z c+[n-2]).
    line[n - 1] = z / (z * z - 1.0) * (line[n - 1] + z * line[n - 2])
    for k in range(n - 2, -1, -1):
        line[k] = z * (line[k + 1] - line[k])
    for k in range(n):
        line[k] *= 6.0


@njit(cache=True, parallel=True)
def filter_axis(a, axis, z):
    """Filter every line of the 3D array ``a`` along ``axis`` (0, 1 or 2) in place."""
    n0, n1, n2 = a.shape
    if axis == 0:
        lines, m = n1 * n2, n0
    elif axis == 1:
        lines, m = n0 * n2, n1
    else:
        lines, m = n0 * n1, n2
    for q in prange(lines):
        buf = np.empty(m)
        if axis == 0:
            i, j = q // n2, q % n2
            for k in range(m):
                buf[k] = a[k, i, j]
        elif axis == 1:
            i, j = q // n2, q % n2
            for k in range(m):
                buf[k] = a[i, k, j]
        else:
            i, j = q // n1, q % n1
            for k in range(m):
                buf[k] = a[i, j, k]
        _filter_line(buf, z)
        if axis == 0:
            for k in range(m):
                a[k, i, j] = buf[k]
        elif axis == 1:
            for k in range(m):
                a[i, k, j] = buf[k]
        else:
            for k in range(m):
                a[i, j, k] = buf[k]


def _check_dtype(dtype):
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise InputError(f"dtype={dtype} is not supported for B-spline coefficients; use "
                         "float32 (GPU texture) or float64")
    return dtype


def prefilter(data, *, dtype=np.float32):
    """Cubic B-spline coefficients of a whole volume (mirror boundary).

    Parameters
    ----------
    data : (nz, ny, nx) array_like
        Scalars on the nodes (any real dtype).
    dtype : {numpy.float32, numpy.float64}
        Storage of the result (the arithmetic is float64 per line).

    Returns
    -------
    (nz, ny, nx) ndarray
        ``c`` with ``Σ c[k] β³(x - k)`` equal to ``data`` at every node.
    """
    dtype = _check_dtype(dtype)
    arr = np.array(data, dtype=dtype, copy=True, order="C")
    if arr.ndim != 3:
        raise InputError(f"data must be a (nz, ny, nx) volume, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("data contains NaN or infinite values; the prefilter spreads them over the "
                         "whole volume; replace them first")
    for axis in range(3):
        if arr.shape[axis] > 1:
            filter_axis(arr, axis, POLE)
    return arr


def mirror(i, n):
    """Whole-sample mirror of node indices ``i`` into ``[0, n-1]`` (one reflection each side)."""
    i = np.where(i < 0, -i, i)
    return np.where(i > n - 1, 2 * (n - 1) - i, i)


def prefilter_block(data, lo, hi, *, halo=HALO, dtype=np.float32):
    """B-spline coefficients of the nodes ``lo .. hi`` (inclusive, x y z) from a block with a halo.

    Parameters
    ----------
    data : (nz, ny, nx) ndarray or lazy array
        Read only at ``data[z0:z1, y0:y1, x0:x1]`` (the block widened by ``halo``).
    lo, hi : (3,) int
        First and last node along x, y, z.  They may reach ``halo`` nodes past the volume:
        those coefficients are the mirrored ones (``c[-1] = c[1]``), as the texture's pad.
    halo : int
        Extra nodes read on each side (clamped to the volume, where the mirror is exact).
    dtype : {numpy.float32, numpy.float64}

    Returns
    -------
    (hi_z - lo_z + 1, hi_y - lo_y + 1, hi_x - lo_x + 1) ndarray
        Equal to ``prefilter(data)`` there within about ``|POLE|^halo * max |data|``.
    """
    dtype = _check_dtype(dtype)
    shape_xyz = np.array(data.shape[::-1])
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi < lo) or \
            np.any(lo < -halo) or np.any(hi > shape_xyz - 1 + halo):
        raise InputError(f"prefilter_block: lo={lo.tolist()}, hi={hi.tolist()} must be x y z node "
                         f"ranges with lo <= hi inside the volume {shape_xyz.tolist()} (+ halo {halo})")
    # The nodes read: the mirror images of lo..hi, widened by the halo, clamped to the volume.
    first = np.maximum(np.minimum(lo, mirror(lo, shape_xyz)) - halo, 0)
    last = np.minimum(np.maximum(hi, mirror(hi, shape_xyz)) + halo, shape_xyz - 1)
    block = np.asarray(data[first[2]:last[2] + 1, first[1]:last[1] + 1, first[0]:last[0] + 1])
    coef = np.array(block, dtype=dtype, copy=True, order="C")
    if not np.all(np.isfinite(coef)):
        raise InputError("data contains NaN or infinite values; the prefilter spreads them over the "
                         "whole volume; replace them first")
    picks = [mirror(np.arange(lo[a], hi[a] + 1), shape_xyz[a]) - first[a] for a in range(3)]
    # Axis by axis as prefilter() (z, y, x: the same bits), each axis cut to the nodes kept once
    # it is filtered: the later passes filter no line that is dropped (1.5x fewer at a 41-node
    # window with its 24 halo nodes).
    for axis in range(3):
        if coef.shape[axis] > 1:
            filter_axis(coef, axis, POLE)
        pick = picks[2 - axis]
        cut = [slice(None)] * 3
        cut[axis] = slice(int(pick.min()), int(pick.max()) + 1)
        coef = np.ascontiguousarray(coef[tuple(cut)])
        picks[2 - axis] = pick - pick.min()
    return np.ascontiguousarray(coef[np.ix_(picks[2], picks[1], picks[0])])


def pad_mirror(coef):
    """``coef`` with one mirrored node on each side of each axis (``c[-1] = c[1]``, ``c[n] = c[n-2]``)."""
    coef = np.asarray(coef)
    if min(coef.shape) < 2:
        return np.pad(coef, 1, mode="edge")
    return np.pad(coef, 1, mode="reflect")


def bspline_weights(a):
    """The cubic B-spline weights ``(w0, w1, w2, w3)`` of nodes ``i-1 .. i+2`` at ``x = i + a``."""
    a = np.asarray(a, np.float64)
    b = 1.0 - a
    return (b ** 3 / 6.0, (3 * a ** 3 - 6 * a ** 2 + 4) / 6.0,
            (-3 * a ** 3 + 3 * a ** 2 + 3 * a + 1) / 6.0, a ** 3 / 6.0)
