"""Bricked rendering: frame time, rasterised fragments and image difference against unbricked.

``python3 -m benchmarks.bench_bricks [JSON] [--quick] [--shape NX NY NZ] [--repeats N]
[--presets ...] [--views ...] [--bricks CELLS] [--every K] [--no-vtk]``.  One run, one
context, configurations interleaved frame by frame (fair under a shared machine's load):

* ``cases``: the CT phantom (:func:`slicer.synthetic.ct_head`, 256x256x110 by default)
  with the ct-bone, ct-skin and ct-soft-tissue presets, 3 views (orthographic front and
  oblique, perspective oblique), 512² (``--quick``: 48x48x28 at 128²), rate 1.  Per
  configuration (unbricked; bricked; + skipping; + termination; unbricked + termination):
  median frame wall time (read-back included, after a warm-up), the fragments the planes
  rasterise (projected polygon area, :func:`fragments`; llvmpipe's samples-passed query
  read 0 through moderngl here), bricks skipped, max abs difference to unbricked, and
  VTK's GPU ray caster on the same data, TF, image size and sample distance
  (:mod:`benchmarks.vtk_raycast`, a spawned process, same run).
* ``sweep``: brick edge 16, 32, 64 with skipping (ct-bone, oblique); termination
  interval K = 1 .. 64 (ct-skin, oblique, 32-cell bricks).
* ``skip_update_ms``: the emptiness test (prefix sum of the sampled extinction) for 4096
  bricks, median of 200 calls.

Adaptive spacing and streaming are not built (see docs/bricks.md).  Writes JSON (default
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
from slicer.bricks import BrickCache, empty_bricks, plan_bricks
from slicer.camera import Camera
from slicer.options import Classification, Sampling
from slicer.renderer import Renderer
from slicer.synthetic import ct_head

from .vtk_raycast import vtk_cases

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "bricks.json"
PRESETS = ("ct-bone", "ct-skin", "ct-soft-tissue")
VIEWS = {"front": dict(azimuth=0.0, elevation=0.0),
         "oblique": dict(azimuth=35.0, elevation=25.0),
         "perspective": dict(azimuth=-60.0, elevation=15.0, projection="perspective", fov=35.0)}


def fragments(volume, camera, sampling, classification):
    """Fragments the frame rasterises for its planes: projected area of the polygons drawn, pixels.

    GL-free (the frame's own plan and brick geometry); a termination frame shades fewer.
    """
    from dataclasses import replace
    from slicer.frameplan import plan
    drawn = replace(sampling, compositing="under") if sampling.termination else sampling
    fp = plan(volume, camera, drawn, classification)
    if sampling.bricks is not None:
        lo, hi = volume.resolve_range(None, classification.tf.domain)[0]
        fp, _ = plan_bricks(BrickCache(), volume, fp, drawn, (lo, hi),
                            classification.tf.sample(classification.table_size)[1])
    v = np.concatenate([fp.vertices[fp.n_cap:], np.ones((fp.n_planes, 1), np.float32)], axis=1)
    clip = v.astype(np.float64) @ fp.mvp.T
    xy = clip[:, :2] / clip[:, 3:4] * 0.5 * np.array([camera.width, camera.height])
    tri = xy.reshape(-1, 3, 2)
    a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return float(0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum())


def _frames(renderer, vol, cam, cls, configs, repeats):
    """Per config: ``(median wall ms, last frame)``; configs interleaved frame by frame (load-fair)."""
    times = {name: [] for name in configs}
    last = {}
    for name, sampling in configs.items():          # warm-up: programs, tables, ranges, geometry
        renderer.render(vol, cam, cls, sampling)
    for _ in range(repeats):
        for name, sampling in configs.items():
            t0 = time.perf_counter()
            last[name] = renderer.render(vol, cam, cls, sampling)
            times[name].append(1e3 * (time.perf_counter() - t0))
    return {name: (statistics.median(times[name]), last[name]) for name in configs}


def _configs(size, every):
    return {"unbricked": Sampling(), "bricked": Sampling(bricks=size, skip_empty=False),
            "bricked+skip": Sampling(bricks=size),
            "bricked+skip+termination": Sampling(bricks=size, termination=True, termination_every=every),
            "unbricked+termination": Sampling(termination=True, termination_every=every)}


def run_cases(renderer, vol, image, repeats, size, every, vtk_jobs=None, cases=None):
    rows = []
    presets, views = cases or (PRESETS, tuple(VIEWS))
    for preset in presets:
        cls = Classification(tf=get_preset(preset))
        for view in views:
            kw = VIEWS[view]
            cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **kw)
            configs = _configs(size, every)
            done = _frames(renderer, vol, cam, cls, configs, repeats)
            base = done["unbricked"][1].image
            if vtk_jobs is not None:
                vtk_jobs[(preset, view)] = {"slab": frame_slab(done)}
            for name, (ms, frame) in done.items():
                b = frame.info.bricks
                rows.append(dict(preset=preset, view=view, config=name, frame_ms=ms,
                                 fragments=fragments(vol, cam, configs[name], cls),
                                 bricks_total=b.total if b else None, bricks_skipped=b.skipped if b else None,
                                 max_abs_diff=float(np.abs(frame.image - base).max()),
                                 vtk_ms=None))
    return rows


def frame_slab(done):
    return done["unbricked"][1].info.slab_spacing


def add_vtk(rows, vtk_jobs, shape, image):
    """Fill ``vtk_ms`` of the rows from VTK runs (one spawned process) on the same cases."""
    keys = list(vtk_jobs)
    results = vtk_cases(shape, image, [(p, VIEWS[v], vtk_jobs[(p, v)]["slab"]) for p, v in keys])
    by_key = dict(zip(keys, results))
    for r in rows:
        res = by_key.get((r["preset"], r["view"]))
        r["vtk_ms"] = res["ms"] if res else None
        if res and res.get("error"):
            r["vtk_error"] = res["error"]


def run_sweep(renderer, vol, image, repeats, every):
    """Brick edge (bone, oblique) and termination interval K (skin, oblique)."""
    cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **VIEWS["oblique"])
    cls = Classification(tf=get_preset("ct-bone"))
    configs = {"unbricked": Sampling(), **{f"bricks={b}": Sampling(bricks=b) for b in (16, 32, 64)}}
    bricks = [dict(config=k, frame_ms=ms, skipped=f.info.bricks.skipped if f.info.bricks else None,
                   total=f.info.bricks.total if f.info.bricks else None,
                   geometry_ms=f.info.bricks.geometry_ms if f.info.bricks else None)
              for k, (ms, f) in _frames(renderer, vol, cam, cls, configs, repeats).items()]
    cls = Classification(tf=get_preset("ct-skin"))
    configs = {"bricked+skip": Sampling(bricks=32),
               **{f"K={k}": Sampling(bricks=32, termination=True, termination_every=k)
                  for k in (1, 2, 4, 8, 16, 64)}}
    base = None
    term = []
    for k, (ms, f) in _frames(renderer, vol, cam, cls, configs, repeats).items():
        base = f.image if base is None else base
        term.append(dict(config=k, frame_ms=ms, max_abs_diff=float(np.abs(f.image - base).max())))
    return dict(bricks=bricks, termination=term)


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
        ax.bar(x + (i - len(configs) / 2) * 0.15, ms, 0.15, label=c)
    ax.set_xticks(x, [f"{p}\n{v}" for p, v in labels], fontsize=7)
    ax.set_yscale("log")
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
    ap.add_argument("--every", type=int, default=16, help="termination_every (K)")
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--views", nargs="+", default=list(VIEWS))
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--no-vtk", action="store_true")
    args = ap.parse_args(argv)
    shape = tuple(args.shape) if args.shape else ((48, 48, 28) if args.quick else (256, 256, 110))
    image, repeats = (128, 1) if args.quick else (512, 3)
    repeats = args.repeats or repeats
    vol = ct_head(shape=shape)
    vtk_jobs = None if args.no_vtk else {}
    with Renderer() as renderer:
        out = dict(shape=shape, image=image, repeats=repeats, bricks=args.bricks, every=args.every,
                   device=renderer.ctx.info.get("GL_RENDERER"),
                   cases=run_cases(renderer, vol, image, repeats, args.bricks, args.every, vtk_jobs,
                                   (args.presets, args.views)),
                   sweep=run_sweep(renderer, vol, image, repeats, args.every),
                   skip_update_ms=skip_update_ms())
    if vtk_jobs:
        add_vtk(out["cases"], vtk_jobs, shape, image)
    out["summary"] = summary(out["cases"])
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1))
    try:
        plot(out["cases"], args.json.with_suffix(".png"))
    except ImportError:
        pass
    for r in out["cases"]:
        print(f"{r['preset']:15s} {r['view']:12s} {r['config']:25s} {r['frame_ms']:8.1f} ms "
              f"{r['fragments']:12.0f} frags  skipped {r['bricks_skipped']}  diff {r['max_abs_diff']:.2e}"
              f"  vtk {r['vtk_ms']}")
    for key, rows in out["sweep"].items():
        for r in rows:
            print("sweep", key, r)
    for r in out["summary"]:
        print("summary", r)
    print("skip update (4096 bricks):", round(out["skip_update_ms"], 4), "ms")
    return 0


def summary(rows):
    """Per preset and view: speed-ups of the best bricked config over unbricked and over VTK."""
    out = []
    for key in dict.fromkeys((r["preset"], r["view"]) for r in rows):
        sel = {r["config"]: r for r in rows if (r["preset"], r["view"]) == key}
        best = min((r for name, r in sel.items() if name.startswith("bricked")), key=lambda r: r["frame_ms"])
        vtk = sel["unbricked"].get("vtk_ms")
        out.append(dict(preset=key[0], view=key[1], best=best["config"], best_ms=best["frame_ms"],
                        unbricked_ms=sel["unbricked"]["frame_ms"],
                        speedup_vs_unbricked=sel["unbricked"]["frame_ms"] / best["frame_ms"],
                        vtk_ms=vtk, speedup_vs_vtk=(vtk / best["frame_ms"]) if vtk else None,
                        max_abs_diff=best["max_abs_diff"]))
    return out


if __name__ == "__main__":
    raise SystemExit(main())
