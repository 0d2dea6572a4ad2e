"""Issue 12's fidelity run: pre-integration with and without the node split against Riemann.

``python3 -m benchmarks.fidelity OUT [--retime | --report-only]``: the quality benchmark's
scenarios (:mod:`benchmarks.suite`) for the CT phantom (axis and oblique-30-15,
80²), ``mri_t1_small`` (oblique-30, 96², smooth and spikes TFs) and
Marschner–Lobb 41³ (oblique-30, 96² instead of the full run's 160², both TFs),
3D slicing, with three methods: ``preint-3d-plain`` (before: ``split="none"``),
``preint-3d`` (after: ``split="nodes"``) and ``riemann-3d``.  Slice counts
4..512 (low enough that the split's need for 40 dB is measured rather than
bounded), rates 1, 2 and 4 slabs per voxel for the equal-slice table.  Writes
OUT/results.json and OUT/REPORT.md: equal-slice PSNR tables (1, 2, 4 per
voxel), equal-time tables (slices needed for 40 dB and the frame time there),
and issue 12's pass/fail for both pre-integrations.  Frame times are measured again
interleaved (:func:`retime`, also alone with ``--retime``).  ``mri_colin27_t1`` and 2D
stacks are left out to keep the run within an hour on two shared cores.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from . import suite
from .__main__ import jsonable

METHODS = ("preint-3d-plain", "preint-3d", "riemann-3d")
DATASETS = {"ct_head_ds2", "mri_t1_small", "marschner_lobb_41"}
CHECK_RATES = (1.0, 2.0, 4.0)


def config():
    """The suite's full configuration, cut to this run (see the module docstring)."""
    return dataclasses.replace(
        suite.config(False), sizes={"ml": 96, "mri": 96, "ct": 80},
        slice_counts=(4, 8, 16, 32, 64, 128, 256, 512), repeats=3, methods=METHODS,
        views=("oblique-30",), rates=CHECK_RATES, check_rates=CHECK_RATES,
        wood={"n": 9, "size": 16, "slices": (16,)},
        grid={"dataset": None, "tf": None, "view": None, "slices": 16})


def run(out, *, only=DATASETS):
    """Measure, write OUT/results.json, and return the results."""
    t0 = time.time()
    cfg = config()
    res = suite.run_suite(cfg, progress=False, keep_grid=False, only=set(only))
    res["run"] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                  "command": "python3 -m benchmarks.fidelity " + str(out),
                  "runtime_s": time.time() - t0}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(jsonable(res)) + "\n")
    return res


def retime(res, *, rounds=7, equal_slices=(16, 64, 256)):
    """Frame times again, interleaved: per scenario, each round times every (method, count) once.

    The suite times one method after the other; on shared cores the load drifts between
    them.  Here every entry of a scenario gets one frame per round (after one warm-up each,
    one renderer per method so that no timed frame re-bakes a table) and the median over
    ``rounds`` is kept, so the methods see the same load.  Counts: the slices
    each method needs for the PSNR target (rounded up, from the headline) and
    ``equal_slices`` (the cost of the split at equal slices).  Adds ``res["retimed"]``:
    ``{frame_key|tf label: median wall ms}`` (the TF matters: the split skips pieces in zero
    extinction).
    """
    import math
    import statistics

    from slicer.renderer import Renderer, render

    cfg = res["config"]
    vols = {v.name: (v, fam) for v, fam in suite.datasets(suite.config(False))[0]}
    jobs = {}
    for h in res["headline"]:
        vol, family = vols[h["dataset"]]
        tf = suite.transfer_functions(vol, family)[h["tf_label"]]
        cam = suite.make_camera(vol, h["view"], cfg["sizes"][family])
        counts = {m: [math.ceil(e["needed"] - 1e-9)] if e["needed"] is not None else []
                  for m, e in h["methods"].items()}
        for method in METHODS:
            for count in counts.get(method, []) + list(equal_slices):
                key = suite.frame_key(vol.name, h["view"], method, count) + "|" + h["tf_label"]
                jobs.setdefault(key, (vol, cam, tf, method, count))
    times = {key: [] for key in jobs}
    scenes = {}
    for key, job in jobs.items():
        scenes.setdefault(tuple(key.split("|")[:2]) + (key.split("|")[4],), []).append(key)
    for keys in scenes.values():
        # One renderer per method: its table cache (4 settings) then holds every count's table,
        # so that no timed frame bakes.
        renderers = {m: Renderer() for m in METHODS}
        try:
            for key in keys:                                           # warm-up
                vol, cam, tf, method, count = jobs[key]
                render(vol, cam, tf, **suite._render_options(method, count, cfg["table_size"], None),
                       renderer=renderers[method])
            for _ in range(rounds):
                for key in keys:
                    vol, cam, tf, method, count = jobs[key]
                    opts = suite._render_options(method, count, cfg["table_size"], None)
                    t0 = time.perf_counter()
                    render(vol, cam, tf, **opts, renderer=renderers[method]).image
                    renderers[method].ctx.finish()
                    times[key].append(1e3 * (time.perf_counter() - t0))
        finally:
            for r in renderers.values():
                r.release()
    res["retimed"] = {key: statistics.median(v) for key, v in times.items()}
    res["retimed_rounds"] = rounds
    return res


def main(argv):
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "results" / "fidelity"
    argv = [a for a in argv if a != str(out)]
    if "--report-only" in argv or "--retime" in argv:
        res = json.loads((out / "results.json").read_text())
    else:
        res = run(out)
    if "--retime" in argv or "--report-only" not in argv:
        retime(res)
        (out / "results.json").write_text(json.dumps(jsonable(res)) + "\n")
    from .fidelity_report import write_report
    print(write_report(res, out))


if __name__ == "__main__":
    main(sys.argv[1:])
