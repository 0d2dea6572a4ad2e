"""Slow, obviously-correct float64 references for the tests and benchmarks.bench_tables.

Table reference (``reference_table``)
-------------------------------------
Entries of a pre-integration table straight from the definitions in docs/conventions.md,
by fine quadrature along the ray parameter ``w`` in [0, 1], vectorised over all entries
that share ``m = |j - i|``:

* the sample index runs ``x(w) = (1 - w) i + w j``; ``tau`` and ``c`` are the sampled TF,
  linearly interpolated (``np.interp``);
* the grid has ``2 m K >= points - 1`` panels, so every kink of the piecewise-linear TF
  (where ``x`` crosses an integer, at ``w = q / m``) is a grid node and falls between two
  Simpson panels;
* optical depth ``Phi(w) = d int_0^w tau`` by cumulative trapezoid: exact (to rounding)
  because ``tau`` is linear between grid nodes;
* ``alpha = 1 - exp(-Phi(1))`` and ``C = d int_0^1 c tau exp(-Phi) dw`` by composite
  Simpson on smooth pieces.

Error bound: Simpson's error is ``h^4/180 * int |f''''|``; with ``h = 1/20000`` and
``f'''' ~ (d tau)^4 f`` this is below 1e-9 for optical depth rates ``d tau <= 100``
(checked against closed forms in tests/test_kernels.py).
"""
from __future__ import annotations

import math

import numpy as np


def _simpson_weights(panels):
    """Composite Simpson weights on ``panels + 1`` nodes over [0, 1] (panels even)."""
    h = 1.0 / panels
    w = np.full(panels + 1, 2.0)
    w[1::2] = 4.0
    w[0] = w[-1] = 1.0
    return w * (h / 3.0)


def reference_entries(colors, tau, d, front, back, *, method="exact", points=20001):
    """Reference entries for arrays of front/back sample indices with equal ``|back - front|``.

    Parameters
    ----------
    colors : (n, 3) array_like
        Sampled colour.
    tau : (n,) array_like
        Sampled extinction per world unit.
    d : float
        Segment length in world units.
    front, back : (E,) int arrays
        Front and back sample indices, all with the same ``|back - front|``.
    method : {"exact", "approx"}
        ``"approx"``: the same quadrature without self-attenuation (Engel et al. 2001).
    points : int
        Minimum number of quadrature nodes.

    Returns
    -------
    (E, 4) float64 ndarray
        Premultiplied RGB and alpha.
    """
    colors = np.asarray(colors, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    front = np.asarray(front, dtype=np.float64)
    back = np.asarray(back, dtype=np.float64)
    m = int(round(abs(back[0] - front[0])))
    step = 2 * max(m, 1)
    panels = step * math.ceil((points - 1) / step)
    w = np.linspace(0.0, 1.0, panels + 1)
    x = (1.0 - w)[None, :] * front[:, None] + w[None, :] * back[:, None]
    grid = np.arange(tau.shape[0], dtype=np.float64)
    t = np.interp(x, grid, tau)
    h = 1.0 / panels
    phi = np.zeros_like(t)
    phi[:, 1:] = d * np.cumsum(0.5 * h * (t[:, 1:] + t[:, :-1]), axis=1)
    out = np.empty((front.shape[0], 4))
    out[:, 3] = -np.expm1(-phi[:, -1])
    weight = _simpson_weights(panels)
    attenuation = np.exp(-phi) if method == "exact" else 1.0
    for ch in range(3):
        c = np.interp(x, grid, colors[:, ch])
        out[:, ch] = (d * c * t * attenuation) @ weight
    return out


def reference_table(colors, tau, lengths, *, method="exact", points=20001):
    """Whole reference table, shape (L, n, n, 4) float64 (see module docstring)."""
    tau = np.asarray(tau, dtype=np.float64)
    n = tau.shape[0]
    lengths = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    out = np.empty((lengths.shape[0], n, n, 4))
    for k, d in enumerate(lengths):
        for m in range(n):
            i = np.arange(n - m)
            out[k, i, i + m] = reference_entries(colors, tau, d, i, i + m, method=method, points=points)
            if m:
                out[k, i + m, i] = reference_entries(colors, tau, d, i + m, i, method=method, points=points)
    return out
