"""Numba kernels of the CPU reference renderer (see :mod:`slicer.reference`).

Everything here is float64 and deliberately simple: the reference is the ground
truth the GL renderer is measured against, so clarity beats speed.  No fastmath:
the kernels must be reproducible bit for bit between the serial and parallel
drivers, and NaN/inf handling must stay IEEE.  All constants (quadrature nodes,
tolerances) are arguments because the on-disk cache freezes globals; the kernels
call each other, so they live in this one module.

Index space: a point at world ``p`` has continuous node index
``(p + e/2) / spacing`` along each axis (``docs/conventions.md``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def trilinear(data, fx, fy, fz):
    """Trilinear interpolation of ``data[z, y, x]`` at continuous node index ``(fx, fy, fz)``.

    Indices are clamped to the grid (GL's CLAMP_TO_EDGE); rays stay inside the
    box, so the clamp only acts at the exact boundary.
    """
    nz, ny, nx = data.shape
    fx = min(max(fx, 0.0), nx - 1.0)
    fy = min(max(fy, 0.0), ny - 1.0)
    fz = min(max(fz, 0.0), nz - 1.0)
    x0 = min(int(math.floor(fx)), max(nx - 2, 0))
    y0 = min(int(math.floor(fy)), max(ny - 2, 0))
    z0 = min(int(math.floor(fz)), max(nz - 2, 0))
    x1 = min(x0 + 1, nx - 1)
    y1 = min(y0 + 1, ny - 1)
    z1 = min(z0 + 1, nz - 1)
    ax = fx - x0
    ay = fy - y0
    az = fz - z0
    c00 = data[z0, y0, x0] * (1.0 - ax) + data[z0, y0, x1] * ax
    c10 = data[z0, y1, x0] * (1.0 - ax) + data[z0, y1, x1] * ax
    c01 = data[z1, y0, x0] * (1.0 - ax) + data[z1, y0, x1] * ax
    c11 = data[z1, y1, x0] * (1.0 - ax) + data[z1, y1, x1] * ax
    c0 = c00 * (1.0 - ay) + c10 * ay
    c1 = c01 * (1.0 - ay) + c11 * ay
    return c0 * (1.0 - az) + c1 * az


@njit(cache=True)
def ray_box(o, d, bmin, bmax):
    """Entry and exit distances ``(t0, t1)`` of the ray ``o + t d`` (t >= 0) in a box.

    ``t1 <= t0`` means the ray misses the box.
    """
    t0 = 0.0
    t1 = np.inf
    for a in range(3):
        if d[a] == 0.0:
            # Parallel to this slab: inside it for every t, or never.
            if o[a] < bmin[a] or o[a] > bmax[a]:
                return 0.0, -1.0
            continue
        ta = (bmin[a] - o[a]) / d[a]
        tb = (bmax[a] - o[a]) / d[a]
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
    return t0, t1


@njit(cache=True)
def tf_at(x, colors, extinction):
    """Colour and extinction of the sampled TF at sample coordinate ``x`` (clamped to [0, n-1]).

    Linear between samples, as both GL methods see the TF.
    """
    n = extinction.shape[0]
    x = min(max(x, 0.0), n - 1.0)
    i = min(int(math.floor(x)), n - 2)
    f = x - i
    tau = extinction[i] * (1.0 - f) + extinction[i + 1] * f
    r = colors[i, 0] * (1.0 - f) + colors[i + 1, 0] * f
    g = colors[i, 1] * (1.0 - f) + colors[i + 1, 1] * f
    b = colors[i, 2] * (1.0 - f) + colors[i + 1, 2] * f
    return tau, r, g, b


@njit(cache=True)
def linear_piece(ell, tau0, tau1, r0, g0, b0, r1, g1, b1, nodes, weights):
    """Exact ``(alpha, R, G, B)`` of a segment of length ``ell`` with linear τ and colour.

    With ``Φ(u) = ell (τ0 u + (τ1 − τ0) u²/2)`` on ``u ∈ [0, 1]`` (front to back):
    ``alpha = 1 − e^{−Φ(1)}`` and ``C = c0 − c1 e^{−Φ(1)} + (c1 − c0) ∫₀¹ e^{−Φ(u)} du``
    (integration by parts of ``∫ ell τ c e^{−Φ} du``).  The integral uses the
    Gauss–Legendre ``nodes``/``weights`` on [0, 1]; callers keep ``Φ(1)`` small
    so that the rule is accurate to round-off.
    """
    a = ell * tau0
    b = 0.5 * ell * (tau1 - tau0)
    integral = 0.0
    for k in range(nodes.shape[0]):
        u = nodes[k]
        integral += weights[k] * math.exp(-(a + b * u) * u)
    e1 = math.exp(-(a + b))
    alpha = -math.expm1(-(a + b))
    return (alpha,
            r0 - r1 * e1 + (r1 - r0) * integral,
            g0 - g1 * e1 + (g1 - g0) * integral,
            b0 - b1 * e1 + (b1 - b0) * integral)


@njit(cache=True)
def composite_piece(acc, ell, tau0, tau1, r0, g0, b0, r1, g1, b1, nodes, weights, phi_max):
    """Composite a linear piece front-to-back into ``acc = [R, G, B, T]`` (T: transmittance).

    The piece is cut into equal parts whose optical depth is at most ``phi_max``
    so that the fixed quadrature stays exact for any extinction; compositing the
    parts is exact because the emission-absorption integral is additive.
    """
    phi = 0.5 * ell * (tau0 + tau1)
    m = 1
    if phi > phi_max:
        m = int(math.ceil(phi / phi_max))
    inv = 1.0 / m
    for j in range(m):
        ua = j * inv
        ub = (j + 1) * inv
        ta = tau0 + (tau1 - tau0) * ua
        tb = tau0 + (tau1 - tau0) * ub
        alpha, cr, cg, cb = linear_piece(
            ell * inv, ta, tb,
            r0 + (r1 - r0) * ua, g0 + (g1 - g0) * ua, b0 + (b1 - b0) * ua,
            r0 + (r1 - r0) * ub, g0 + (g1 - g0) * ub, b0 + (b1 - b0) * ub,
            nodes, weights)
        t = acc[3]
        acc[0] += t * cr
        acc[1] += t * cg
        acc[2] += t * cb
        acc[3] = t * (1.0 - alpha)


@njit(cache=True)
def composite_substep(acc, ell, xa, xb, colors, extinction, nodes, weights, phi_max):
    """Composite a sub-step whose TF sample coordinate runs linearly from ``xa`` to ``xb``.

    ``x = t (n − 1)`` is unclamped; the sub-step is split at every integer
    (every TF sample, which includes the clamp points 0 and n − 1) so that τ
    and colour are linear in each piece and the TF cannot alias.
    """
    n = extinction.shape[0]
    if xa == xb:
        tau, r, g, b = tf_at(xa, colors, extinction)
        composite_piece(acc, ell, tau, tau, r, g, b, r, g, b, nodes, weights, phi_max)
        return
    span = xb - xa
    direction = 1.0 if span > 0 else -1.0
    x = xa
    while True:
        # Next breakpoint strictly beyond x in the direction of travel, within [0, n-1].
        if direction > 0:
            nxt = math.floor(x) + 1.0
            if nxt < 0.0:
                nxt = 0.0
            if nxt > n - 1.0 or nxt >= xb:
                nxt = xb
        else:
            nxt = math.ceil(x) - 1.0
            if nxt > n - 1.0:
                nxt = n - 1.0
            if nxt < 0.0 or nxt <= xb:
                nxt = xb
        tau0, r0, g0, b0 = tf_at(x, colors, extinction)
        tau1, r1, g1, b1 = tf_at(nxt, colors, extinction)
        composite_piece(acc, ell * (nxt - x) / span, tau0, tau1, r0, g0, b0, r1, g1, b1,
                        nodes, weights, phi_max)
        if nxt == xb:
            return
        x = nxt


@njit(cache=True)
def scalar_at(o, d, t, data, spacing, bmin, scale, offset):
    """TF sample coordinate ``scale * s + offset`` of the trilinear scalar at ``o + t d``."""
    return scale * trilinear(data, (o[0] + t * d[0] - bmin[0]) / spacing[0],
                             (o[1] + t * d[1] - bmin[1]) / spacing[1],
                             (o[2] + t * d[2] - bmin[2]) / spacing[2]) + offset


@njit(cache=True)
def next_plane(o, d, t, spacing, bmin, a):
    """Index of the first node plane along axis ``a`` beyond ``o + t d`` in the ray's direction."""
    f = (o[a] + t * d[a] - bmin[a]) / spacing[a]
    if d[a] > 0:
        return int(math.floor(f)) + 1
    return int(math.ceil(f)) - 1


@njit(cache=True)
def render_pixel(o, d, data, spacing, bmin, bmax, scale, offset, step, colors, extinction,
                 nodes, weights, phi_max, t_min, out):
    """Integrate one ray into ``out = [R, G, B, A]`` (premultiplied).

    ``x = scale * s + offset`` maps a raw scalar ``s`` to TF sample coordinates.
    The ray is cut where it crosses node planes (so that each cut lies in one
    cell, where the trilinear scalar is a smooth cubic along the ray), and each
    cut into equal sub-steps of length at most ``step``; the scalar is linear
    within a sub-step between exact trilinear samples at its ends.  The ray
    stops when the transmittance falls below ``t_min``.
    """
    t0, t1 = ray_box(o, d, bmin, bmax)
    acc = np.zeros(4)
    acc[3] = 1.0
    if t1 > t0:
        # Integer plane counters (not re-rounded positions) so that no crossing is found twice.
        plane = np.zeros(3, dtype=np.int64)
        for a in range(3):
            if d[a] != 0.0:
                plane[a] = next_plane(o, d, t0, spacing, bmin, a)
        t = t0
        xa = scalar_at(o, d, t, data, spacing, bmin, scale, offset)
        while t < t1 and acc[3] >= t_min:
            t_next = t1
            axis = -1
            for a in range(3):
                if d[a] != 0.0:
                    ta = (bmin[a] + plane[a] * spacing[a] - o[a]) / d[a]
                    if ta < t_next:
                        t_next = ta
                        axis = a
            if axis >= 0:
                plane[axis] += 1 if d[axis] > 0 else -1
            if t_next <= t:
                continue  # a plane at the current point (entry on a node plane)
            n_sub = max(1, int(math.ceil((t_next - t) / step)))
            ell = (t_next - t) / n_sub
            for j in range(1, n_sub + 1):
                xb = scalar_at(o, d, t + j * ell if j < n_sub else t_next, data, spacing, bmin,
                               scale, offset)
                composite_substep(acc, ell, xa, xb, colors, extinction, nodes, weights, phi_max)
                xa = xb
                if acc[3] < t_min:
                    break
            t = t_next
    out[0] = acc[0]
    out[1] = acc[1]
    out[2] = acc[2]
    out[3] = 1.0 - acc[3]


@njit(cache=True)
def render_row(r, origins, directions, data, spacing, bmin, bmax, scale, offset, step,
               colors, extinction, nodes, weights, phi_max, t_min, image):
    for c in range(origins.shape[1]):
        render_pixel(origins[r, c], directions[r, c], data, spacing, bmin, bmax, scale, offset,
                     step, colors, extinction, nodes, weights, phi_max, t_min, image[r, c])


@njit(cache=True, parallel=True)
def render_parallel(origins, directions, data, spacing, bmin, bmax, scale, offset, step,
                    colors, extinction, nodes, weights, phi_max, t_min, image):
    """Fill ``image (H, W, 4)``; rows in parallel, each row written by one thread."""
    for r in prange(origins.shape[0]):
        render_row(r, origins, directions, data, spacing, bmin, bmax, scale, offset, step,
                   colors, extinction, nodes, weights, phi_max, t_min, image)


@njit(cache=True)
def render_serial(origins, directions, data, spacing, bmin, bmax, scale, offset, step,
                  colors, extinction, nodes, weights, phi_max, t_min, image):
    """The same as :func:`render_parallel`, one row after another (for testing)."""
    for r in range(origins.shape[0]):
        render_row(r, origins, directions, data, spacing, bmin, bmax, scale, offset, step,
                   colors, extinction, nodes, weights, phi_max, t_min, image)


@njit(cache=True, parallel=True)
def max_scalar_parallel(origins, directions, data, spacing, bmin, bmax, scale, offset, step,
                        image):
    """MIP: the largest normalised scalar ``clamp(scale*s + offset, 0, 1)`` on each ray.

    Samples every ``step`` (trilinear, so the maximum along a ray lies in the
    interior of a cell only within O(step²)); pixels that miss the box get 0.
    """
    for r in prange(origins.shape[0]):
        for c in range(origins.shape[1]):
            o = origins[r, c]
            d = directions[r, c]
            t0, t1 = ray_box(o, d, bmin, bmax)
            best = 0.0
            if t1 > t0:
                n_sub = max(1, int(math.ceil((t1 - t0) / step)))
                ell = (t1 - t0) / n_sub
                for k in range(n_sub + 1):
                    t = t0 + k * ell
                    v = scale * trilinear(data, (o[0] + t * d[0] - bmin[0]) / spacing[0],
                                          (o[1] + t * d[1] - bmin[1]) / spacing[1],
                                          (o[2] + t * d[2] - bmin[2]) / spacing[2]) + offset
                    best = max(best, min(max(v, 0.0), 1.0))
            image[r, c] = best
