"""Reconstruction filters (``Sampling.filter``): accuracy, terracing on the anisotropic MRI, cost.

``python3 -m benchmarks.bench_filter [--quick] [--images DIR] [JSON]``.  Side by side in one
run on one context:

* ``analytic``: a sum of Gaussians (smooth, known everywhere) sampled on a coarse
  anisotropic grid (1 x 1 x 3 mm), rendered by the GL renderer with each filter, against
  the CPU render of the *analytic field itself* (the field sampled at 0.5 mm, cubic
  interpolation: its own error is estimated as 1/15 of its difference to a 1 mm render,
  cubic interpolation converging at 4th order).  Also the CPU reference of the coarse grid with each filter (the filter's
  ground truth): ``gl_vs_same_filter`` is what the slab scheme leaves (slabs cut at node
  planes, linear between the cuts), ``filter_vs_field`` what the reconstruction leaves.
* ``terracing``: ``mri_t1_small`` (128 x 128 x 62, 2 x 2 x 3 mm) lit with an opaque
  surface TF, anterior view at 20 deg elevation, zoom 2 (z runs up the image), and unlit with the
  ``mri-t1`` preset.  Measure: ``hp_z`` = RMS over covered pixels of the luminance minus its
  Gaussian low-pass along image columns (sigma = the slice spacing in pixels), the
  energy at the terraces' scale and finer along z; ``hp_x``, the same along rows (the
  2 mm in-plane axis), as a control; ``slice_locked``, the Fourier amplitude of the
  luminance at exactly the slice frequency along z (:func:`benchmarks.metrics.ring_amplitude`),
  the coherent part of the terraces.  Rates 1 and 4, jitter off and on.
* ``cost``: median frame wall time (read-back included), linear and cubic interleaved,
  512^2, the MRI, rate 1, unlit and lit.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import numpy as np
from PIL import Image

from benchmarks import metrics
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import FILTERS, Classification, Sampling
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer
from slicer.model.volume import Volume
from slicer.io.readers import load_volume

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "filter.json"
MRI = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mri_t1_small.nii.gz"
TABLE_N = 256
#: Gaussians: centre (mm, box frame), sigma (mm), amplitude.
BLOBS = ((-6.0, 3.0, -4.0, 5.0, 0.55), (7.0, -5.0, 6.0, 4.0, 0.45), (0.0, 6.0, 9.0, 3.5, 0.35),
         (-4.0, -7.0, 3.0, 6.0, 0.30))
EXTENT = (40.0, 40.0, 42.0)
SURFACE = TransferFunction([0, 60, 90, 255], [[1.0, 0.8, 0.7]] * 4, [0.0, 0.0, 2.0, 2.0],
                           name="mri-surface")


def field_tf():
    return TransferFunction([0.0, 0.25, 0.45, 0.6, 1.0],
                            [[0.9, 0.3, 0.1], [0.9, 0.6, 0.2], [0.3, 0.8, 0.4], [0.2, 0.4, 1.0],
                             [1.0, 1.0, 1.0]],
                            [0.0, 0.4, 0.05, 0.6, 1.0], name="field")


def gaussians(spacing, extent=EXTENT):
    """The analytic field on the grid of ``spacing`` (mm) over ``extent``, a float32 Volume."""
    n = [int(round(e / s)) + 1 for e, s in zip(extent, spacing)]
    assert all(abs((k - 1) * s - e) < 1e-9 for k, s, e in zip(n, spacing, extent)), "spacing must divide the extent"
    axes = [np.linspace(-e / 2, e / 2, k) for e, k in zip(extent, n)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    v = np.zeros_like(x)
    for cx, cy, cz, sigma, amp in BLOBS:
        v += amp * np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (2 * sigma ** 2))
    return Volume(v.astype(np.float32), spacing=spacing, name=f"gaussians {spacing}")


def _errors(img, ref):
    return {"psnr": metrics.psnr(img, ref), "max": metrics.max_abs(img, ref),
            "rmse": metrics.rmse(img, ref)}


def analytic(renderer, quick):
    size = 48 if quick else 96
    coarse = gaussians((1.0, 1.0, 3.0))
    cam = Camera.fit(coarse.extent, width=size, height=size, azimuth=30, elevation=25)
    tf = field_tf()
    t0 = time.perf_counter()
    truth, info = render_reference(gaussians((0.5, 0.5, 0.5)), cam, tf, table_size=TABLE_N,
                                   filter="cubic", tol=2e-4)
    coarser, _ = render_reference(gaussians((1.0, 1.0, 1.0)), cam, tf, table_size=TABLE_N,
                                  filter="cubic", tol=2e-4)
    res = {"grid": "1 x 1 x 3 mm, " + "x".join(map(str, coarse.shape_xyz)), "image": [size, size],
           "truth": "0.5 mm cubic CPU render of the same field",
           "truth_error_estimate": metrics.max_abs(truth, coarser) / (2 ** 4 - 1),
           "truth_converged": info["converged"], "truth_s": time.perf_counter() - t0, "rows": []}
    for filt in FILTERS:
        same, _ = render_reference(coarse, cam, tf, table_size=TABLE_N, filter=filt, tol=2e-4)
        row = {"filter": filt, "filter_vs_field": _errors(same, truth), "gl": []}
        for rate in (1, 2, 4):
            for split in ("none", "nodes"):
                img = renderer.render(coarse, cam, Classification(tf=tf, table_size=TABLE_N),
                                      Sampling(rate=rate, split=split, filter=filt)).image
                row["gl"].append({"rate": rate, "split": split, "vs_field": _errors(img, truth),
                                  "gl_vs_same_filter": _errors(img, same)})
        res["rows"].append(row)
    return res


def _lowpass(img, sigma, axis):
    """1D Gaussian low-pass of ``img`` along ``axis`` (edge-padded)."""
    r = int(math.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = [(0, 0)] * img.ndim
    pad[axis] = (r, r)
    p = np.pad(img, pad, mode="edge")
    return np.apply_along_axis(lambda v: np.convolve(v, k, mode="valid"), axis, p)


def terrace_measures(image, period_px):
    """``hp_z``, ``hp_x`` and ``slice_locked`` of an RGBA image (z up the image; see the module doc)."""
    lum = image[..., :3] @ np.array([0.2126, 0.7152, 0.0722]) + (1.0 - image[..., 3])
    covered = image[..., 3] > 0.5
    # Keep away from the silhouette: its own edge is not a terrace.
    inner = covered & np.roll(covered, 3, 0) & np.roll(covered, -3, 0) & \
        np.roll(covered, 3, 1) & np.roll(covered, -3, 1)
    sigma = period_px
    hp_z = lum - _lowpass(lum, sigma, 0)
    hp_x = lum - _lowpass(lum, sigma, 1)
    return {"hp_z": float(np.sqrt(np.mean(hp_z[inner] ** 2))),
            "hp_x": float(np.sqrt(np.mean(hp_x[inner] ** 2))),
            "slice_locked": metrics.ring_amplitude(lum, period_px=period_px, angle_deg=90.0, mask=inner)}


def terracing(renderer, quick, images=None):
    if not MRI.exists():
        return {"skipped": f"{MRI} not found"}
    vol = load_volume(str(MRI))
    size = 128 if quick else 256
    cam = Camera.fit(vol, view="anterior", width=size, height=size, elevation=20, zoom=2.0)
    period = vol.spacing[2] * math.cos(math.radians(20)) * size / cam.view_height
    res = {"volume": f"{MRI.name} {vol.shape_xyz} {tuple(vol.spacing)} mm", "image": [size, size],
           "slice_period_px": period, "rows": []}
    cases = {"lit surface": Classification(tf=SURFACE, lighting=Lighting()),
             "unlit mri-t1": Classification(tf="mri-t1")}
    shots = {}
    for name, cls in cases.items():
        for rate in ((1,) if quick else (1, 4)):
            for jitter in (False, True):
                for filt in FILTERS:
                    img = renderer.render(vol, cam, cls, Sampling(rate=rate, jitter=jitter, filter=filt)).image
                    res["rows"].append({"case": name, "rate": rate, "jitter": jitter, "filter": filt,
                                        **terrace_measures(img, period)})
                    if rate == 1 and not jitter:
                        shots[(name, filt)] = img
    if images is not None:
        save_pictures(shots, Path(images))
    return res


def save_pictures(shots, folder):
    """``filter_linear_vs_cubic.png`` (lit) and ``..._unlit.png``: linear | cubic | bspline."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, suffix in (("lit surface", ""), ("unlit mri-t1", "_unlit")):
        row = np.concatenate([shots[(name, f)] for f in FILTERS], axis=1)
        rgb = row[..., :3] + (1.0 - row[..., 3:4])            # over white
        srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.clip(rgb, 0, 1) ** (1 / 2.4) - 0.055)
        Image.fromarray(np.round(np.clip(srgb, 0, 1) * 255).astype(np.uint8)).save(
            folder / f"filter_linear_vs_cubic{suffix}.png")


def cost(renderer, quick):
    vol = load_volume(str(MRI)) if MRI.exists() else gaussians((1.0, 1.0, 3.0))
    size = 256 if quick else 512
    repeats = 3 if quick else 5
    cam = Camera.fit(vol, view="anterior", width=size, height=size, elevation=20)
    res = {"volume": vol.name, "image": [size, size], "repeats": repeats, "rows": []}
    for lit in (False, True):
        cls = Classification(tf=SURFACE, lighting=Lighting() if lit else None)
        for rate in (1,):
            runs = {f: [] for f in FILTERS}
            for f in FILTERS:           # warm: programs, textures, tables
                renderer.render(vol, cam, cls, Sampling(rate=rate, filter=f))
            for _ in range(repeats):    # interleaved, so drift and load hit all alike
                for f in FILTERS:
                    t0 = time.perf_counter()
                    renderer.render(vol, cam, cls, Sampling(rate=rate, filter=f))
                    runs[f].append(1e3 * (time.perf_counter() - t0))
            ms = {f: statistics.median(v) for f, v in runs.items()}
            res["rows"].append({"lit": lit, "rate": rate, **{f"{f}_ms": ms[f] for f in FILTERS},
                                "cubic_over_linear": ms["cubic"] / ms["linear"]})
    return res


def run(quick=False, images=None):
    with Renderer() as renderer:
        res = {"quick": quick, "device": renderer.ctx.info.get("GL_RENDERER", "?")}
        for name, fn in (("analytic", analytic), ("terracing", terracing), ("cost", cost)):
            t0 = time.perf_counter()
            res[name] = fn(renderer, quick, images) if name == "terracing" else fn(renderer, quick)
            res[name]["seconds"] = time.perf_counter() - t0
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="Reconstruction filter benchmark (linear, cubic, bspline).")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    parser.add_argument("--quick", action="store_true", help="small images, fewer cases")
    parser.add_argument("--images", metavar="DIR", help="write the MRI pictures there "
                        "(docs/images for the docs)")
    parser.add_argument("--only", choices=("analytic", "terracing", "cost"), help="run one part")
    args = parser.parse_args(argv)
    if args.only:
        with Renderer() as renderer:
            fn = {"analytic": analytic, "terracing": terracing, "cost": cost}[args.only]
            res = {args.only: fn(renderer, args.quick, args.images) if args.only == "terracing"
                   else fn(renderer, args.quick), "device": renderer.ctx.info.get("GL_RENDERER", "?")}
    else:
        res = run(args.quick, args.images)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
