"""``Sampling.slabs_per_fragment``: frame time and image change against one slab per fragment.

``python3 -m benchmarks.bench_slabs_per_fragment [JSON] [--size PX] [--rounds N] [--counts N,...]``

Scenes: the CT phantom (:func:`slicer.io.synthetic.ct_head`, 256x256x110 int16, ``ct-bone``,
azimuth 35°, elevation 20°, 256 slabs) and, when ``../shared/data`` (or ``$SLICER_DATA``)
holds it, ``mri_t1_small`` with the ``mri`` preset (oblique-30 of the quality benchmark, 83
slabs: pre-integration's count for 40 dB there), both orthographic at ``--size``² (default
512).  Methods: pre-integration (``split="none"`` and ``"nodes"``), Riemann, and MIP.  For
each, frames with 1, 2, 4, 8 and 16 slabs per fragment, timed interleaved (one frame of each
per round, median over ``--rounds``, after a warm-up round), their ratio to the same method
at 1 slab per fragment, the max abs image difference to it, and the fragments shaded
(``Renderer(count_fragments=True)``, counted in a separate frame).  The pre-integration /
Riemann frame-time ratio at equal packing is reported too: packing removes per-fragment work
from both, so that ratio, not the speed-up alone, is what issue 12's cost rule compares.
Writes JSON (default ``benchmarks/results/slabs_per_fragment.json``) and a PNG beside it.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from preint import get_preset
from slicer.io.synthetic import ct_head
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling

from .plots import pyplot, save_figure
from .records import run_record, write_json

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "slabs_per_fragment.json"
COUNTS = (1, 2, 4, 8, 16)
METHODS = {
    "preint": {},
    "preint split": {"split": "nodes"},
    "riemann": {"method": "riemann"},
    "mip": {"compositing": "mip"},
}


def scenes(size):
    """``[(name, volume, camera, classification, slices)]`` (the MRI scene only where its file is)."""
    from . import suite  # deferred: Numba (benchmarks.suite's CPU reference)

    ct = ct_head(shape=(256, 256, 110))
    out = [("ct_head ct-bone", ct, Camera.fit(ct.extent, width=size, height=size, azimuth=35.0,
                                                elevation=20.0, target=ct.center),
            Classification(tf=get_preset("ct-bone"), table_size=256), 256)]
    (vols, _skipped) = suite.datasets(suite.config(False))
    for vol, family in vols:
        if vol.name == "mri_t1_small":
            tf = suite.transfer_functions(vol, family)["smooth"]
            out.append(("mri_t1_small mri", vol, suite.make_camera(vol, "oblique-30", size),
                        Classification(tf=tf, table_size=256), 83))
    return out


def _frame(renderer, volume, camera, cls, sampling):
    t0 = time.perf_counter()
    frame = renderer.render(volume, camera, cls, sampling)
    image = frame.image
    renderer.ctx.finish()
    return 1e3 * (time.perf_counter() - t0), image


def measure_scene(volume, camera, cls, slices, *, rounds=3, counts=COUNTS):
    """``{method: {n: {"ms", "ratio", "err", "fragments"}}}`` of one scene (module docstring)."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    settings = {(m, n): Sampling(slices=slices, slabs_per_fragment=n, **extra)
                for m, extra in METHODS.items() for n in counts}
    times = {k: [] for k in settings}
    images, fragments = {}, {}
    with Renderer() as r:
        for rnd in range(rounds + 1):                  # round 0 warms up (compile, bake)
            for key, sampling in settings.items():
                ms, images[key] = _frame(r, volume, camera, cls, sampling)
                if rnd:
                    times[key].append(ms)
    with Renderer(count_fragments=True) as r:
        for key, sampling in settings.items():
            fragments[key] = r.render(volume, camera, cls, sampling).info.fragments
    out = {}
    for (m, n), v in times.items():
        base = statistics.median(times[(m, counts[0])])
        out.setdefault(m, {})[n] = {
            "ms": statistics.median(v), "ratio": statistics.median(v) / base,
            "err": float(np.abs(images[(m, n)] - images[(m, counts[0])]).max()),
            "fragments": fragments[(m, n)]}
    out["preint / riemann"] = {n: out["preint"][n]["ms"] / out["riemann"][n]["ms"] for n in counts}
    return out


def plot(res, path):
    """Frame time against slabs per fragment, one panel per scene."""
    plt = pyplot()
    names = list(res)
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for method in METHODS:
            rows = res[name][method]
            ns = sorted(int(n) for n in rows)
            ax.plot(ns, [rows[n]["ms"] for n in ns], marker="o", label=method)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("slabs per fragment")
        ax.set_ylabel("frame time (ms)")
        ax.set_title(name)
        ax.set_ylim(bottom=0)
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_slabs_per_fragment",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    ap.add_argument("--size", type=int, default=512, help="image edge in pixels (default 512)")
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds (default 3)")
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)),
                    help="slabs per fragment to time, comma separated, 1 first (default 1,2,4,8,16)")
    args = ap.parse_args(argv)
    counts = tuple(int(c) for c in args.counts.split(","))
    t0 = time.time()
    results = {name: measure_scene(vol, cam, cls, slices, rounds=args.rounds, counts=counts)
               for name, vol, cam, cls, slices in scenes(args.size)}
    res = {"results": results,
           "run": run_record("bench_slabs_per_fragment", argv, t0, size=args.size, rounds=args.rounds)}
    write_json(args.json, res)
    plot(results, Path(args.json).with_suffix(".png"))
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
