"""Curvature correction folded into a per-view scalar volume (no extra fetch); round 7.

``python3 docs/experiments/curvature_per_view.py DATASET VIEW COUNTS [--taps N]``, e.g.
``python3 docs/experiments/curvature_per_view.py mri_t1_small oblique-30 48,64,80,96``
(a dataset and an orthographic view of the quality suite, ``benchmarks/suite.py``; needs
scipy and ``../shared/data``).  Prints PSNR against the suite's converged reference of the
original volume for plain pre-integration, Riemann, and plain pre-integration of the
corrected volume, one slab per fragment, 3D slicing, 96² (80² CT).

The linear ramp of a slab of length h misses the mean of the scalar along it by about
``-(h²/12) s''`` (the trapezoid error; ``s''`` the second derivative along the ray, for the
trilinear field its node-plane kinks and in-cell mixed terms: ``wᵀ H w / h²`` with ``w`` the
slab in voxel index units and ``H`` the finite-difference Hessian at the nodes).  Adding
``e = -(wᵀ H w)/12`` to every node shifts each slab's ramp by the mean of ``e`` at its ends, the
correction's expected value over where the kinks fall, with no fetch beyond the plain
scheme's.  ``--taps N`` (default 9) averages ``e`` along the ray over ±h with a tent (N
points), the weighting the trapezoid error has when a slab spans several voxels; ``--taps 1``
uses the local value.  The volume changes with the view and the slab length, so a renderer
would rebuild it per view; this script does it on the CPU, outside the timed frame.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import map_coordinates

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import quality, suite  # noqa: E402
from slicer.reference.rays import render_reference  # noqa: E402
from slicer.engine.renderer import Renderer, render  # noqa: E402
from slicer.model.volume import Volume  # noqa: E402

_PAIRS = ((0, 1), (0, 2), (1, 2))


def node_correction(data, w):
    """``-(wᵀ H w) / 12`` at every node; ``w`` (x, y, z) in voxels, ``data`` indexed [z, y, x]."""
    p = np.pad(np.asarray(data, np.float64), 1, mode="edge")

    def at(dx, dy, dz):
        nz, ny, nx = p.shape
        return p[1 + dz:nz - 1 + dz, 1 + dy:ny - 1 + dy, 1 + dx:nx - 1 + dx]

    unit = np.eye(3, dtype=int)
    c = at(0, 0, 0)
    pure = [at(*unit[k]) - 2 * c + at(*-unit[k]) for k in range(3)]
    mixed = [(at(*(unit[k] + unit[m])) - at(*(unit[k] - unit[m])) - at(*(unit[m] - unit[k]))
              + at(*-(unit[k] + unit[m]))) / 4 for k, m in _PAIRS]
    q = sum(w[k] ** 2 * pure[k] for k in range(3))
    q = q + 2 * sum(w[k] * w[m] * mixed[i] for i, (k, m) in enumerate(_PAIRS))
    return -q / 12.0


def along_ray(e, w, taps):
    """``e`` averaged along ``±w`` (voxels, x y z) with tent weights at ``taps`` points."""
    if taps <= 1:
        return e
    grid = np.indices(e.shape, dtype=np.float64)          # z, y, x
    out, total = np.zeros_like(e), 0.0
    for tau in np.linspace(-1.0, 1.0, taps)[1:-1]:          # the end points weigh 0
        weight = 1.0 - abs(tau)
        coords = [grid[0] + tau * w[2], grid[1] + tau * w[1], grid[2] + tau * w[0]]
        out += weight * map_coordinates(e, coords, order=1, mode="nearest")
        total += weight
    return out / total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("view")
    ap.add_argument("counts", help="slice counts, comma-separated")
    ap.add_argument("--tf", default="smooth")
    ap.add_argument("--taps", type=int, default=9)
    args = ap.parse_args(argv)
    vols, _ = suite.datasets(suite.config(False))
    vol, family = next(v for v in vols if v[0].name == args.dataset)
    tf = suite.transfer_functions(vol, family)[args.tf]
    camera = suite.make_camera(vol, args.view, suite.config(False).sizes[family])
    reference, info = render_reference(vol, camera, tf, table_size=256, tol=1e-4)
    opts = quality.render_options("preint-3d-plain", table_size=256, scalar_range=info["range"])
    riemann = quality.render_options("riemann-3d", table_size=256, scalar_range=info["range"])
    to_voxels = np.linalg.inv(vol.affine[:3, :3]) @ np.asarray(camera.view_direction, float)
    renderer = Renderer()
    print("slices  slab  plain  riemann  corrected   (PSNR dB)")
    for n in (int(c) for c in args.counts.split(",")):
        row = []
        for o in (opts, riemann):
            image = render(vol, camera, tf, **o, slices=n, slabs_per_fragment=1,
                           renderer=renderer).image
            row.append(quality.compare(image, reference)["psnr"])
        h = float(renderer.last_info["slab_spacing"])
        w = h * to_voxels
        data = np.asarray(vol.data, np.float64)
        corrected = Volume((data + along_ray(node_correction(data, w), w, args.taps))
                           .astype(np.float32), affine=vol.affine, name=vol.name + " corrected")
        image = render(corrected, camera, tf, **opts, slices=n, slabs_per_fragment=1,
                       renderer=renderer).image
        row.append(quality.compare(image, reference)["psnr"])
        print(f"{n:6d} {h:6.3f} {row[0]:6.2f} {row[1]:8.2f} {row[2]:10.2f}", flush=True)
    renderer.release()


if __name__ == "__main__":
    main()
