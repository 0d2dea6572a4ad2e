"""What does clipping cost?  ``python3 -m benchmarks.bench_clip [--quick] [JSON]``

The CT phantom (``slicer.io.synthetic.ct_head``, 256x256x110; ``--quick``: half size) at
256^2 (``--quick``: 128^2), orthographic 3/4 view, ``ct-bone``, 3D slicing at rate 1,
pre-integrated "over"; measured side by side on one renderer (tables cached):

* ``none``: no clipping (the frame of today);
* ``corner``: one plane that cuts off only a corner of the box: the CLIP shader and
  the clipped geometry, but (almost) the same fragments: the clip test's own cost;
* ``half``: a sagittal plane through the centre (half the volume drawn);
* ``crop``: a crop box (six half-spaces) a little inside the box;
* ``six``: six planes each cutting off a corner: the longest clip loop.

Per case: median wall time per frame (with read-back), GPU time (timer query) and the
GL-free plan's time (``slicer.planning``: slice polygons cut by Sutherland-Hodgman, the
clipped polyhedron), and the ratio to ``none``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from preint.tfio import load_tf
from slicer import Camera, Clipping, plan
from slicer.model.options import Classification, Sampling
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import ct_head

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "clip.json"


def cases(volume):
    """Name -> Clipping (None: unclipped), in world coordinates around the volume's centre."""
    c, half = np.asarray(volume.center), 0.5 * np.asarray(volume.extent)
    corner_dirs = [np.array(s, float) / np.sqrt(3) for s in
                   ((1, 1, 1), (-1, 1, 1), (1, -1, 1), (1, 1, -1), (-1, -1, 1), (-1, 1, -1))]

    def corner_cut(n):        # keep n . p >= d, cutting 5 % off the corner in direction -n
        return Clipping.plane(point=c - 0.9 * np.abs(half) @ np.abs(n) * n, normal=n)

    box = np.stack([c - 0.9 * half, c + 0.9 * half], axis=1)       # x0 x1 y0 y1 z0 z1
    return {"none": None,
            "corner": Clipping(planes=[corner_cut(corner_dirs[0])]),
            "half": Clipping(planes=[Clipping.plane(point=c, normal=(-1.0, 0.0, 0.0))]),
            "crop": Clipping(crop=tuple(box.ravel()), crop_units="world"),
            "six": Clipping(planes=[corner_cut(n) for n in corner_dirs])}


def measure(renderer, volume, camera, cls, named, repeats):
    """Per case: median wall/GPU/plan times; the cases interleaved in each repeat (load drifts)."""
    samplings = {name: Sampling(clipping=clipping) for name, clipping in named.items()}
    for sampling in samplings.values():
        renderer.render(volume, camera, cls, sampling)      # warm-up: programs, table
    times = {name: ([], [], []) for name in samplings}
    for _ in range(repeats):
        for name, sampling in samplings.items():
            walls, gpus, plans = times[name]
            t0 = time.perf_counter()
            frame = renderer.render(volume, camera, cls, sampling)
            walls.append(1e3 * (time.perf_counter() - t0))
            if frame.info.gpu_time_ms is not None:
                gpus.append(frame.info.gpu_time_ms)
            t0 = time.perf_counter()
            plan(volume, camera, sampling)
            plans.append(1e3 * (time.perf_counter() - t0))
    out = {}
    for name, (walls, gpus, plans) in times.items():
        fp = plan(volume, camera, samplings[name])
        out[name] = dict(wall_ms=statistics.median(walls),
                         gpu_ms=statistics.median(gpus) if gpus else None,
                         plan_ms=statistics.median(plans), triangles=fp.triangles,
                         halfspaces=len(fp.region.halfspaces))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    shape, size = ((128, 128, 55), 128) if args.quick else ((256, 256, 110), 256)
    volume = ct_head(shape=shape)
    camera = Camera.fit(volume.extent, width=size, height=size, azimuth=35.0, elevation=25.0,
                        target=tuple(volume.center))
    cls = Classification(tf=load_tf("ct-bone"))
    out = {"volume": list(volume.shape_xyz), "image": [size, size], "cases": {}}
    with Renderer() as renderer:
        out["cases"] = measure(renderer, volume, camera, cls, cases(volume), args.repeats)
        out["device"] = renderer.ctx.info.get("GL_RENDERER")
    base = out["cases"]["none"]
    for name, row in out["cases"].items():
        row["wall_ratio"] = row["wall_ms"] / base["wall_ms"]
        if row["gpu_ms"] is not None and base["gpu_ms"]:
            row["gpu_ratio"] = row["gpu_ms"] / base["gpu_ms"]
        print(f"{name:7s} wall {row['wall_ms']:8.1f} ms ({row['wall_ratio']:.3f}x)  gpu "
              f"{row['gpu_ms'] or float('nan'):8.1f} ms ({row.get('gpu_ratio', float('nan')):.3f}x)  "
              f"plan {row['plan_ms']:6.2f} ms  {row['triangles']} triangles, "
              f"{row['halfspaces']} half-spaces")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
