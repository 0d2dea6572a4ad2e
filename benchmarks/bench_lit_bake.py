"""How much faster is the one-pass lit bake?  ``python3 -m benchmarks.bench_lit_bake [--quick] [JSON]``

A lit frame (shading, docs/lighting.md) needs the main table and the back-weighted table
of the same TF and lengths.  Before issue 8 it baked them separately:
``preint.table.bake_arrays`` for the main table and the back-weighted bake of
``benchmarks/lit_bake_baseline.py`` (which filled a main table of its own and threw it
away).  ``preint.table.bake_lit_arrays`` returns both from one pass of the same segment
and window kernels.  Measured side by side in one run, interleaved (before, after,
before, ...), on the smooth TF of bench_lighting, n = 256, L = 32 lengths in
[0.05, 1] (``--quick``: n = 128): medians over repeats after a warm-up, the ratio
before/after (goal >= 1.5), and the agreement: main vs ``bake_arrays`` (max abs
difference; 0 when bit-identical) and back vs the baseline's back table.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_lighting import smooth_tf
from benchmarks.lit_bake_baseline import bake_back_weighted as baseline_back
from preint.table import bake_arrays, bake_lit_arrays

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "lit_bake.json"


def _seconds(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run(quick=False, repeats=None):
    n = 128 if quick else 256
    repeats = repeats or (5 if quick else 9)
    colors, tau = smooth_tf().sample(n)
    lengths = np.linspace(0.05, 1.0, 32)

    def before():
        return bake_arrays(colors, tau, lengths=lengths), baseline_back(colors, tau, lengths=lengths)

    def after():
        return bake_lit_arrays(colors, tau, lengths=lengths)

    (main0, back0), (main1, back1) = before(), after()          # compile / warm up
    t_before, t_after = [], []
    for _ in range(repeats):
        t_before.append(_seconds(before))
        t_after.append(_seconds(after))
    res = {"n": n, "lengths": len(lengths), "length_range": [0.05, 1.0], "repeats": repeats,
           "before_s": statistics.median(t_before), "after_s": statistics.median(t_after),
           "before_all_s": t_before, "after_all_s": t_after,
           "main_max_diff_vs_bake_arrays": float(np.abs(main1 - main0).max()),
           "main_bit_identical": bool(np.array_equal(main1, main0)),
           "back_max_diff_vs_baseline": float(np.abs(back1 - back0).max())}
    res["speedup"] = res["before_s"] / res["after_s"]
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="One-pass lit bake against the two separate bakes.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON), help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="n = 128 and fewer repeats")
    args = parser.parse_args(argv)
    res = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"lit bake {res['n']}^2 x {res['lengths']}: before {1e3 * res['before_s']:.0f} ms "
          f"(bake_arrays + separate back bake), after {1e3 * res['after_s']:.0f} ms (bake_lit_arrays), "
          f"speedup {res['speedup']:.2f}x; main vs bake_arrays max diff {res['main_max_diff_vs_bake_arrays']:.1e}, "
          f"back vs baseline max diff {res['back_max_diff_vs_baseline']:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
