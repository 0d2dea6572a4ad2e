"""Bricked rendering: frame time, shaded fragments and image difference against unbricked.

``python3 -m benchmarks.bench_bricks [JSON] [--quick] [--shape NX NY NZ] [--image N]
[--repeats N] [--presets ...] [--views ...] [--bricks CELLS] [--every K] [--no-mri]
[--no-vtk] [--no-sweep] [--slabs-per-fragment N]``.  One run, one context, configurations interleaved frame by
frame (fair under a shared machine's load):

* ``cases``: the CT phantom (:func:`slicer.io.synthetic.ct_head`, 256x256x110 by default)
  with the ct-bone, ct-skin and ct-soft-tissue presets, and the MRI scans of
  ``../shared/data`` (skipped when absent) with mri-t1; 3 views (orthographic front and
  oblique, perspective oblique), 512² (``--quick``: 48x48x28 at 128², no MRI), rate 1.
  Per configuration (unbricked; bricked; + skipping; + termination; unbricked +
  termination; with ``--slabs-per-fragment N`` the skipping ones again with N slabs per
  fragment, docs/slabs.md; "default": ``Sampling()``, unbricked with 4 slabs per fragment):
  median frame wall time (read-back included, after a warm-up), the
  fragments shaded (a samples-passed occlusion query, ``Renderer(count_fragments=True)``,
  counted in a separate frame so the timed ones do not pay for it) and the planes'
  projected area (:func:`plane_area`), bricks skipped and outside, max abs difference to
  unbricked, and VTK's GPU ray caster on the same data, TF, scalar range, image size and
  sample distance (:mod:`benchmarks.vtk_raycast`, a spawned process, same run).  Per
  volume also "mip": unbricked, bricked, bricked + bound skipping (:mod:`slicer.gl.boundskip`).
* ``sweep``: brick edge 16, 32, 64 with skipping (ct-bone and mri-t1 on colin27, oblique);
  termination interval K = 1 .. 64 (ct-skin, oblique, 32-cell bricks).
* ``skip_update_ms``: the emptiness test (prefix sum of the sampled extinction) for 4096
  bricks, median of 200 calls.

Why the occlusion count is read from the frame: the renderer makes its context current
only while it renders (``with ctx``), and glcontext's exit leaves no context current; a
query begun by the caller around ``render()`` therefore ends with no context current,
GL ignores the end, and the query reads 0 (what an earlier run saw).

Adaptive spacing: benchmarks/bench_adaptive.py; streaming: bench_stream.py.  Writes JSON
(default ``benchmarks/results/bricks.json``) and a bar plot next to it.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from preint import get_preset
from slicer.planning.bricks import BrickCache, empty_bricks, plan_bricks
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling
from slicer.engine.renderer import Renderer
from slicer.planning.frameplan import plan, resolve_sampling

from .vtk_raycast import load_source, vtk_scenes

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "bricks.json"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MRI = ("mri_t1_small.nii.gz", "mri_colin27_t1.nii.gz")
PRESETS = ("ct-bone", "ct-skin", "ct-soft-tissue")
VIEWS = {"front": dict(azimuth=0.0, elevation=0.0),
         "oblique": dict(azimuth=35.0, elevation=25.0),
         "perspective": dict(azimuth=-60.0, elevation=15.0, projection="perspective", fov=35.0)}
SWEEP_SIZES = (16, 32, 64)


def plane_area(volume, camera, sampling, classification, value_range):
    """Projected area of the plane polygons a frame draws, pixels (GL-free; termination shades fewer)."""
    sampling = resolve_sampling(sampling)       # "auto" bricks and termination as a frame draws them
    drawn = replace(sampling, compositing="under") if sampling.termination else sampling
    fp = plan(volume, camera, drawn, classification)
    if sampling.bricks is not None:
        n = fp.resolved.table_size          # table_size="auto" resolved by the plan
        ext = classification.tf.sample(n)[1] if sampling.classifies else None
        fp = plan_bricks(BrickCache(), volume, fp, drawn, value_range, (ext, None)).fp
    v = np.concatenate([fp.vertices[fp.n_cap:], np.ones((fp.n_planes, 1), np.float32)], axis=1)
    clip = v.astype(np.float64) @ fp.mvp.T
    xy = clip[:, :2] / clip[:, 3:4] * 0.5 * np.array([camera.width, camera.height])
    tri = xy.reshape(-1, 3, 2)
    a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return float(0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum())


def _frames(renderer, vol, cam, cls, configs, repeats):
    """Per config: ``(median wall ms, last frame, shaded fragments)``; configs interleaved frame by frame."""
    times = {name: [] for name in configs}
    last, counted = {}, {}
    renderer.count_fragments = True
    for name, sampling in configs.items():          # warm-up: programs, tables, ranges, geometry
        counted[name] = renderer.render(vol, cam, cls, sampling).info.fragments
    renderer.count_fragments = False
    for _ in range(repeats):
        for name, sampling in configs.items():
            t0 = time.perf_counter()
            last[name] = renderer.render(vol, cam, cls, sampling)
            times[name].append(1e3 * (time.perf_counter() - t0))
    return {name: (statistics.median(times[name]), last[name], counted[name]) for name in configs}


#: The configs' sampling: one slab per fragment, so that the ratios are the bricks' alone
#: (--slabs-per-fragment adds packed skipping configs; "default" is Sampling() itself).
_ONE = {"slabs_per_fragment": 1}


def _configs(size, every, mip=False, slabs_per_fragment=1):
    """The configs of a case; ``slabs_per_fragment`` > 1 adds the skipping ones with that many per fragment."""
    if mip:
        out = {"unbricked": Sampling(compositing="mip", **_ONE),
               "bricked": Sampling(compositing="mip", bricks=size, skip_empty=False, **_ONE),
               "bricked+skip": Sampling(compositing="mip", bricks=size, **_ONE)}
    else:
        out = {"unbricked": Sampling(**_ONE), "bricked": Sampling(bricks=size, skip_empty=False, **_ONE),
               "bricked+skip": Sampling(bricks=size, **_ONE),
               "bricked+skip+termination": Sampling(bricks=size, termination=True, termination_every=every,
                                                    **_ONE),
               "unbricked+termination": Sampling(termination=True, termination_every=every, **_ONE)}
    if slabs_per_fragment > 1:
        n = slabs_per_fragment
        out.update({f"{name}+{n}/fragment": replace(out[name], slabs_per_fragment=n)
                    for name in list(out) if name.startswith("bricked+skip")})
    # The default frame (unbricked, slabs_per_fragment="auto": 4 per fragment).
    out["default"] = Sampling(compositing="mip") if mip else Sampling()
    return out


def _classification(preset):
    """The preset's TF, or for "mip" the data range (no TF)."""
    return Classification() if preset == "mip" else Classification(tf=get_preset(preset))


def run_cases(renderer, scenes, image, repeats, size, every, views, vtk_jobs=None, slabs_per_fragment=1):
    """Rows of every (volume, preset, view, config); ``vtk_jobs`` collects VTK's cases."""
    rows = []
    for source, vol, presets in scenes:
        for preset in presets:
            cls = _classification(preset)
            for view in views:
                cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **VIEWS[view])
                configs = _configs(size, every, mip=preset == "mip", slabs_per_fragment=slabs_per_fragment)
                done = _frames(renderer, vol, cam, cls, configs, repeats)
                base = done["unbricked"][1]
                if vtk_jobs is not None and preset != "mip":
                    vtk_jobs[(vol.name, preset, view)] = (source, preset, VIEWS[view], base.info.slab_spacing,
                                                          base.info.scalar_range)
                for name, (ms, frame, frags) in done.items():
                    b = frame.info.bricks
                    rows.append(dict(
                        volume=vol.name, preset=preset, view=view, config=name, frame_ms=ms,
                        fragments=frags, marks=(b.groups - 1) * image * image if b and b.groups else 0,
                        plane_area=plane_area(vol, cam, configs[name], cls, frame.info.scalar_range),
                        bricks_total=b.total if b else None, bricks_skipped=b.skipped if b else None,
                        bricks_outside=b.outside if b else None,
                        max_abs_diff=float(np.abs(frame.image - base.image).max()), vtk_ms=None))
                print(vol.name, preset, view, {k: round(v[0], 1) for k, v in done.items()}, flush=True)
    return rows


def add_vtk(rows, vtk_jobs, image):
    """Fill ``vtk_ms`` of the rows from VTK runs (one spawned process) on the same cases."""
    keys = list(vtk_jobs)
    results = vtk_scenes(image, [vtk_jobs[k] for k in keys])
    by_key = dict(zip(keys, results))
    for r in rows:
        res = by_key.get((r["volume"], r["preset"], r["view"]))
        r["vtk_ms"] = res["ms"] if res else None
        if res and res.get("error"):
            r["vtk_error"] = res["error"]


def run_sweep(renderer, scenes, image, repeats):
    """Brick edge (ct-bone on the phantom, mri-t1 on the largest scan; oblique) and K (ct-skin)."""
    out = {"bricks": [], "termination": []}
    for source, vol, presets in scenes:
        preset = "ct-bone" if "ct-bone" in presets else presets[0]
        if preset == "mip" or (vol.name != "ct_head" and "colin27" not in vol.name):
            continue
        cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **VIEWS["oblique"])
        cls = Classification(tf=get_preset(preset))
        configs = {"unbricked": Sampling(**_ONE),
                   **{f"bricks={b}": Sampling(bricks=b, **_ONE) for b in SWEEP_SIZES}}
        done = _frames(renderer, vol, cam, cls, configs, repeats)
        base = done["unbricked"][1].image
        for k, (ms, f, frags) in done.items():
            b = f.info.bricks
            out["bricks"].append(dict(volume=vol.name, preset=preset, config=k, frame_ms=ms, fragments=frags,
                                      skipped=b.skipped if b else None, total=b.total if b else None,
                                      geometry_ms=b.geometry_ms if b else None,
                                      max_abs_diff=float(np.abs(f.image - base).max())))
        if vol.name == "ct_head":
            out["termination"] = _sweep_termination(renderer, vol, cam, repeats)
    return out


def _sweep_termination(renderer, vol, cam, repeats):
    cls = Classification(tf=get_preset("ct-skin"))
    configs = {"bricked+skip": Sampling(bricks=32, **_ONE),
               **{f"K={k}": Sampling(bricks=32, termination=True, termination_every=k, **_ONE)
                  for k in (1, 2, 4, 8, 16, 64)}}
    base, rows = None, []
    for k, (ms, f, frags) in _frames(renderer, vol, cam, cls, configs, repeats).items():
        base = f.image if base is None else base
        rows.append(dict(config=k, frame_ms=ms, fragments=frags, max_abs_diff=float(np.abs(f.image - base).max())))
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
    import matplotlib  # deferred: matplotlib is an optional extra (bench)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib is an optional extra (bench)
    labels = list(dict.fromkeys((r["volume"], r["preset"], r["view"]) for r in rows))
    configs = list(dict.fromkeys(r["config"] for r in rows))
    fig, axes = plt.subplots(2, 1, figsize=(max(9, 0.55 * len(labels)), 7), sharex=True)
    x = np.arange(len(labels))
    w = 0.8 / len(configs)
    for i, c in enumerate(configs):
        for ax, key in zip(axes, ("frame_ms", "fragments")):
            vals = [next((r[key] for r in rows if (r["volume"], r["preset"], r["view"]) == lab
                          and r["config"] == c), np.nan) for lab in labels]
            ax.bar(x + (i - len(configs) / 2) * w, vals, w, label=c)
    vtk = [next((r["vtk_ms"] for r in rows if (r["volume"], r["preset"], r["view"]) == lab and r["vtk_ms"]),
                np.nan) for lab in labels]
    axes[0].plot(x, vtk, "k_", markersize=14, label="VTK GPU ray caster")
    axes[0].set_ylabel("frame ms (llvmpipe)")
    axes[1].set_ylabel("fragments shaded")
    for ax in axes:
        ax.set_yscale("log")
    axes[1].set_xticks(x, [f"{v}\n{p}\n{w_}" for v, p, w_ in labels], fontsize=6)
    axes[0].legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def summary(rows):
    """Per case: speed-ups of the best bricked config over unbricked and over VTK, fragment ratios."""
    out = []
    for key in dict.fromkeys((r["volume"], r["preset"], r["view"]) for r in rows):
        sel = {r["config"]: r for r in rows if (r["volume"], r["preset"], r["view"]) == key}
        best = min((r for name, r in sel.items() if name.startswith("bricked")), key=lambda r: r["frame_ms"])
        vtk = sel["unbricked"].get("vtk_ms")
        un = sel["unbricked"]
        out.append(dict(volume=key[0], preset=key[1], view=key[2], best=best["config"], best_ms=best["frame_ms"],
                        unbricked_ms=un["frame_ms"], speedup_vs_unbricked=un["frame_ms"] / best["frame_ms"],
                        fragments_vs_unbricked=(best["fragments"] - best["marks"]) / un["fragments"]
                        if un["fragments"] else None,
                        vtk_ms=vtk, speedup_vs_vtk=(vtk / best["frame_ms"]) if vtk else None,
                        max_abs_diff=best["max_abs_diff"], default_ms=sel["default"]["frame_ms"],
                        default_vs_vtk=(vtk / sel["default"]["frame_ms"]) if vtk else None,
                        default_max_abs_diff=sel["default"]["max_abs_diff"]))
    return out


def _scenes(args, shape):
    scenes = [(("ct_head", shape), load_source(("ct_head", shape)), tuple(args.presets) + ("mip",))]
    if not args.no_mri and not args.quick:
        for name in MRI:
            path = DATA / name
            if path.exists():
                source = ("file", str(path))
                scenes.append((source, load_source(source), ("mri-t1", "mip")))
    return scenes


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="?", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--shape", type=int, nargs=3, default=None)
    ap.add_argument("--image", type=int, default=None)
    ap.add_argument("--bricks", type=int, default=32)
    ap.add_argument("--every", type=int, default=16, help="termination_every (K)")
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--views", nargs="+", default=list(VIEWS))
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-mri", action="store_true")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--slabs-per-fragment", type=int, default=1, metavar="N",
                    help="also time the skipping configs with N slabs per fragment (default 1: not)")
    args = ap.parse_args(argv)
    shape = tuple(args.shape) if args.shape else ((48, 48, 28) if args.quick else (256, 256, 110))
    image, repeats = (128, 1) if args.quick else (512, 3)
    image, repeats = args.image or image, args.repeats or repeats
    scenes = _scenes(args, shape)
    vtk_jobs = None if args.no_vtk else {}
    t0 = time.perf_counter()
    with Renderer() as renderer:
        out = dict(shape=shape, image=image, repeats=repeats, bricks=args.bricks, every=args.every,
                   volumes=[vol.name for _, vol, _ in scenes], views=args.views,
                   device=renderer.ctx.info.get("GL_RENDERER"),
                   cases=run_cases(renderer, scenes, image, repeats, args.bricks, args.every, args.views,
                                   vtk_jobs, slabs_per_fragment=args.slabs_per_fragment),
                   slabs_per_fragment=args.slabs_per_fragment,
                   sweep={} if args.no_sweep else run_sweep(renderer, scenes, image, repeats),
                   skip_update_ms=skip_update_ms())
    if vtk_jobs:
        add_vtk(out["cases"], vtk_jobs, image)
    out["summary"] = summary(out["cases"])
    out["run_s"] = time.perf_counter() - t0
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1))
    try:
        plot(out["cases"], args.json.with_suffix(".png"))
    except ImportError:
        pass
    _print(out)
    return 0


def _print(out):
    for r in out["cases"]:
        print(f"{r['volume'][:14]:14s} {r['preset']:14s} {r['view']:11s} {r['config']:24s} {r['frame_ms']:8.1f} ms "
              f"{r['fragments'] or 0:10d} frags  skipped {r['bricks_skipped']}  diff {r['max_abs_diff']:.2e}"
              f"  vtk {r['vtk_ms']}")
    for key, rows in out["sweep"].items():
        for r in rows:
            print("sweep", key, r)
    for r in out["summary"]:
        print("summary", r)
    print("skip update (4096 bricks):", round(out["skip_update_ms"], 4), "ms")


if __name__ == "__main__":
    raise SystemExit(main())
