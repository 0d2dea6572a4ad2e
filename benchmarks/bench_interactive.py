"""What does a TF edit cost the next exact frame?  ``python3 -m benchmarks.bench_interactive [--quick] [JSON]``

The viewer's question: the user drags one control point; how much later than a
frame with a cached table does the next exact frame arrive?  Measured side by
side in one run on one context, for 3D slicing of ``bench_render``'s smooth uint8
volume (256³ at 512², orthographic ¾ view, rate 1; ``--quick``: 64³ at 128² with
a 64² x 8 table), unlit and lit (Blinn-Phong):

* ``before``: a default :class:`slicer.Renderer` (an edited TF is a new cache key:
  the whole 256² x 32 table is baked and uploaded);
* ``after``: ``Renderer(live_tables=True)`` (:class:`preint.rebake.LiveTable`: only
  the entries the edit reaches are recomputed and uploaded).

Each repeat draws the current TF once more (``draw_ms``: the cached frame), then
moves control point 3 of a 6-point TF on by 0.5 % of the domain and draws
(``edit_ms``).  ``added_ms = edit_ms - draw_ms`` per repeat, reported as the
median; the goal is ``added_ms <= 30`` ms.  Frames are drawn without read-back and
waited for (``ctx.finish``).  ``max_diff_vs_cold`` is the largest difference of
the last settled frame from a fresh renderer's frame of the same TF (goal 1e-6).
``kernel`` (also alone: ``--kernel-only``): the table work without frames, interleaved
and the minimum of 5 repeats, 256² x 32: ``LiveTable.update`` against a full
``bake_arrays``/``bake_lit_arrays`` of the same TF, for the wide edit above and a narrow
one (a point added 6 scalars from its neighbours, then raised: ~10 samples change).

``bake_and_upload_ms``: the table's share of the edited frame (TableInfo.bake_ms);
``kernel_ms`` (after only): the re-bake kernel alone; ``updated_fraction``: the share of
the table's entries the edit reached (point 3's neighbours are 50 of 255 scalars either
side: samples 60..210 change, 80 % of the entries).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.bench_render import make_volume
from preint.rebake import LiveTable
from preint.table import bake_arrays, bake_lit_arrays
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.gl.context import context_info
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Sampling
from slicer.engine.renderer import Renderer

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "interactive.json"
LIGHT = Lighting(ambient=0.2, diffuse=0.7, specular=0.3, shininess=16.0)
MOVED_POINT = 3


def base_tf():
    """Six points over the uint8 range; point 3's neighbours are 50 scalars either side."""
    return TransferFunction([0, 60, 110, 160, 210, 255],
                            [[0, 0, 0], [0.9, 0.4, 0.2], [0.2, 0.8, 0.3], [0.2, 0.4, 1.0],
                             [1.0, 1.0, 0.8], [1.0, 1.0, 1.0]],
                            [0.0, 0.02, 0.005, 0.06, 0.01, 0.2], domain=(0, 255))


def edited(tf, step):
    """``tf`` with control point :data:`MOVED_POINT` moved by ``step`` % of the domain."""
    scalars = np.array(tf.scalars)
    scalars[MOVED_POINT] += 0.01 * step * (tf.domain[1] - tf.domain[0])
    return TransferFunction(scalars, tf.colors, tf.extinction, domain=tf.domain)


def _draw(renderer, volume, camera, cls, sampling):
    t0 = time.perf_counter()
    frame = renderer.render(volume, camera, cls, sampling, read=False)
    renderer.ctx.finish()
    return 1e3 * (time.perf_counter() - t0), frame


def edit_latency(renderer, volume, camera, cls, sampling, repeats):
    """Per repeat: a cached frame, then an edited one; the medians and the last table info."""
    tf = cls.tf
    _draw(renderer, volume, camera, cls, sampling)      # warm-up: programs, textures, first bake
    draws, edits, bakes, kernels, info = [], [], [], [], None
    for r in range(repeats):
        draw_ms, _ = _draw(renderer, volume, camera, replace(cls, tf=tf), sampling)
        tf = edited(cls.tf, 0.5 * (r + 1))              # never a TF seen before (no cache hit)
        edit_ms, frame = _draw(renderer, volume, camera, replace(cls, tf=tf), sampling)
        info = frame.info.table
        draws.append(draw_ms), edits.append(edit_ms), bakes.append(info.bake_ms)
        live = renderer.resources.live
        if live is not None:
            kernels.append(live["update"].bake_ms)
    added = [e - d for e, d in zip(edits, draws)]
    return {"draw_ms": statistics.median(draws), "edit_ms": statistics.median(edits),
            "added_ms": statistics.median(added), "added_ms_all": added,
            "bake_and_upload_ms": statistics.median(bakes),
            "kernel_ms": statistics.median(kernels) if kernels else None,
            "updated_fraction": info.updated_fraction}, tf


def _narrow_tfs(tf, repeats):
    """A point 6 scalars from new neighbours at 100 and 112, raised a little each repeat."""
    scalars = sorted(list(tf.scalars) + [100.0, 106.0, 112.0])
    colors = np.stack([np.interp(scalars, tf.scalars, tf.colors[:, c]) for c in range(3)], -1)
    out = []
    for r in range(repeats + 1):
        ext = np.interp(scalars, tf.scalars, tf.extinction)
        ext[scalars.index(106.0)] = 0.05 + 0.001 * r
        out.append(TransferFunction(scalars, colors, ext, domain=tf.domain))
    return out


def kernel_times(*, n=256, length_samples=32, repeats=5):
    """Re-bake vs full bake, table work only (see the module docstring)."""
    lengths = np.linspace(1 / length_samples, 1, length_samples)
    rows = []
    for lit in (False, True):
        full_bake = bake_lit_arrays if lit else bake_arrays
        for width in ("wide", "narrow"):
            tfs = ([base_tf()] + [edited(base_tf(), 0.5 * (r + 1)) for r in range(repeats)]
                   if width == "wide" else _narrow_tfs(base_tf(), repeats))
            live = LiveTable(*tfs[0].sample(n), lengths=lengths, lit=lit)
            updates, fulls = [], []
            for tf in tfs[1:]:
                colors, tau = tf.sample(n)
                update = live.update(colors, tau)
                t0 = time.perf_counter()
                full_bake(colors, tau, lengths=lengths)
                updates.append(update.bake_ms), fulls.append(1e3 * (time.perf_counter() - t0))
            rows.append({"shading": "lit" if lit else "unlit", "edit": width, "update_ms": min(updates),
                         "full_bake_ms": min(fulls), "changed_samples": [update.lo, update.hi],
                         "updated_fraction": update.fraction})
    return rows


def _settled_diff(renderer, volume, camera, cls, sampling, ctx):
    """Largest |settled frame - cold renderer's frame| of the same TF."""
    settled = renderer.render(volume, camera, cls, sampling).image
    with Renderer(ctx=ctx) as cold:
        fresh = cold.render(volume, camera, cls, sampling).image
    return float(np.abs(settled - fresh).max())


def run(quick: bool = False) -> dict:
    n, size = (64, 128) if quick else (256, 512)
    table = dict(table_size=64, length_samples=8) if quick else {}
    repeats = 3 if quick else 6
    volume = make_volume(n)
    camera = Camera.fit(volume.extent, width=size, height=size, azimuth=30.0, elevation=20.0)
    sampling = Sampling()
    res = {"quick": quick, "volume": f"{n}^3 uint8", "image": f"{size}^2", "repeats": repeats,
           "table": f"{table.get('table_size', 256)}^2 x {table.get('length_samples', 32)}",
           "moved_point": MOVED_POINT, "cases": []}
    with Renderer() as before, Renderer(ctx=before.ctx, live_tables=True) as after:
        res["gl"] = context_info(before.ctx)
        for shading, light in (("unlit", None), ("lit", LIGHT)):
            cls = Classification(tf=base_tf(), lighting=light, **table)
            for label, renderer in (("before", before), ("after", after)):
                row, last_tf = edit_latency(renderer, volume, camera, cls, sampling, repeats)
                final = Classification(tf=last_tf, lighting=light, **table)
                row.update(shading=shading, renderer=label,
                           max_diff_vs_cold=_settled_diff(renderer, volume, camera, final, sampling,
                                                          before.ctx))
                res["cases"].append(row)
    res["kernel"] = kernel_times(n=64, length_samples=8, repeats=2) if quick else kernel_times()
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="TF edit -> next exact frame latency benchmark.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON),
                        help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="64^3 at 128^2, a 64^2 x 8 table")
    parser.add_argument("--kernel-only", action="store_true", help="only the table work, no frames")
    args = parser.parse_args(argv)
    if args.kernel_only:
        return _kernel_main(args)
    res = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{res['gl']['renderer']}: {res['volume']} at {res['image']}, table {res['table']}")
    for r in res["cases"]:
        print(f"{r['shading']:5s} {r['renderer']:6s}: draw {r['draw_ms']:7.1f} ms, edit frame "
              f"{r['edit_ms']:7.1f} ms, added {r['added_ms']:7.1f} ms (bake+upload "
              f"{r['bake_and_upload_ms']:6.1f} ms), settled vs cold {r['max_diff_vs_cold']:.1e}")
    _print_kernel(res["kernel"])
    print(f"wrote {path}")
    return 0


def _print_kernel(rows):
    for r in rows:
        print(f"{r['shading']:5s} {r['edit']:6s} edit: re-bake {r['update_ms']:7.1f} ms vs full bake "
              f"{r['full_bake_ms']:7.1f} ms ({100 * r['updated_fraction']:.0f}% of entries)")


def _kernel_main(args):
    res = {"kernel": kernel_times(), "load_average": list(os.getloadavg()), "cpu_count": os.cpu_count()}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    _print_kernel(res["kernel"])
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
