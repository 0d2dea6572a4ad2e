"""Slabs pre-integrated along a quadratic through three samples (CPU emulation); round 8.

``python3 docs/experiments/quadratic_slabs.py DATASET VIEW COUNTS [--tf smooth] [--target 40]``, e.g.
``python3 docs/experiments/quadratic_slabs.py mri_t1_small oblique-30 48,64,80,96`` (a dataset
and an orthographic view of the quality suite, ``benchmarks/suite.py``; needs ``../shared/data``).

Every pixel ray of the suite's camera is cut at the same view-aligned planes (``COUNTS`` planes
over the box's depth) and at its entry and exit; the trilinear scalar is sampled there.  Four
ideal schemes (exact integrals, no table) are compared with the suite's converged reference:

* ``riemann``: each plane's sample held constant over one spacing (what the GL Riemann does);
* ``linear``: plain pre-integration, the scalar linear between consecutive samples;
* ``quadratic``: pairs of consecutive slabs integrated along the parabola through their three
  samples (Simpson's model of the scalar: unbiased for a node-plane kink wherever it falls,
  where the linear ramp overestimates the kink's area by half on average);
* ``shifted``: the linear ramp with each sample shifted by ``-(second difference)/12`` of its
  neighbours (the trapezoid's mean error; no extra sample).

A quadratic slab pair would cost one table fetch per two samples in a renderer (a table indexed
by the three samples at a fixed length), so its cost per sample is between Riemann's and
plain pre-integration's; this measures whether its accuracy would pay for it.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from numba import njit, prange

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import quality, suite  # noqa: E402
from preint.quadrature import gauss_legendre01  # noqa: E402
from slicer.reference import rays as ref  # noqa: E402
from slicer.reference import kernels as k  # noqa: E402

SCHEMES = ("riemann", "linear", "quadratic", "shifted")
PARABOLA_PIECES = 16


@njit(cache=True)
def _samples(o, d, t0, t1, planes, data, spacing, bmin, scale, offset):
    """Knots (entry, the planes strictly inside, exit) and the TF coordinate there."""
    ts = [t0]
    for p in planes:
        if t0 < p < t1:
            ts.append(p)
    ts.append(t1)
    t = np.array(ts)
    x = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        x[i] = k.scalar_at(o, d, t[i], data, False, spacing, bmin, scale, offset)
    return t, x


@njit(cache=True)
def _parabola(acc, t, x, i, colors, extinction, nodes, weights):
    """Composite knots i..i+2 along the parabola through their samples."""
    a, b = t[i + 1] - t[i], t[i + 2] - t[i + 1]
    total = a + b
    prev = x[i]
    for j in range(1, PARABOLA_PIECES + 1):
        u = total * j / PARABOLA_PIECES
        # Lagrange through (0, x0), (a, x1), (a + b, x2).
        val = (x[i] * (u - a) * (u - total) / (a * total)
               - x[i + 1] * u * (u - total) / (a * b)
               + x[i + 2] * u * (u - a) / (total * b))
        k.composite_substep(acc, total / PARABOLA_PIECES, prev, val, colors, extinction, nodes, weights,
                            0.25)
        prev = val


@njit(cache=True)
def _pixel(o, d, planes, h, scheme, coef, data, spacing, bmin, bmax, scale, offset, colors, extinction,
           nodes, weights, out):
    t0, t1 = k.ray_box(o, d, bmin, bmax)
    acc = np.zeros(4)
    acc[3] = 1.0
    if t1 > t0:
        t, x = _samples(o, d, t0, t1, planes, data, spacing, bmin, scale, offset)
        m = t.shape[0]
        if scheme == 0:
            for i in range(1, m - 1):
                k.composite_substep(acc, h, x[i], x[i], colors, extinction, nodes, weights, 0.25)
        elif scheme == 1 or scheme == 3:
            y = x.copy()
            if scheme == 3:
                for i in range(1, m - 1):
                    y[i] = x[i] - coef * (x[i - 1] - 2.0 * x[i] + x[i + 1])
            for i in range(m - 1):
                k.composite_substep(acc, t[i + 1] - t[i], y[i], y[i + 1], colors, extinction, nodes,
                                    weights, 0.25)
        else:
            i = 0
            while i + 2 < m:
                _parabola(acc, t, x, i, colors, extinction, nodes, weights)
                i += 2
            if i + 1 < m:
                k.composite_substep(acc, t[i + 1] - t[i], x[i], x[i + 1], colors, extinction, nodes,
                                    weights, 0.25)
    out[0], out[1], out[2], out[3] = acc[0], acc[1], acc[2], 1.0 - acc[3]


@njit(cache=True, parallel=True)
def _image(origins, directions, planes, h, scheme, coef, data, spacing, bmin, bmax, scale, offset, colors,
           extinction, nodes, weights, image):
    for r in prange(origins.shape[0]):
        for c in range(origins.shape[1]):
            _pixel(origins[r, c], directions[r, c], planes, h, scheme, coef, data, spacing, bmin, bmax,
                   scale, offset, colors, extinction, nodes, weights, image[r, c])


def render(vol, camera, tf, lo, hi, count, scheme, table_size=256, coef=1.0 / 12.0):
    data, spacing, bmin, bmax = ref._volume_arrays(vol)
    origins, directions = ref._box_rays(ref._BoxFrame(vol), camera)
    d = directions[0, 0]
    corners = np.array([[x, y, z] for x in (bmin[0], bmax[0]) for y in (bmin[1], bmax[1])
                        for z in (bmin[2], bmax[2])])
    # Ray parameter of each corner's depth, measured from the rays' common origin plane.
    depth = (corners - origins[0, 0]) @ d
    h = (depth.max() - depth.min()) / count
    planes = depth.min() + h * (np.arange(count) + 0.5)
    colors, extinction = ref._sampled_tf(tf, table_size)
    scale = (table_size - 1) / (hi - lo)
    nodes, weights = gauss_legendre01(ref.GAUSS_NODES)
    image = np.zeros((camera.height, camera.width, 4))
    _image(origins, directions, planes, h, SCHEMES.index(scheme), coef, data.astype(np.float64), spacing,
           bmin, bmax, scale, -lo * scale, colors, extinction, nodes, weights, image)
    return image


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("view")
    ap.add_argument("counts", help="plane counts, comma-separated")
    ap.add_argument("--tf", default="smooth")
    ap.add_argument("--target", type=float, default=40.0, help="PSNR target, dB (default 40)")
    args = ap.parse_args(argv)
    vols, _ = suite.datasets(suite.config(False))
    vol, family = next(v for v in vols if v[0].name == args.dataset)
    tf = suite.transfer_functions(vol, family)[args.tf]
    camera = suite.make_camera(vol, args.view, suite.config(False).sizes[family])
    reference, info = ref.render_reference(vol, camera, tf, table_size=256, tol=1e-4)
    lo, hi = info["range"]
    counts = [int(c) for c in args.counts.split(",")]
    print("planes  " + "  ".join(f"{s:>9s}" for s in SCHEMES) + "   (PSNR dB)")
    rows = []
    for n in counts:
        rows.append([quality.compare(render(vol, camera, tf, lo, hi, n, s), reference)["psnr"]
                     for s in SCHEMES])
        print(f"{n:6d}  " + "  ".join(f"{p:9.2f}" for p in rows[-1]), flush=True)
    need = [planes_for(counts, [r[i] for r in rows], args.target) for i in range(len(SCHEMES))]
    print(f"planes for {args.target:g} dB: " + ", ".join(f"{s} {n}" for s, n in zip(SCHEMES, need)))


def planes_for(counts, psnr, target):
    """Plane count where ``psnr`` first reaches ``target``, linear between the counts measured."""
    for i, (n, p) in enumerate(zip(counts, psnr)):
        if p >= target:
            if i == 0:
                return f"<= {n}"
            n0, p0 = counts[i - 1], psnr[i - 1]
            return f"{n0 + (target - p0) / (p - p0) * (n - n0):.0f}"
    return f"> {counts[-1]}"


if __name__ == "__main__":
    main()
