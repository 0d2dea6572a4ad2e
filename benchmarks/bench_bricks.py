"""Bricked rendering: frame time, shaded fragments and image difference against unbricked.

``python3 -m benchmarks.bench_bricks [--quick] [--shape NX NY NZ] [JSON]``.  One run, one
context, everything side by side:

* ``cases``: the CT phantom (:func:`slicer.synthetic.ct_head`, 256x256x110 by default)
  with the ct-bone, ct-skin and ct-soft-tissue presets, 3 views (orthographic front and
  oblique, perspective oblique), 512² (``--quick``: 48x48x28 at 128²), rate 1.  Per
  configuration (unbricked; bricked without skipping; bricked with skipping): the median
  frame wall time (read-back included; 3 frames after a warm-up), shaded fragments
  (a samples-passed query around the frame), bricks skipped, and the image's max abs
  difference to the unbricked frame.
* ``sweep``: brick edge 16, 32, 64, 128 with skipping on ct-bone, oblique view.
* ``skip_update_ms``: the emptiness test (prefix sum of the sampled extinction) for 4096
  bricks, median of 200 calls.

Not measured here (not built): early ray termination, adaptive spacing, streaming and
VTK's ray caster (see the issue-11 report).  Writes JSON (default
``benchmarks/results/bricks.json``) and a bar plot next to it.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from preint import get_preset
from slicer.bricks import empty_bricks
from slicer.camera import Camera
from slicer.options import Classification, Sampling
from slicer.renderer import Renderer
from slicer.synthetic import ct_head

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "bricks.json"
PRESETS = ("ct-bone", "ct-skin", "ct-soft-tissue")
VIEWS = {"front": dict(azimuth=0.0, elevation=0.0),
         "oblique": dict(azimuth=35.0, elevation=25.0),
         "perspective": dict(azimuth=-60.0, elevation=15.0, projection="perspective", fov=35.0)}


def _frame(renderer, vol, cam, cls, sampling, repeats):
    """``(median wall ms, shaded fragments, frame)`` of ``repeats`` frames after one warm-up."""
    renderer.render(vol, cam, cls, sampling)
    times = []
    for _ in range(repeats):
        with renderer.ctx:          # the query must be made and read with this context current
            query = renderer.ctx.query(samples=True)
            t0 = time.perf_counter()
            with query:
                frame = renderer.render(vol, cam, cls, sampling)
            times.append(1e3 * (time.perf_counter() - t0))
            samples = int(query.samples)
    return statistics.median(times), samples, frame


def _configs(size):
    return {"unbricked": Sampling(), "bricked": Sampling(bricks=size, skip_empty=False),
            "bricked+skip": Sampling(bricks=size)}


def run_cases(renderer, vol, image, repeats, size):
    rows = []
    for preset in PRESETS:
        cls = Classification(tf=get_preset(preset))
        for view, kw in VIEWS.items():
            cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **kw)
            base = None
            for name, sampling in _configs(size).items():
                ms, frags, frame = _frame(renderer, vol, cam, cls, sampling, repeats)
                base = frame.image if base is None else base
                b = frame.info.bricks
                rows.append(dict(preset=preset, view=view, config=name, frame_ms=ms, fragments=frags,
                                 bricks_total=b.total if b else None, bricks_skipped=b.skipped if b else None,
                                 max_abs_diff=float(np.abs(frame.image - base).max())))
    return rows


def run_sweep(renderer, vol, image, repeats):
    cls = Classification(tf=get_preset("ct-bone"))
    cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **VIEWS["oblique"])
    base_ms, base_frags, _ = _frame(renderer, vol, cam, cls, Sampling(), repeats)
    rows = [dict(bricks=None, frame_ms=base_ms, fragments=base_frags)]
    for size in (16, 32, 64, 128):
        ms, frags, frame = _frame(renderer, vol, cam, cls, Sampling(bricks=size), repeats)
        rows.append(dict(bricks=size, frame_ms=ms, fragments=frags, skipped=frame.info.bricks.skipped,
                         total=frame.info.bricks.total, geometry_ms=frame.info.bricks.geometry_ms))
    return rows


def skip_update_ms(n_bricks=4096, repeats=200):
    rng = np.random.default_rng(0)
    lo = rng.uniform(-1000, 2000, n_bricks)
    hi = lo + rng.uniform(0, 500, n_bricks)
    _, ext = get_preset("ct-bone").sample(256)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        empty_bricks(lo, hi, (-1000.0, 2000.0), ext)
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4))
    labels = sorted({(r["preset"], r["view"]) for r in rows})
    configs = list(dict.fromkeys(r["config"] for r in rows))
    x = np.arange(len(labels))
    for i, c in enumerate(configs):
        ms = [next(r["frame_ms"] for r in rows if (r["preset"], r["view"]) == lab and r["config"] == c)
              for lab in labels]
        ax.bar(x + (i - 1) * 0.27, ms, 0.27, label=c)
    ax.set_xticks(x, [f"{p}\n{v}" for p, v in labels], fontsize=7)
    ax.set_ylabel("frame ms (llvmpipe)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="?", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--shape", type=int, nargs=3, default=None)
    ap.add_argument("--bricks", type=int, default=32)
    args = ap.parse_args(argv)
    shape = tuple(args.shape) if args.shape else ((48, 48, 28) if args.quick else (256, 256, 110))
    image, repeats = (128, 1) if args.quick else (512, 3)
    vol = ct_head(shape=shape)
    with Renderer() as renderer:
        out = dict(shape=shape, image=image, repeats=repeats, bricks=args.bricks,
                   device=renderer.ctx.info.get("GL_RENDERER"),
                   cases=run_cases(renderer, vol, image, repeats, args.bricks),
                   sweep=run_sweep(renderer, vol, image, repeats), skip_update_ms=skip_update_ms())
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1))
    try:
        plot(out["cases"], args.json.with_suffix(".png"))
    except ImportError:
        pass
    for r in out["cases"]:
        print(f"{r['preset']:15s} {r['view']:12s} {r['config']:13s} {r['frame_ms']:8.1f} ms "
              f"{r['fragments']:>10d} frags  skipped {r['bricks_skipped']}  diff {r['max_abs_diff']:.2e}")
    for r in out["sweep"]:
        print("sweep", r)
    print("skip update (4096 bricks):", round(out["skip_update_ms"], 4), "ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
