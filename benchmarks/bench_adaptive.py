"""Adaptive per-brick slab spacing: error against time, against uniform spacing.

``python3 -m benchmarks.bench_adaptive [JSON] [--image N] [--repeats N] [--bricks CELLS]
[--tolerances ...] [--rates ...] [--views ...] [--no-mri] [--quick]``.  One run, one context,
configurations interleaved frame by frame (fair under a shared machine's load):

* scenes: the CT phantom (:func:`slicer.io.synthetic.ct_head`, 256x256x110) with the ct-bone and
  ct-skin presets, and ``mri_t1_small`` of ``../shared/data`` (skipped when absent) with
  mri-t1; views "oblique-30" (orthographic) and "perspective" of :data:`benchmarks.suite.VIEWS`;
  256² by default.
* per scene: a converged reference (uniform bricked frame at 8x the rate, rate 8); uniform
  bricked frames (32-cell bricks, skipping) at rates 0.5, 1, 2; adaptive frames
  (``Sampling(adaptive=tol)``, ``adaptive_max=8``) at rates 1 and 2 and each tolerance.
  Per configuration: the median and the best of ``repeats`` frame wall times (read-back
  included, after a warm-up), the fragments shaded (samples-passed query in a separate frame),
  PSNR and max abs difference against the reference, and (adaptive) the bricks per slab
  multiple and the spacing rule's time.
* ``rule_ms``: the spacing rule for 4096 bricks (ranges cached, 3 multiples tried: 2, 4, 8),
  median of 50 calls.

Writes JSON (default ``benchmarks/results/adaptive.json``).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from benchmarks import metrics
from benchmarks.suite import VIEWS, data_dir
from preint import get_preset
from slicer.planning.adaptive import brick_steps
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling
from slicer.engine.renderer import Renderer
from slicer.io.readers import load_volume
from slicer.io.synthetic import ct_head

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "adaptive.json"


def _scenes(args):
    shape = (64, 64, 28) if args.quick else (256, 256, 110)
    head = ct_head(shape=shape)
    scenes = [(f"ct_head {shape[0]}x{shape[1]}x{shape[2]}", head, p) for p in ("ct-bone", "ct-skin")]
    path = data_dir() / "mri_t1_small.nii.gz"
    if not args.no_mri and not args.quick and path.exists():
        scenes.append(("mri_t1_small", load_volume(path), "mri-t1"))
    return scenes


def _configs(args):
    # Uniform frames at one slab per fragment, as adaptive ones draw: the ratios are the spacing's.
    out = {f"uniform rate {r:g}": (Sampling(bricks=args.bricks, rate=r, slabs_per_fragment=1), r)
           for r in args.rates}
    for rate in (1.0, 2.0):
        for tol in args.tolerances:
            out[f"adaptive {tol:g} rate {rate:g}"] = (Sampling(bricks=args.bricks, rate=rate, adaptive=tol), rate)
    return out


def _camera(volume, view, size):
    v = VIEWS[view]
    return Camera.fit(volume.extent, width=size, height=size, azimuth=v["azimuth"],
                      elevation=v["elevation"], projection=v["projection"], target=volume.center)


def _scene_rows(renderer, counter, volume, cam, cls, configs, repeats):
    ref = renderer.render(volume, cam, cls, Sampling(bricks=configs[next(iter(configs))][0].bricks,
                                                      rate=8.0)).image
    times = {name: [] for name in configs}
    frames = {name: renderer.render(volume, cam, cls, s) for name, (s, _) in configs.items()}  # warm-up
    for _ in range(repeats):
        for name, (s, _) in configs.items():
            t0 = time.perf_counter()
            frames[name] = renderer.render(volume, cam, cls, s)
            times[name].append(1e3 * (time.perf_counter() - t0))
    rows = []
    for name, (s, rate) in configs.items():
        frame = frames[name]
        b = frame.info.bricks
        rows.append(dict(config=name, rate=rate, adaptive=s.adaptive, frame_ms=statistics.median(times[name]),
                         best_ms=min(times[name]),
                         fragments=counter.render(volume, cam, cls, s).info.fragments,
                         psnr=metrics.psnr(frame.image, ref), max_abs=metrics.max_abs(frame.image, ref),
                         steps=None if b.steps is None else {str(k): v for k, v in b.steps.items()},
                         steps_ms=b.steps_ms, drawn=b.drawn, skipped=b.skipped))
    return rows


def rule_ms(calls=50):
    """Median ms of the spacing rule for 4096 bricks: 3 multiples tried (2, 4, 8), ranges given."""
    rng = np.random.default_rng(1)
    lo = rng.uniform(-1000, 2000, 4096)
    hi = lo + rng.exponential(200, 4096)
    samples = get_preset("ct-bone").sample(256)
    s = Sampling(bricks=32, adaptive=0.1)
    out = []
    for _ in range(calls):
        t0 = time.perf_counter()
        for _m in (2, 4, 8):
            brick_steps(lo, hi, (-1000.0, 2000.0), s, 0.9, samples=samples)
        out.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="?", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--image", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bricks", type=int, default=32)
    ap.add_argument("--tolerances", type=float, nargs="+", default=[0.02, 0.1, 0.5])
    ap.add_argument("--rates", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    ap.add_argument("--views", nargs="+", default=["oblique-30", "perspective"], choices=tuple(VIEWS))
    ap.add_argument("--no-mri", action="store_true")
    ap.add_argument("--quick", action="store_true", help="a 64x64x28 phantom at 64², one view")
    args = ap.parse_args(argv)
    if args.quick:
        args.image, args.views, args.repeats = 64, args.views[:1], 1
    configs = _configs(args)
    result = dict(image=args.image, bricks=args.bricks, repeats=args.repeats, reference="uniform bricked, rate 8",
                  load_before=os.getloadavg(), cases=[])
    with Renderer() as renderer, Renderer(ctx=renderer.ctx, count_fragments=True) as counter:
        for label, volume, preset in _scenes(args):
            cls = Classification(tf=get_preset(preset), table_size=256)
            for view in args.views:
                cam = _camera(volume, view, args.image)
                rows = _scene_rows(renderer, counter, volume, cam, cls, configs, args.repeats)
                result["cases"].append(dict(volume=label, preset=preset, view=view, rows=rows))
                for r in rows:
                    print(f"{label} {preset} {view} {r['config']:>22}: {r['frame_ms']:7.1f} ms "
                          f"(best {r['best_ms']:6.1f}) {r['fragments']:>9} frags  PSNR {r['psnr']:5.1f} dB  "
                          f"max {r['max_abs']:.3g}  steps {r['steps']}", flush=True)
    result["rule_ms_4096_bricks"] = rule_ms()
    result["load_after"] = os.getloadavg()
    print(f"spacing rule, 4096 bricks: {result['rule_ms_4096_bricks']:.3f} ms")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
