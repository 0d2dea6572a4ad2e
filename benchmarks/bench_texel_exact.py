"""``Sampling.texel_exact``: what it costs, and streamed / block frames against the in-memory one.

``python3 -m benchmarks.bench_texel_exact [JSON] [--size PX] [--rounds N]``: the CT phantom
(:func:`slicer.io.synthetic.ct_head`, 256x256x110 int16) with ``ct-bone``, unlit and lit, an
oblique orthographic view at ``--size`` (default 512), 32-cell bricks.  Four frames per
setting, timed interleaved (one of each per round, median over ``--rounds``): in memory
with the texture unit's filtering, in memory with ``texel_exact``, and both streamed from
brick windows (a budget of a quarter of the volume's texture, so windows are evicted).
Reports the frame-time ratios and the max abs difference of each streamed frame to the
in-memory frame of the same filtering (the issue-11 bound is 1e-6).  Writes JSON (default
``benchmarks/results/texel_exact.json``).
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
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

from .records import run_record, write_json

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "texel_exact.json"


def _settings(budget):
    # One slab per fragment throughout, as texel_exact draws: the ratios are texel_exact's.
    one = {"bricks": 32, "slabs_per_fragment": 1}
    return {
        "memory": (Sampling(**one), None),
        "memory, texel_exact": (Sampling(texel_exact=True, **one), None),
        "streamed": (Sampling(streaming=True, **one), budget),
        "streamed, texel_exact": (Sampling(streaming=True, texel_exact=True, **one), budget),
    }


def measure(*, size=512, rounds=5):
    """``{lighting: {setting: {"ms": median, "err_vs_memory": max abs}}}`` (see the module docstring)."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    vol = ct_head(shape=(256, 256, 110))
    cam = Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0,
                     target=vol.center)
    budget = vol.data.size * 2 // 4
    out = {}
    with Renderer() as r:
        for label, light in (("unlit", None), ("lit", Lighting())):
            cls = Classification(tf=get_preset("ct-bone"), lighting=light)
            settings = _settings(budget)
            times = {k: [] for k in settings}
            images = {}
            for rnd in range(rounds + 1):                  # round 0 warms up (compile, bake, upload)
                for key, (sampling, bud) in settings.items():
                    r.memory_budget_bytes = bud or 2 ** 31
                    t0 = time.perf_counter()
                    images[key] = r.render(vol, cam, cls, sampling).image
                    r.ctx.finish()
                    if rnd:
                        times[key].append(1e3 * (time.perf_counter() - t0))
            r.memory_budget_bytes = 2 ** 31
            base = statistics.median(times["memory"])
            out[label] = {key: {"ms": statistics.median(v), "ratio_to_memory": statistics.median(v) / base,
                                "err_vs_memory": float(np.abs(images[key] - images[
                                    "memory, texel_exact" if "texel_exact" in key else "memory"]).max())}
                          for key, v in times.items()}
            out[label]["texel_exact vs texture unit (memory)"] = float(
                np.abs(images["memory, texel_exact"] - images["memory"]).max())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_texel_exact", description=__doc__.split("\n\n")[0])
    ap.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    ap.add_argument("--size", type=int, default=512, help="image edge in pixels (default 512)")
    ap.add_argument("--rounds", type=int, default=5, help="timed rounds (default 5)")
    args = ap.parse_args(argv)
    t0 = time.time()
    res = {"results": measure(size=args.size, rounds=args.rounds),
           "run": run_record("bench_texel_exact", argv, t0, size=args.size, rounds=args.rounds)}
    write_json(args.json, res)
    print(json.dumps(res["results"], indent=1))


if __name__ == "__main__":
    main()
