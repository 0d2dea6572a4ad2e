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
``bake_and_upload_ms``: the table's share of the edited frame (TableInfo.bake_ms);
``kernel_ms`` (after only): the re-bake kernel alone; ``updated_fraction``: the share of
the table's entries the edit reached (point 3's neighbours are 50 of 255 scalars either
side: samples 60..210 change, 80 % of the entries).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.bench_render import make_volume
from preint.transfer import TransferFunction
from slicer.camera import Camera
from slicer.context import context_info
from slicer.lighting import Lighting
from slicer.options import Classification, Sampling
from slicer.renderer import Renderer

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
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="TF edit -> next exact frame latency benchmark.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON),
                        help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="64^3 at 128^2, a 64^2 x 8 table")
    args = parser.parse_args(argv)
    res = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{res['gl']['renderer']}: {res['volume']} at {res['image']}, table {res['table']}")
    for r in res["cases"]:
        print(f"{r['shading']:5s} {r['renderer']:6s}: draw {r['draw_ms']:7.1f} ms, edit frame "
              f"{r['edit_ms']:7.1f} ms, added {r['added_ms']:7.1f} ms (bake+upload "
              f"{r['bake_and_upload_ms']:6.1f} ms), settled vs cold {r['max_diff_vs_cold']:.1e}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
