"""Streamed cubic frames (coefficient windows) against the in-memory cubic frame: time, bytes, error.

``python3 -m benchmarks.bench_cubic_stream [JSON] [--size PX] [--rounds N] [--filter F]``: the CT
phantom (:func:`slicer.io.synthetic.ct_head`, 256x256x110 int16) with ``ct-bone``, unlit and lit,
an oblique orthographic view at ``--size`` (default 256), 32-cell bricks, ``filter="cubic"``
(or ``--filter bspline``).  Three settings, timed interleaved (median over ``--rounds`` after
a warm-up round): in memory (the whole-volume R32F coefficient texture, prefiltered once)
and streamed from coefficient windows (:mod:`slicer.gl.streaming`) within a budget of a
quarter of that texture, so windows are evicted and re-prefiltered every frame, and streamed
under a budget of 1 GiB that keeps every window (later frames upload nothing).  Also the
first (cold) frame of each: in memory it prefilters the whole volume; streamed, the brick
ranges prefilter per z window (:class:`slicer.gl.streaming.CoefficientArray`).  Reports the
max abs difference of the streamed frame to the in-memory one and the window cache's
counters.  Writes JSON (default ``benchmarks/results/cubic_stream.json``).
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

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "cubic_stream.json"


def _frame(r, vol, cam, cls, sampling, budget):
    r.memory_budget_bytes = budget
    t0 = time.perf_counter()
    frame = r.render(vol, cam, cls, sampling)
    r.ctx.finish()
    r.memory_budget_bytes = 2 ** 31
    return frame, 1e3 * (time.perf_counter() - t0)


def _stream_stats(frame):
    s = frame.info.streaming
    if s is None:
        return {}
    return {"uploads": s.uploads, "uploaded_bytes": s.uploaded_bytes, "hits": s.hits,
            "peak_bytes": s.peak_bytes, "budget_bytes": s.budget_bytes,
            "ranges_ms": frame.info.bricks.ranges_ms}


def measure(*, size=256, rounds=3, filt="cubic"):
    """``{lighting: {setting: {...}}}`` (see the module docstring)."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    vol = ct_head(shape=(256, 256, 110))
    cam = Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0, target=vol.center)
    budget = int(np.prod([n + 2 for n in vol.shape_xyz])) * 4 // 4
    settings = {"memory": (Sampling(bricks=32, filter=filt), 2 ** 31),
                "streamed": (Sampling(bricks=32, filter=filt, streaming=True), budget),
                "streamed, budget holds every window": (Sampling(bricks=32, filter=filt, streaming=True),
                                                         2 ** 30)}
    out = {}
    for label, light in (("unlit", None), ("lit", Lighting())):
        cls = Classification(tf=get_preset("ct-bone"), lighting=light)
        # Fresh renderers (the cold frames prefilter anew); the large budget has its own, so
        # that the small budget's LRU does not evict its windows between its frames.
        with Renderer() as r, Renderer() as large:
            times, frames, cold = {k: [] for k in settings}, {}, {}
            for rnd in range(rounds + 1):
                for key, (sampling, bud) in settings.items():
                    frames[key], ms = _frame(large if bud == 2 ** 30 else r, vol, cam, cls, sampling, bud)
                    (times[key].append(ms) if rnd else cold.__setitem__(key, ms))
        base = statistics.median(times["memory"])
        out[label] = {key: {"ms": statistics.median(v), "cold_ms": cold[key],
                            "ratio_to_memory": statistics.median(v) / base,
                            "err_vs_memory": float(np.abs(frames[key].image - frames["memory"].image).max()),
                            **_stream_stats(frames[key])}
                      for key, v in times.items()}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_cubic_stream",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    ap.add_argument("--size", type=int, default=256, help="image edge in pixels (default 256)")
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds (default 3)")
    ap.add_argument("--filter", default="cubic", choices=("cubic", "bspline"))
    args = ap.parse_args(argv)
    t0 = time.time()
    res = {"results": measure(size=args.size, rounds=args.rounds, filt=args.filter),
           "run": run_record("bench_cubic_stream", argv, t0, size=args.size, rounds=args.rounds,
                             filter=args.filter)}
    write_json(args.json, res)
    print(json.dumps(res["results"], indent=1))


if __name__ == "__main__":
    main()
