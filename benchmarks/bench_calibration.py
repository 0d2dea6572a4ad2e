"""The device calibration's wall time and the cost table it measures (slicer.gl.calibration).

``python3 -m benchmarks.bench_calibration [--runs N] [--budget S]`` calibrates ``N`` times on a
fresh headless context (no cache) and prints each run's wall time and rounds, then the costs
of every run and their spread, and the modelled cost of a sample frame (384², 256 slabs).
The goal (issue 25): one calibration in at most 2 s.
"""
from __future__ import annotations

import argparse
import statistics
import time

_COSTS = ("preint_sample_s", "riemann_sample_s", "fragment_s", "plane_s", "byte_s", "frame_s")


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
    lines.append("model, 384² x 256 slabs, 1 slab per fragment: "
                 f"preint {t.frame_cost(method='preint', **frame) * 1e3:.1f} ms, "
                 f"riemann {t.frame_cost(method='riemann', **frame) * 1e3:.1f} ms; "
                 f"preint / riemann sample {t.preint_sample_s / t.riemann_sample_s:.2f}")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="calibrations to run (default 3)")
    parser.add_argument("--budget", type=float, default=2.0, help="budget_s of each (default 2)")
    args = parser.parse_args(argv)
    tables, walls = run(args.runs, args.budget)
    print("\n".join(report(tables, walls)))


if __name__ == "__main__":
    main()
