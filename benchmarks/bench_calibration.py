"""The device calibration's wall time and the cost table it measures (slicer.gl.calibration).

``python3 -m benchmarks.bench_calibration [--runs N] [--budget S]`` calibrates ``N`` times on a
fresh headless context (no cache) and prints each run's wall time and rounds, then the costs
of every run and their spread, and the modelled cost of a sample frame (384², 256 slabs).
The goal (issue 25): one calibration in at most 2 s.

``--validate`` also renders the 96³ phantom (``ct-bone``, oblique 30°/20°, 256² and 384²,
both methods, 1 and 4 slabs per fragment, 96 and 192 slices) through the ``Renderer`` and
prints each frame's wall time (best of 3) beside the model's ``frame_cost`` of its counted
fragments and planes: how far the calibration's kernels are from the real slab shader.
"""
from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time

from preint.presets import get_preset
from slicer.io.synthetic import phantom
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling

_COSTS = ("preint_sample_s", "riemann_sample_s", "fragment_s", "preint_fragment_s", "riemann_fragment_s",
          "plane_s", "byte_s", "frame_s")


def run(runs=3, budget_s=2.0):
    """Calibrate ``runs`` times; returns the tables and the wall times (seconds)."""
    from slicer.gl.calibration import calibrate     # deferred: moderngl
    from slicer.gl.context import create_context    # deferred: moderngl
    ctx = create_context()
    tables, walls = [], []
    try:
        for _ in range(runs):
            start = time.perf_counter()
            tables.append(calibrate(ctx, budget_s=budget_s))
            walls.append(time.perf_counter() - start)
    finally:
        ctx.release()
    return tables, walls


def report(tables, walls):
    """The lines printed for :func:`run`'s result."""
    lines = [f"device: {tables[0].key.text()}"]
    lines += [f"run {i}: {w * 1e3:7.1f} ms wall, {t.rounds} rounds" for i, (t, w) in enumerate(zip(tables, walls))]
    for name in _COSTS:
        values = [getattr(t, name) for t in tables]
        lines.append(f"{name:>17}: median {statistics.median(values):.3e}  "
                     f"(min {min(values):.3e}, max {max(values):.3e})")
    t = tables[-1]
    frame = dict(slab_fragments=384 * 384 * 256, planes=256)
    for spf in (1, 4):
        lines.append(f"model, 384² x 256 slabs, {spf} slab(s) per fragment: "
                     f"preint {t.frame_cost(method='preint', slabs_per_fragment=spf, **frame) * 1e3:.1f} ms, "
                     f"riemann {t.frame_cost(method='riemann', slabs_per_fragment=spf, **frame) * 1e3:.1f} ms")
    lines.append(f"preint / riemann sample {t.preint_sample_s / t.riemann_sample_s:.2f}")
    return lines


def validate(table, repeats=3):
    """Lines comparing real frames' best wall times with ``table``'s model of their work."""
    from slicer.engine.renderer import Renderer     # deferred: moderngl
    vol, cls = phantom(96), Classification(tf=get_preset("ct-bone"))
    lines = []
    with Renderer(count_fragments=True) as r:
        for size, method, spf, slices in itertools.product((256, 384), ("preint", "riemann"), (1, 4), (96, 192)):
            cam = Camera.fit(vol, width=size, height=size, azimuth=30, elevation=20)
            s = Sampling(method=method, slices=slices, slabs_per_fragment=spf)
            r.render(vol, cam, cls, s)                 # uploads and compiles outside the timing
            best = math.inf
            for _ in range(repeats):
                start = time.perf_counter()
                frame = r.render(vol, cam, cls, s)
                best = min(best, time.perf_counter() - start)
            info = frame.info
            model = table.frame_cost(method=method, slab_fragments=info.fragments * spf, planes=info.planes,
                                     slabs_per_fragment=spf)
            lines.append(f"{size}² {method:>7} spf {spf} {slices:3d} slices: measured {best * 1e3:6.1f} ms, "
                         f"model {model * 1e3:6.1f} ms, measured / model {best / model:.2f}")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="calibrations to run (default 3)")
    parser.add_argument("--budget", type=float, default=2.0, help="budget_s of each (default 2)")
    parser.add_argument("--validate", action="store_true", help="compare the model with real frames")
    args = parser.parse_args(argv)
    tables, walls = run(args.runs, args.budget)
    print("\n".join(report(tables, walls)), flush=True)
    if args.validate:
        print("\n".join(validate(tables[-1])))


if __name__ == "__main__":
    main()
