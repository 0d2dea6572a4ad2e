"""Gauss-Legendre rules on [0, 1], the one quadrature helper of preint (and slicer)."""
from __future__ import annotations

import functools

import numpy as np

from .errors import InputError

__all__ = ["gauss_legendre01"]


@functools.lru_cache(maxsize=32)
def _rule(n):
    x, w = np.polynomial.legendre.leggauss(n)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


def gauss_legendre01(n):
    """Nodes and weights of the ``n``-point Gauss-Legendre rule on [0, 1].

    Parameters
    ----------
    n : int
        Number of nodes, >= 1.  The rule is exact for polynomials of degree ``2 n - 1``.

    Returns
    -------
    nodes, weights : (n,) float64 ndarray
        Read-only (cached); nodes increasing and symmetric about 1/2, weights summing to 1.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"gauss_legendre01 needs a whole number of nodes >= 1, got {n!r}")
    return _rule(int(n))
