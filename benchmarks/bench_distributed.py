"""Distributed rendering on Dask: frame time with 1 and 2 workers, bytes, compositing, memory.

``python3 -m benchmarks.bench_distributed [JSON] [--quick] [--shape N] [--image W H]
[--frames F] [--blocks BX BY BZ] [--workers 1 2] [--dir DIR]``.

Volume: the CT phantom (:func:`slicer.io.synthetic.ct_head`, int16 HU) made at ``N/2`` nodes
per axis and upsampled to ``N-1`` (linear, node-doubling, written slab by slab) into a
``.npy`` file that every worker memory-maps itself (``slicer.engine.distributed.volume_file``):
511³ int16 = 254 MiB by default.  Preset ct-bone, rate 1, 32-cell bricks with skipping,
an oblique orthographic view.

For each worker count: a ``LocalCluster`` of that many processes, one thread each,
``LP_NUM_THREADS=1`` and ``NUMBA_NUM_THREADS=1`` per worker (this machine has 2 cores:
1 and 2 workers compare like for like); one warm-up frame (context, shaders, table bake,
texture upload), then ``F`` timed frames: median frame wall time on the client, per
worker and frame the bytes read (volume texture and brick ranges: 0 once cached) and
sent (the block images), the client's compositing time, and RssAnon of the client and
of every worker after the frames.  The same frame on one process in this script
(``LP_NUM_THREADS=1``, the same bricked Sampling) gives the baseline and the image
difference distributed vs single-process bricked.  ``--block-texture window`` (default):
each task's texture is its block plus apron; ``volume``: the whole volume per worker.  Writes JSON (default
``benchmarks/results/distributed.json``).
"""
from __future__ import annotations

import os

os.environ.setdefault("LP_NUM_THREADS", "1")       # the baseline's context, made below
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from preint import get_preset  # noqa: E402
from slicer.io.readers import load_volume  # noqa: E402
from slicer.io.synthetic import ct_head  # noqa: E402
from slicer.model.camera import Camera  # noqa: E402
from slicer.model.options import Classification, Sampling  # noqa: E402
from slicer.engine import distributed as sd  # noqa: E402
from slicer.engine.distributed import volume_file  # noqa: E402

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "distributed.json"


def make_volume(path, n):
    """The CT phantom at ``n // 2`` nodes, upsampled to ``2 (n // 2) - 1`` per axis into ``path`` (.npy)."""
    base = ct_head(shape=(n // 2,) * 3)
    a = base.data.astype(np.float32)
    m = 2 * a.shape[0] - 1
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.int16, shape=(m, m, m))

    def up(arr, axis):
        shape = list(arr.shape)
        shape[axis] = 2 * shape[axis] - 1
        res = np.empty(shape, np.float32)
        idx = [slice(None)] * arr.ndim
        idx[axis] = slice(0, None, 2)
        res[tuple(idx)] = arr
        idx[axis] = slice(1, None, 2)
        res[tuple(idx)] = 0.5 * (np.take(arr, range(arr.shape[axis] - 1), axis=axis)
                                 + np.take(arr, range(1, arr.shape[axis]), axis=axis))
        return res

    for z in range(a.shape[0]):
        lo = a[z]
        hi = a[min(z + 1, a.shape[0] - 1)]
        plane = up(up(lo, 0), 1)
        out[2 * z] = np.rint(plane)
        if 2 * z + 1 < m:
            out[2 * z + 1] = np.rint(0.5 * (plane + up(up(hi, 0), 1)))
    out.flush()
    spacing = tuple(s / 2 for s in base.spacing)
    del out
    return spacing


def _scene(path, spacing, image):
    volume = load_volume(path, spacing=spacing)
    camera = Camera.fit(volume.extent, width=image[0], height=image[1], azimuth=35.0, elevation=25.0,
                        target=volume.center)
    return (volume, volume_file(path, spacing=spacing), camera,
            Classification(tf=get_preset("ct-bone"), table_size=256), Sampling(bricks=32))


def _cluster_run(workers, scene, blocks, frames, texture):
    import distributed  # deferred: the optional distributed extra
    source, camera, cls, sampling = scene
    kw = dict(client=None, blocks=blocks, block_texture=texture)
    with sd.local_cluster(workers) as cluster, distributed.Client(cluster) as client:
        kw["client"] = client
        t0 = time.perf_counter()
        warm = sd.render(source, camera, cls, sampling, **kw)
        warm_s = time.perf_counter() - t0
        infos, image = [], None
        load = [os.getloadavg()[0]]
        for _ in range(frames):
            frame = sd.render(source, camera, cls, sampling, **kw)
            infos.append(frame.info.distributed)
            image = frame.image
        load.append(os.getloadavg()[0])
        rss = {pid: sd.rss_anon(pid) for pid in client.run(os.getpid).values()}
        tree_t0 = time.perf_counter()
        sd.render(source, camera, cls, sampling, reduce="tree", **kw)
        tree_ms = 1e3 * (time.perf_counter() - tree_t0)
    per_worker = {}
    for info in infos:
        for t in info.tasks:
            w = per_worker.setdefault(t["pid"], {"tasks": 0, "bytes_read": 0, "bytes_sent": 0,
                                                 "render_ms": [], "cpu_ms": []})
            w["tasks"] += 1
            w["bytes_read"] += t["bytes_read"]
            w["bytes_sent"] += t["bytes_sent"]
            w["render_ms"].append(t["render_ms"])
            w["cpu_ms"].append(t["cpu_ms"])
    for w in per_worker.values():
        w["tasks_per_frame"] = w.pop("tasks") / frames
        w["bytes_read_per_frame"] = w.pop("bytes_read") / frames
        w["bytes_sent_per_frame"] = w.pop("bytes_sent") / frames
        w["median_task_ms"] = statistics.median(w.pop("render_ms"))
        w["median_task_cpu_ms"] = statistics.median(w.pop("cpu_ms"))
    warm_read = {}
    for t in warm.info.distributed.tasks:
        warm_read[t["pid"]] = warm_read.get(t["pid"], 0) + t["bytes_read"]
    return image, {
        "workers": workers, "blocks": list(blocks), "block_texture": texture,
        "load_average_1min_before_after": load, "warmup_frame_s": warm_s,
        "frame_ms": [i.frame_ms for i in infos],
        "median_frame_ms": statistics.median(i.frame_ms for i in infos),
        "composite_ms": statistics.median(i.composite_ms for i in infos),
        "tree_reduce_frame_ms": tree_ms,
        "warmup_bytes_read_per_worker": {str(k): v for k, v in warm_read.items()},
        "per_worker": {str(k): v for k, v in per_worker.items()},
        "client_rss_anon": infos[-1].client_rss_anon,
        "worker_rss_anon": {str(k): v for k, v in rss.items()},
    }


def _baseline(volume, camera, cls, sampling, frames):
    from slicer.engine.renderer import Renderer  # deferred: moderngl, for the single-process baseline
    with Renderer() as r:
        r.render(volume, camera, cls, sampling)
        times, cpu = [], []
        for _ in range(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            image = r.render(volume, camera, cls, sampling).image
            times.append(1e3 * (time.perf_counter() - t0))
            cpu.append(1e3 * (time.process_time() - c0))
    return image, statistics.median(times), statistics.median(cpu)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    p.add_argument("--quick", action="store_true", help="128^3 volume, 96x96 image, 1 frame")
    p.add_argument("--shape", type=int, default=512)
    p.add_argument("--image", type=int, nargs=2, default=(256, 256))
    p.add_argument("--frames", type=int, default=3)
    p.add_argument("--blocks", type=int, nargs=3, default=(2, 1, 1))
    p.add_argument("--workers", type=int, nargs="+", default=(1, 2))
    p.add_argument("--block-texture", choices=("window", "volume"), default="window")
    p.add_argument("--dir", default=None, help="where the .npy volume is written (default: a temp dir)")
    args = p.parse_args(argv)
    if args.quick:
        args.shape, args.image, args.frames = 128, (96, 96), 1
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        path = Path(tmp) / f"ct_head_{args.shape}.npy"
        t0 = time.perf_counter()
        spacing = make_volume(path, args.shape)
        make_s = time.perf_counter() - t0
        volume, source, camera, cls, sampling = _scene(path, spacing, args.image)
        base_image, base_ms, base_cpu_ms = _baseline(volume, camera, cls, sampling, args.frames)
        runs = []
        for workers in args.workers:
            image, run = _cluster_run(workers, (source, camera, cls, sampling), tuple(args.blocks),
                                      args.frames, args.block_texture)
            run["max_abs_diff_to_single_process"] = float(np.abs(image - base_image).max())
            runs.append(run)
            print(f"{workers} worker(s): median frame {run['median_frame_ms']:.0f} ms, "
                  f"compositing {run['composite_ms']:.2f} ms, diff {run['max_abs_diff_to_single_process']:.2e}")
    result = {
        "volume": {"what": f"ct_head phantom made at {args.shape // 2}^3, upsampled to "
                           f"{volume.shape_xyz} int16 (.npy, memory-mapped by each worker)",
                   "shape_xyz": list(volume.shape_xyz), "bytes": int(volume.data.nbytes),
                   "spacing": list(spacing), "make_s": make_s},
        "image": list(args.image), "preset": "ct-bone", "sampling": "rate 1, bricks 32, skip_empty",
        "view": "orthographic, azimuth 35, elevation 25",
        "per_frame_traffic_model_bytes": int(np.prod(args.blocks) * args.image[0] * args.image[1] * 16),
        "single_process_median_frame_ms": base_ms,
        "single_process_median_frame_cpu_ms": base_cpu_ms,
        "env": {"LP_NUM_THREADS": "1 per worker and baseline", "NUMBA_NUM_THREADS": "1",
                "cores": os.cpu_count()},
        "runs": runs,
        "command": "python3 -m benchmarks.bench_distributed " + " ".join(argv if argv is not None
                                                                          else sys.argv[1:]),
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2))
    print(f"single process: {base_ms:.0f} ms; wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
