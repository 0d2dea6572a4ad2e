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


# -- cubic B-spline reconstruction (filter="cubic"/"bspline"; slicer.numeric.prefilter) -----------
# The same spline as the shader's 8-fetch form, written as the plain 4 x 4 x 4 sum of
# coefficients times B-spline weights.  ``coef`` is padded by one node per side (index 0 is
# node -1, the mirrored pad of slicer.numeric.prefilter.pad_mirror), as the GL texture is.


@njit(cache=True)
def bspline_weight(a, k):
    """Cubic B-spline weight of node ``i - 1 + k`` (k = 0..3) at ``x = i + a``, ``a`` in [0, 1]."""
    if k == 0:
        return (1.0 - a) ** 3 / 6.0
    if k == 1:
        return (3.0 * a ** 3 - 6.0 * a ** 2 + 4.0) / 6.0
    if k == 2:
        return (-3.0 * a ** 3 + 3.0 * a ** 2 + 3.0 * a + 1.0) / 6.0
    return a ** 3 / 6.0


@njit(cache=True)
def cubic_cell(n, f):
    """``(i, a)``: the cell ``i`` in [0, n-2] and fraction ``a`` in [0, 1] of index ``f`` (clamped)."""
    f = min(max(f, 0.0), n - 1.0)
    i = min(int(math.floor(f)), n - 2)
    return i, f - i


@njit(cache=True)
def cubic_bspline(coef, fx, fy, fz):
    """The cubic B-spline of the padded coefficients ``coef`` at node index ``(fx, fy, fz)``."""
    ix, ax = cubic_cell(coef.shape[2] - 2, fx)
    iy, ay = cubic_cell(coef.shape[1] - 2, fy)
    iz, az = cubic_cell(coef.shape[0] - 2, fz)
    total = 0.0
    for kz in range(4):
        wz = bspline_weight(az, kz)
        for ky in range(4):
            wy = bspline_weight(ay, ky)
            for kx in range(4):
                total += wz * wy * bspline_weight(ax, kx) * coef[iz + kz, iy + ky, ix + kx]
    return total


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
def clip_interval(o, d, clip, t0, t1):
    """``(t0, t1)`` cut to the half-spaces ``clip[k, :3] . p <= clip[k, 3]`` (the visible region).

    ``t1 <= t0`` afterwards means nothing of the ray is visible.
    """
    for k in range(clip.shape[0]):
        nd = clip[k, 0] * d[0] + clip[k, 1] * d[1] + clip[k, 2] * d[2]
        gap = clip[k, 3] - (clip[k, 0] * o[0] + clip[k, 1] * o[1] + clip[k, 2] * o[2])
        if nd > 0.0:
            t1 = min(t1, gap / nd)
        elif nd < 0.0:
            t0 = max(t0, gap / nd)
        elif gap < 0.0:
            return 0.0, -1.0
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
def next_breakpoint(x, xb, direction, n):
    """Next TF sample position strictly beyond ``x`` towards ``xb`` (clamped to [0, n-1]), or ``xb``."""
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
    return nxt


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
        nxt = next_breakpoint(x, xb, direction, n)
        tau0, r0, g0, b0 = tf_at(x, colors, extinction)
        tau1, r1, g1, b1 = tf_at(nxt, colors, extinction)
        composite_piece(acc, ell * (nxt - x) / span, tau0, tau1, r0, g0, b0, r1, g1, b1,
                        nodes, weights, phi_max)
        if nxt == xb:
            return
        x = nxt


@njit(cache=True)
def scalar_at(o, d, t, data, cubic, spacing, bmin, scale, offset):
    """TF sample coordinate ``scale * s + offset`` of the scalar at ``o + t d``.

    ``cubic``: ``data`` holds padded B-spline coefficients (:func:`cubic_bspline`), else
    the node values (trilinear).
    """
    fx = (o[0] + t * d[0] - bmin[0]) / spacing[0]
    fy = (o[1] + t * d[1] - bmin[1]) / spacing[1]
    fz = (o[2] + t * d[2] - bmin[2]) / spacing[2]
    if cubic:
        return scale * cubic_bspline(data, fx, fy, fz) + offset
    return scale * trilinear(data, fx, fy, fz) + offset


@njit(cache=True)
def next_plane(o, d, t, spacing, bmin, a):
    """Index of the first node plane along axis ``a`` beyond ``o + t d`` in the ray's direction."""
    f = (o[a] + t * d[a] - bmin[a]) / spacing[a]
    if d[a] > 0:
        return int(math.floor(f)) + 1
    return int(math.ceil(f)) - 1


@njit(cache=True)
def next_crossing(o, d, t1, plane, spacing, bmin):
    """Ray parameter of the nearest node-plane crossing ahead (at most ``t1``); advances ``plane``.

    ``plane[a]`` is the index of the next node plane the ray meets along axis ``a``.
    """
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
    return t_next


@njit(cache=True)
def render_pixel(o, d, data, cubic, spacing, bmin, bmax, clip, scale, offset, step, colors, extinction,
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
    t0, t1 = clip_interval(o, d, clip, t0, t1)
    acc = np.zeros(4)
    acc[3] = 1.0
    if t1 > t0:
        # Integer plane counters (not re-rounded positions) so that no crossing is found twice.
        plane = np.zeros(3, dtype=np.int64)
        for a in range(3):
            if d[a] != 0.0:
                plane[a] = next_plane(o, d, t0, spacing, bmin, a)
        t = t0
        xa = scalar_at(o, d, t, data, cubic, spacing, bmin, scale, offset)
        while t < t1 and acc[3] >= t_min:
            t_next = next_crossing(o, d, t1, plane, spacing, bmin)
            if t_next <= t:
                continue  # a plane at the current point (entry on a node plane)
            n_sub = max(1, int(math.ceil((t_next - t) / step)))
            ell = (t_next - t) / n_sub
            for j in range(1, n_sub + 1):
                xb = scalar_at(o, d, t + j * ell if j < n_sub else t_next, data, cubic, spacing, bmin,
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
def render_row(r, origins, directions, data, cubic, spacing, bmin, bmax, clip, scale, offset, step,
               colors, extinction, nodes, weights, phi_max, t_min, image):
    for c in range(origins.shape[1]):
        render_pixel(origins[r, c], directions[r, c], data, cubic, spacing, bmin, bmax, clip, scale, offset,
                     step, colors, extinction, nodes, weights, phi_max, t_min, image[r, c])


@njit(cache=True, parallel=True)
def render_parallel(origins, directions, data, cubic, spacing, bmin, bmax, clip, scale, offset, step,
                    colors, extinction, nodes, weights, phi_max, t_min, image):
    """Fill ``image (H, W, 4)``; rows in parallel, each row written by one thread."""
    for r in prange(origins.shape[0]):
        render_row(r, origins, directions, data, cubic, spacing, bmin, bmax, clip, scale, offset, step,
                   colors, extinction, nodes, weights, phi_max, t_min, image)


@njit(cache=True)
def render_serial(origins, directions, data, cubic, spacing, bmin, bmax, clip, scale, offset, step,
                  colors, extinction, nodes, weights, phi_max, t_min, image):
    """The same as :func:`render_parallel`, one row after another (for testing)."""
    for r in range(origins.shape[0]):
        render_row(r, origins, directions, data, cubic, spacing, bmin, bmax, clip, scale, offset, step,
                   colors, extinction, nodes, weights, phi_max, t_min, image)


@njit(cache=True, parallel=True)
def max_scalar_parallel(origins, directions, data, spacing, bmin, bmax, clip, scale, offset, step,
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
            t0, t1 = clip_interval(o, d, clip, t0, t1)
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


# -- local illumination (slicer.model.lighting; docs/lighting.md) -------------------------------
# The emission-absorption source becomes tau (c f + s): f = k_a + k_d |N.L| scales the TF
# colour, s = k_s |N.H|^shininess is white.  f and s are evaluated exactly at sub-step ends
# and taken linear in between, so they converge with the scalar as the step is halved.


@njit(cache=True)
def shade_at(o, d, t, data, cubic, grad, spacing, bmin, light, ka, kd, ks, shininess, g_floor):
    """Lighting factors ``(f, s)`` at ``o + t d``: from the trilinear node gradient ``grad``,
    or (``cubic``) central differences one node apart of the B-spline of the coefficients
    ``data`` (the shader's ``cubic_gradient``; each end clamped to the box)."""
    fx = (o[0] + t * d[0] - bmin[0]) / spacing[0]
    fy = (o[1] + t * d[1] - bmin[1]) / spacing[1]
    fz = (o[2] + t * d[2] - bmin[2]) / spacing[2]
    if cubic:
        gx = (cubic_bspline(data, fx + 1.0, fy, fz) - cubic_bspline(data, fx - 1.0, fy, fz)) / (2.0 * spacing[0])
        gy = (cubic_bspline(data, fx, fy + 1.0, fz) - cubic_bspline(data, fx, fy - 1.0, fz)) / (2.0 * spacing[1])
        gz = (cubic_bspline(data, fx, fy, fz + 1.0) - cubic_bspline(data, fx, fy, fz - 1.0)) / (2.0 * spacing[2])
    else:
        gx = trilinear(grad[:, :, :, 0], fx, fy, fz)
        gy = trilinear(grad[:, :, :, 1], fx, fy, fz)
        gz = trilinear(grad[:, :, :, 2], fx, fy, fz)
    inv = 1.0 / max(math.sqrt(gx * gx + gy * gy + gz * gz), g_floor)
    nx, ny, nz = gx * inv, gy * inv, gz * inv
    # Half vector of the light and the direction towards the eye (-d).
    hx, hy, hz = light[0] - d[0], light[1] - d[1], light[2] - d[2]
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    if hn == 0.0:
        hx, hy, hz, hn = light[0], light[1], light[2], 1.0
    n_dot_l = abs(nx * light[0] + ny * light[1] + nz * light[2])
    n_dot_h = abs(nx * hx + ny * hy + nz * hz) / hn
    return ka + kd * n_dot_l, ks * n_dot_h ** shininess


@njit(cache=True)
def lit_piece(acc, ell, tau0, tau1, c0, c1, f0, f1, s0, s1, nodes, weights, phi_max):
    """Composite a piece with τ, colour ``c`` (3,), ``f`` and ``s`` all linear into ``acc``.

    Direct Gauss-Legendre quadrature of ``ell ∫ τ (c f + s) e^{-Φ} du`` on parts of
    optical depth at most ``phi_max`` (the integrand is a cubic times a smooth
    exponential there, so the rule is exact to round-off); alpha is closed form.
    """
    phi = 0.5 * ell * (tau0 + tau1)
    m = 1
    if phi > phi_max:
        m = int(math.ceil(phi / phi_max))
    inv = 1.0 / m
    part = ell * inv
    for j in range(m):
        ua = j * inv
        ta = tau0 + (tau1 - tau0) * ua
        tb = tau0 + (tau1 - tau0) * (ua + inv)
        cr = 0.0
        cg = 0.0
        cb = 0.0
        for k in range(nodes.shape[0]):
            v = nodes[k]
            u = ua + inv * v                      # position in the whole piece
            tau = ta + (tb - ta) * v
            w = weights[k] * part * tau * math.exp(-part * (ta * v + 0.5 * (tb - ta) * v * v))
            f = f0 + (f1 - f0) * u
            s = s0 + (s1 - s0) * u
            cr += w * ((c0[0] + (c1[0] - c0[0]) * u) * f + s)
            cg += w * ((c0[1] + (c1[1] - c0[1]) * u) * f + s)
            cb += w * ((c0[2] + (c1[2] - c0[2]) * u) * f + s)
        alpha = -math.expm1(-0.5 * part * (ta + tb))
        t = acc[3]
        acc[0] += t * cr
        acc[1] += t * cg
        acc[2] += t * cb
        acc[3] = t * (1.0 - alpha)


@njit(cache=True)
def lit_substep(acc, ell, xa, xb, fa, fb, sa, sb, colors, extinction, nodes, weights, phi_max):
    """:func:`composite_substep` with lighting factors running linearly ``fa -> fb``, ``sa -> sb``."""
    n = extinction.shape[0]
    c0 = np.empty(3)
    c1 = np.empty(3)
    if xa == xb:
        tau, r, g, b = tf_at(xa, colors, extinction)
        c0[0], c0[1], c0[2] = r, g, b
        lit_piece(acc, ell, tau, tau, c0, c0, fa, fb, sa, sb, nodes, weights, phi_max)
        return
    span = xb - xa
    direction = 1.0 if span > 0 else -1.0
    x = xa
    while True:
        nxt = next_breakpoint(x, xb, direction, n)
        tau0, r0, g0, b0 = tf_at(x, colors, extinction)
        tau1, r1, g1, b1 = tf_at(nxt, colors, extinction)
        c0[0], c0[1], c0[2] = r0, g0, b0
        c1[0], c1[1], c1[2] = r1, g1, b1
        ua = (x - xa) / span
        ub = (nxt - xa) / span
        lit_piece(acc, ell * (ub - ua), tau0, tau1, c0, c1, fa + (fb - fa) * ua, fa + (fb - fa) * ub,
                  sa + (sb - sa) * ua, sa + (sb - sa) * ub, nodes, weights, phi_max)
        if nxt == xb:
            return
        x = nxt


@njit(cache=True)
def render_pixel_lit(o, d, data, cubic, grad, spacing, bmin, bmax, clip, scale, offset, step, colors, extinction,
                     light, shade, nodes, weights, phi_max, t_min, out):
    """:func:`render_pixel` with Blinn-Phong; ``shade = [k_a, k_d, k_s, shininess, g_floor]``."""
    t0, t1 = ray_box(o, d, bmin, bmax)
    t0, t1 = clip_interval(o, d, clip, t0, t1)
    acc = np.zeros(4)
    acc[3] = 1.0
    ka, kd, ks, shin, g_floor = shade[0], shade[1], shade[2], shade[3], shade[4]
    if t1 > t0:
        plane = np.zeros(3, dtype=np.int64)
        for a in range(3):
            if d[a] != 0.0:
                plane[a] = next_plane(o, d, t0, spacing, bmin, a)
        t = t0
        xa = scalar_at(o, d, t, data, cubic, spacing, bmin, scale, offset)
        fa, sa = shade_at(o, d, t, data, cubic, grad, spacing, bmin, light, ka, kd, ks, shin, g_floor)
        while t < t1 and acc[3] >= t_min:
            t_next = next_crossing(o, d, t1, plane, spacing, bmin)
            if t_next <= t:
                continue
            n_sub = max(1, int(math.ceil((t_next - t) / step)))
            ell = (t_next - t) / n_sub
            for j in range(1, n_sub + 1):
                tb = t + j * ell if j < n_sub else t_next
                xb = scalar_at(o, d, tb, data, cubic, spacing, bmin, scale, offset)
                fb, sb = shade_at(o, d, tb, data, cubic, grad, spacing, bmin, light, ka, kd, ks, shin, g_floor)
                lit_substep(acc, ell, xa, xb, fa, fb, sa, sb, colors, extinction, nodes, weights,
                            phi_max)
                xa, fa, sa = xb, fb, sb
                if acc[3] < t_min:
                    break
            t = t_next
    out[0] = acc[0]
    out[1] = acc[1]
    out[2] = acc[2]
    out[3] = 1.0 - acc[3]


@njit(cache=True, parallel=True)
def render_lit_parallel(origins, directions, data, cubic, grad, spacing, bmin, bmax, clip, scale, offset, step,
                        colors, extinction, light, shade, nodes, weights, phi_max, t_min, image):
    """Shaded twin of :func:`render_parallel`; rows in parallel, each written by one thread."""
    for r in prange(origins.shape[0]):
        for c in range(origins.shape[1]):
            render_pixel_lit(origins[r, c], directions[r, c], data, cubic, grad, spacing, bmin, bmax, clip, scale,
                             offset, step, colors, extinction, light, shade, nodes, weights, phi_max,
                             t_min, image[r, c])


@njit(cache=True)
def render_lit_serial(origins, directions, data, cubic, grad, spacing, bmin, bmax, clip, scale, offset, step,
                      colors, extinction, light, shade, nodes, weights, phi_max, t_min, image):
    """The same as :func:`render_lit_parallel`, one row after another (for testing)."""
    for r in range(origins.shape[0]):
        for c in range(origins.shape[1]):
            render_pixel_lit(origins[r, c], directions[r, c], data, cubic, grad, spacing, bmin, bmax, clip, scale,
                             offset, step, colors, extinction, light, shade, nodes, weights, phi_max,
                             t_min, image[r, c])


# -- isosurfaces (compositing "iso"; docs/isosurfaces.md) ----------------------------------
# Ground truth of the surfaces themselves: where the trilinear field (not a slab's linear
# interpolation) crosses each value, found by marching sub-steps inside each cell and
# bisecting; each hit is shaded with the trilinear node gradient and the hits are
# composited front to back.


@njit(cache=True)
def raw_at(o, d, t, data, spacing, bmin):
    """The trilinear raw scalar at ``o + t d``."""
    return trilinear(data, (o[0] + t * d[0] - bmin[0]) / spacing[0],
                     (o[1] + t * d[1] - bmin[1]) / spacing[1],
                     (o[2] + t * d[2] - bmin[2]) / spacing[2])


@njit(cache=True)
def bisect_crossing(o, d, ta, tb, va, level, data, spacing, bmin, iterations):
    """Ray parameter in ``[ta, tb]`` where the field passes ``level`` (side ``v >= level`` changes)."""
    above_a = va >= level
    for _ in range(iterations):
        tm = 0.5 * (ta + tb)
        if (raw_at(o, d, tm, data, spacing, bmin) >= level) == above_a:
            ta = tm
        else:
            tb = tm
    return 0.5 * (ta + tb)


@njit(cache=True)
def iso_substep(o, d, ta, tb, va, vb, levels, colors, grad, spacing, bmin, data, light, shade,
                iterations, acc, hit):
    """Composite the hits of the sub-step ``[ta, tb]`` (end values ``va``, ``vb``) into ``acc``.

    ``acc = [R, G, B, transmittance]``; ``hit[0]`` becomes the first hit's ray parameter
    (it starts as NaN).  Hits inside the sub-step are composited in order of position.
    """
    k = levels.shape[0]
    ts = np.empty(k)
    idx = np.empty(k, dtype=np.int64)
    m = 0
    for i in range(k):
        if (va >= levels[i]) != (vb >= levels[i]):
            t = bisect_crossing(o, d, ta, tb, va, levels[i], data, spacing, bmin, iterations)
            j = m                      # insertion sort by position
            while j > 0 and ts[j - 1] > t:
                ts[j] = ts[j - 1]
                idx[j] = idx[j - 1]
                j -= 1
            ts[j] = t
            idx[j] = i
            m += 1
    for j in range(m):
        i = idx[j]
        f, s = shade_at(o, d, ts[j], data, False, grad, spacing, bmin, light, shade[0], shade[1],
                        shade[2], shade[3], shade[4])
        a = colors[i, 3]
        for c in range(3):
            acc[c] += acc[3] * a * (colors[i, c] * f + s)
        acc[3] *= 1.0 - a
        if math.isnan(hit[0]):
            hit[0] = ts[j]


@njit(cache=True)
def iso_pixel(o, d, data, grad, spacing, bmin, bmax, clip, levels, colors, light, shade, step,
              iterations, t_min, out, hit):
    """One ray's surfaces into ``out = [R, G, B, A]`` (premultiplied); ``hit[0]``: first hit or NaN.

    The ray's chord through the visible region is cut at node planes and into sub-steps of
    at most ``step``; a value crossed an even number of times within one sub-step is missed
    (a sliver thinner than ``step``).
    """
    t0, t1 = ray_box(o, d, bmin, bmax)
    t0, t1 = clip_interval(o, d, clip, t0, t1)
    acc = np.zeros(4)
    acc[3] = 1.0
    hit[0] = np.nan
    if t1 > t0:
        plane = np.zeros(3, dtype=np.int64)
        for a in range(3):
            if d[a] != 0.0:
                plane[a] = next_plane(o, d, t0, spacing, bmin, a)
        t = t0
        va = raw_at(o, d, t, data, spacing, bmin)
        while t < t1 and acc[3] >= t_min:
            t_next = next_crossing(o, d, t1, plane, spacing, bmin)
            if t_next <= t:
                continue
            n_sub = max(1, int(math.ceil((t_next - t) / step)))
            ell = (t_next - t) / n_sub
            for j in range(1, n_sub + 1):
                ta = t + (j - 1) * ell
                tb = t + j * ell if j < n_sub else t_next
                vb = raw_at(o, d, tb, data, spacing, bmin)
                iso_substep(o, d, ta, tb, va, vb, levels, colors, grad, spacing, bmin, data, light,
                            shade, iterations, acc, hit)
                va = vb
                if acc[3] < t_min:
                    break
            t = t_next
    out[0] = acc[0]
    out[1] = acc[1]
    out[2] = acc[2]
    out[3] = 1.0 - acc[3]


@njit(cache=True, parallel=True)
def iso_parallel(origins, directions, data, grad, spacing, bmin, bmax, clip, levels, colors, light,
                 shade, step, iterations, t_min, image, hits):
    """Fill ``image (H, W, 4)`` and ``hits (H, W)``; rows in parallel, each written by one thread."""
    for r in prange(origins.shape[0]):
        for c in range(origins.shape[1]):
            iso_pixel(origins[r, c], directions[r, c], data, grad, spacing, bmin, bmax, clip, levels,
                      colors, light, shade, step, iterations, t_min, image[r, c], hits[r, c:c + 1])
