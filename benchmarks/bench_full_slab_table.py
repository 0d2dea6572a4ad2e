"""Per-slab cost of a pre-integrated slab: the 2D full-slab table against the 3D table and Riemann.

``python3 -m benchmarks.bench_full_slab_table [JSON] [--size PX] [--rounds N] [--slices A,B]``

Scene: the CT phantom (:func:`slicer.io.synthetic.ct_head`, 128³ int16, ``ct-bone``, table
size 256, azimuth 35°, elevation 20°), orthographic at ``--size``² (default 512), unlit and
lit, at 1 and 4 slabs per fragment.  Variants: pre-integration reading the 2D table at the
frame's full-slab length for its full slabs (``Renderer(full_slab_table=True)``,
``TABLE_2D_FULL``; cut segments the 3D table), pre-integration from the 3D table alone (the
default) and Riemann.  Each setting is drawn at ``A`` and ``B`` slabs,
interleaved (one frame of each per round, median over ``--rounds``, after a warm-up round);
the per-slab time is ``(t_B - t_A) / (B - A)``, so the fixed per-frame work (read-back,
set-up) cancels (from the medians, and from the minima: the least disturbed frames).
Reports per-slab ms and each variant's ratio to Riemann, and the ratio of whole frames at
``B`` slabs (fastest round; per-slab differences are noise-prone on a loaded machine).
Writes JSON (default ``benchmarks/results/full_slab_table.json``).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from preint import get_preset
from slicer.io.synthetic import ct_head
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling

from .records import run_record, write_json

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "full_slab_table.json"
#: Variant -> (Renderer keywords, Sampling keywords).
VARIANTS = {"preint 2D full-slab table": ({"full_slab_table": True}, {}),
            "preint 3D table": ({}, {}),
            "riemann": ({}, {"method": "riemann"})}


def _frame_ms(renderer, volume, camera, cls, sampling):
    t0 = time.perf_counter()
    frame = renderer.render(volume, camera, cls, sampling)
    _ = frame.image
    renderer.ctx.finish()
    return 1e3 * (time.perf_counter() - t0), frame.info


def _measure_rows(renderer_class, scene, pack, rounds, slices):
    """``{variant: {"per_slab_ms", "min_per_slab_ms", "frame_ms", "full_slab_length"}}``.

    Every variant and slab count is drawn once per round, interleaved (a loaded machine
    disturbs them alike); one renderer each.
    """
    keys = [(name, i) for name in VARIANTS for i in range(len(slices))]
    renderers = {k: renderer_class(**VARIANTS[k[0]][0]) for k in keys}
    settings = {k: Sampling(slices=slices[k[1]], slabs_per_fragment=pack, **VARIANTS[k[0]][1])
                for k in keys}
    times, infos = {k: [] for k in keys}, {}
    for rnd in range(rounds + 1):                      # round 0 warms up (compile, bake)
        for k in keys:
            ms, infos[k] = _frame_ms(renderers[k], *scene, settings[k])
            if rnd:
                times[k].append(ms)
    for r in renderers.values():
        r.release()
    rows = {}
    for name in VARIANTS:
        a, b = times[(name, 0)], times[(name, 1)]
        table = infos[(name, 0)].table
        rows[name] = {"per_slab_ms": (statistics.median(b) - statistics.median(a)) / (slices[1] - slices[0]),
                      "min_per_slab_ms": (min(b) - min(a)) / (slices[1] - slices[0]),
                      "frame_ms": [statistics.median(a), statistics.median(b)], "min_frame_ms": min(b),
                      "full_slab_length": None if table is None else table.full_slab_length}
    return rows


def measure(size=512, rounds=3, slices=(96, 192)):
    """``{"unlit"/"lit": {pack: {variant: per-slab ms, ...ratios}}}`` (module docstring)."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    vol = ct_head(shape=(128, 128, 128))
    cam = Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0, target=vol.center)
    out = {}
    for shade in ("unlit", "lit"):
        cls = Classification(tf=get_preset("ct-bone"), table_size=256,
                             lighting=Lighting() if shade == "lit" else None)
        for pack in (1, 4):
            rows = _measure_rows(Renderer, (vol, cam, cls), pack, rounds, slices)
            riemann = rows["riemann"]["per_slab_ms"]
            for name in rows:
                rows[name]["ratio_to_riemann"] = rows[name]["per_slab_ms"] / riemann
                rows[name]["min_ratio_to_riemann"] = (rows[name]["min_per_slab_ms"]
                                                      / rows["riemann"]["min_per_slab_ms"])
                # Whole frames at B slabs: robust where a loaded machine swamps the difference.
                rows[name]["frame_ratio_to_riemann"] = rows[name]["min_frame_ms"] / rows["riemann"]["min_frame_ms"]
            out.setdefault(shade, {})[pack] = rows
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_full_slab_table",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    ap.add_argument("--size", type=int, default=512, help="image edge in pixels (default 512)")
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds (default 3)")
    ap.add_argument("--slices", default="96,192", help="the two slab counts A,B (default 96,192)")
    args = ap.parse_args(argv)
    slices = tuple(int(s) for s in args.slices.split(","))
    t0 = time.time()
    results = measure(args.size, args.rounds, slices)
    write_json(args.json, {"results": results,
                           "run": run_record("bench_full_slab_table", argv, t0, size=args.size,
                                             rounds=args.rounds, slices=list(slices))})
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
