"""Shading and jittering: accuracy against the CPU reference, rings and noise, frame cost.

``python3 -m benchmarks.bench_lighting [--quick] [JSON]``.  Everything is measured side
by side in one run on one context:

* ``shaded``: Marschner-Lobb (41³; ``--quick`` 25³) at azimuth 30°, elevation 20°,
  orthographic, 128² (``--quick`` 64²), a smooth TF, Blinn-Phong with a world-space
  light.  Per method and slice count: RMSE, max error and PSNR of the shaded render
  against the shaded CPU reference (:func:`slicer.reference.render_reference` with the
  same lighting, tol 2e-4: error left ~7e-5), and the same for the unshaded render against the unshaded
  reference, so the cost of shading in accuracy is visible.
* ``wood_grain``: :func:`benchmarks.quality.wood_grain_case` against its CPU reference:
  per method, slice count and jitter on/off, the ring amplitude
  (:func:`benchmarks.metrics.ring_amplitude`, alpha error) and the noise (RMS of the
  error about its column means: the rings are vertical, so what varies down a column
  is not a ring), plus the RMSE.
* ``cost``: median frame wall time (read-back included) unshaded, shaded and jittered
  at 128 slices, and the back-weighted table's bake time (256² x 32 lengths).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from benchmarks import metrics
from benchmarks.quality import wood_grain_case
from preint.table import bake_arrays, bake_lit_arrays
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import marschner_lobb

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "lighting.json"
LIGHT = Lighting(ambient=0.2, diffuse=0.7, specular=0.4, shininess=16.0, light=("world", (1.0, 2.0, 3.0)))
TABLE_N = 128


def smooth_tf():
    return TransferFunction([0.0, 0.3, 0.5, 0.7, 1.0],
                            [[0.9, 0.3, 0.1], [0.9, 0.6, 0.2], [0.3, 0.8, 0.4], [0.2, 0.4, 1.0],
                             [1.0, 1.0, 1.0]],
                            [0.0, 2.0, 0.5, 4.0, 8.0], name="smooth")


def _errors(img, ref):
    return {"rmse": metrics.rmse(img, ref), "max": metrics.max_abs(img, ref),
            "psnr": metrics.psnr(img, ref)}


def _median_ms(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def run(quick: bool = False) -> dict:
    n, size = (25, 64) if quick else (41, 128)
    slice_counts = (32, 128) if quick else (32, 64, 128, 256, 512)
    wood_slices = (16, 32) if quick else (16, 32, 64)
    vol = marschner_lobb(n)
    tf = smooth_tf()
    cam = Camera.fit(vol.extent, width=size, height=size, azimuth=30, elevation=20)
    res = {"quick": quick, "volume": f"marschner_lobb {n}^3", "image": [size, size],
           "table_size": TABLE_N, "lighting": LIGHT.__dict__ | {"light": list(LIGHT.light)}}
    t0 = time.perf_counter()
    ref_lit, info_lit = render_reference(vol, cam, tf, table_size=TABLE_N, tol=2e-4, lighting=LIGHT)
    ref_plain, info_plain = render_reference(vol, cam, tf, table_size=TABLE_N, tol=2e-4)
    res["reference"] = {"seconds": time.perf_counter() - t0, "converged": info_lit["converged"]
                        and info_plain["converged"], "step": info_lit["step"]}
    rows = []
    with Renderer() as r:
        for method in ("preint", "riemann"):
            for slices in slice_counts:
                lit = render(vol, cam, tf, method=method, slices=slices, table_size=TABLE_N,
                               lighting=LIGHT, renderer=r).image
                plain = render(vol, cam, tf, method=method, slices=slices, table_size=TABLE_N, renderer=r).image
                rows.append({"method": method, "slices": slices, "shaded": _errors(lit, ref_lit),
                             "unshaded": _errors(plain, ref_plain)})
        res["shaded"] = rows

        wvol, wtf, wcam, ring = wood_grain_case(size=96 if quick else 128)
        wref, _ = render_reference(wvol, wcam, wtf, table_size=256, tol=1e-4)
        wrows = []
        for method in ("riemann", "preint"):
            for slices in wood_slices:
                for jitter in (False, True):
                    img = render(wvol, wcam, wtf, method=method, slices=slices, jitter=jitter, seed=1, renderer=r).image
                    err = metrics.error_field(img, wref)
                    period = ring(method, r.last_info)["period_px"]
                    wrows.append({
                        "method": method, "slices": slices, "jitter": jitter, "period_px": period,
                        "ring_amplitude": metrics.ring_amplitude(err, period_px=period),
                        "noise": float(np.sqrt(np.mean((err - err.mean(axis=0, keepdims=True)) ** 2))),
                        "rmse": metrics.rmse(img, wref)})
        res["wood_grain"] = wrows

        repeats = 3 if quick else 7
        cost = {}
        for name, opts in (("unshaded", {}), ("shaded", {"lighting": LIGHT}),
                           ("jittered", {"jitter": True}), ("shaded_jittered", {"lighting": LIGHT, "jitter": True})):
            for method in ("preint", "riemann"):
                cost[f"{method}_{name}_ms"] = _median_ms(
                    lambda: render(vol, cam, tf, method=method, slices=128, table_size=TABLE_N, **opts, renderer=r).image,
                    repeats)
        res["cost"] = cost
    colors, tau = tf.sample(256)
    lengths = np.linspace(0.05, 1.0, 32)
    bake_lit_arrays(colors[:4], tau[:4], lengths=lengths[:2])        # compile outside the timing
    bake_arrays(colors[:4], tau[:4], lengths=lengths[:2])
    res["cost"]["bake_main_ms"] = _median_ms(lambda: bake_arrays(colors, tau, lengths=lengths), 3)
    # Main and back-weighted tables in one pass: what a lit frame bakes.
    res["cost"]["bake_lit_ms"] = _median_ms(lambda: bake_lit_arrays(colors, tau, lengths=lengths), 3)
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="Shading and jittering benchmark.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON),
                        help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="smaller volume and images, fewer counts")
    args = parser.parse_args(argv)
    res = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{res['volume']} at {res['image']}, reference {res['reference']['seconds']:.1f} s")
    for row in res["shaded"]:
        s, u = row["shaded"], row["unshaded"]
        print(f"{row['method']:8s} {row['slices']:4d} slices: shaded rmse {s['rmse']:.2e} max {s['max']:.2e} "
              f"psnr {s['psnr']:.1f} | unshaded rmse {u['rmse']:.2e} max {u['max']:.2e} psnr {u['psnr']:.1f}")
    for row in res["wood_grain"]:
        print(f"wood grain {row['method']:8s} {row['slices']:3d} slices jitter {row['jitter']!s:5s}: "
              f"rings {row['ring_amplitude']:.2e} noise {row['noise']:.2e} rmse {row['rmse']:.2e}")
    print("cost " + ", ".join(f"{k} {v:.1f}" for k, v in res["cost"].items()))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
