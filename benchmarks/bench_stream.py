"""Streaming bricks from a large memory-mapped volume: frame time, RssAnon, bytes uploaded.

``python3 -m benchmarks.bench_stream [JSON] [--n N] [--budget-mib MIB] [--size PX] [--rate R]
[--dir DIR] [--keep]``.  Writes an ``N³`` uint8 ``.npy`` (default 2048³ = 8 GiB) into
``DIR`` (default /tmp) slice by slice through ``numpy.lib.format.open_memmap``, only the
bounding squares of a synthetic pattern (a spherical shell with a sinusoidal texture and a
solid core; the rest stays a hole of the sparse file, read back as zeros), then renders it
with :func:`slicer.load_volume` (a memory map) and a :class:`slicer.Renderer` whose
``memory_budget_bytes`` is ``--budget-mib`` (default 1024): the volume's texture (16 GiB
as R16) cannot fit, so frames stream (:mod:`slicer.gl.streaming`).

Frames: an oblique orthographic view twice (the second finds the brick ranges and geometry
cached, and whatever windows the LRU kept), then a second view.  Per frame: wall time, the
time of the brick ranges (a streamed pass over the whole memory map, first frame only), the
windows uploaded and their texel bytes, cache hits, the bytes the cache held (the driver's
footprint, evicted windows counted until ``ctx.finish()``: slicer.gl.streaming.WindowCache).
RssAnon (the process's anonymous resident memory, ``/proc/self/status``; llvmpipe's
textures live there) is sampled every 20 ms by a thread; the goal is peak RssAnon <=
budget + 1 GiB (issue 11).  The file is deleted afterwards unless ``--keep``.  Writes JSON
(default ``benchmarks/results/stream.json``) and the first frame as a PNG next to it.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import threading
import time
from pathlib import Path

import numpy as np
from PIL import Image

import slicer
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "stream.json"
GIB = 2 ** 30


def rss_anon_bytes():
    """This process's RssAnon (bytes) from /proc/self/status (None where there is none)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("RssAnon:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class PeakSampler:
    """A thread sampling RssAnon every ``interval`` s; ``peak`` is the largest seen."""

    def __init__(self, interval=0.02):
        self.interval, self.peak, self._stop = interval, rss_anon_bytes() or 0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(self.interval):
            self.peak = max(self.peak, rss_anon_bytes() or 0)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_anon_bytes() or 0)


def write_volume(path, n):
    """Write the ``n³`` uint8 pattern to ``path`` (.npy), slice by slice; seconds taken."""
    t0 = time.perf_counter()
    mm = np.lib.format.open_memmap(path, mode="w+", dtype=np.uint8, shape=(n, n, n))
    c, shell, width, core = (n - 1) / 2, 0.35 * n, max(0.01 * n, 3.0), 0.08 * n
    for z in range(n):
        dz = z - c
        r = np.sqrt(max((shell + width) ** 2 - dz * dz, 0.0))
        if r <= 0:
            continue
        lo, hi = int(max(np.floor(c - r), 0)), int(min(np.ceil(c + r) + 1, n))
        y, x = np.ogrid[lo:hi, lo:hi]
        d = np.sqrt((x - c) ** 2 + (y - c) ** 2 + dz * dz, dtype=np.float32)
        block = np.zeros(d.shape, np.uint8)
        on_shell = np.abs(d - shell) <= width
        texture = 160 + 60 * np.sin(x * (12 / n * np.pi)) * np.cos(y * (8 / n * np.pi))
        block[on_shell] = np.broadcast_to(texture, d.shape)[on_shell].astype(np.uint8)
        block[d <= core] = 120
        mm[z, lo:hi, lo:hi] = block
    mm.flush()
    del mm
    return time.perf_counter() - t0


def _tf():
    return TransferFunction([0.0, 80.0, 140.0, 255.0],
                            [[0, 0, 0], [0.9, 0.6, 0.3], [1.0, 0.9, 0.7], [1, 1, 1]],
                            [0.0, 0.0, 0.05, 0.2], name="stream-bench")


def _frame_record(frame, seconds):
    s, b = frame.info.streaming, frame.info.bricks
    return {"wall_s": round(seconds, 3), "reason": s.reason, "uploads": s.uploads,
            "uploaded_bytes": s.uploaded_bytes, "uploaded_mib": round(s.uploaded_bytes / 2 ** 20, 1),
            "hits": s.hits, "finishes": s.finishes, "cached_bytes": s.cached_bytes,
            "peak_cached_bytes": s.peak_bytes,
            "budget_bytes": s.budget_bytes, "bricks": {"size": b.size, "total": b.total,
                                                       "drawn": b.drawn, "skipped": b.skipped,
                                                       "ranges_ms": round(b.ranges_ms, 1),
                                                       "geometry_ms": round(b.geometry_ms, 1)},
            "rss_anon_after": rss_anon_bytes()}


def render_frames(path, *, budget, size, rate):
    """Load the memory map, render 3 frames; ``(records, first image, volume facts)``."""
    vol = slicer.load_volume(path)
    base = vol.data
    while getattr(base, "base", None) is not None and not isinstance(base, np.memmap):
        base = base.base
    facts = {"shape_xyz": list(vol.shape_xyz), "dtype": vol.data.dtype.name,
             "file_bytes": os.path.getsize(path), "memory_mapped": isinstance(base, np.memmap)}
    cls = Classification(tf=_tf(), table_size=256)
    sampling = Sampling(rate=rate)
    views = [dict(azimuth=35.0, elevation=25.0), dict(azimuth=35.0, elevation=25.0),
             dict(azimuth=-60.0, elevation=10.0)]
    records, first = [], None
    with slicer.Renderer() as r:
        r.memory_budget_bytes = budget
        facts["gl_renderer"] = r.ctx.info["GL_RENDERER"]
        for view in views:
            cam = Camera.fit(vol.extent, width=size, height=size, target=vol.center, **view)
            t0 = time.perf_counter()
            frame = r.render(vol, cam, cls, sampling)
            records.append({"view": view, **_frame_record(frame, time.perf_counter() - t0)})
            if first is None:
                first = frame.image
            print(f"frame {len(records)}: {records[-1]['wall_s']} s, uploaded "
                  f"{records[-1]['uploaded_mib']} MiB in {records[-1]['uploads']} windows, "
                  f"hits {records[-1]['hits']}, RssAnon {rss_anon_bytes() / GIB:.2f} GiB", flush=True)
    return records, first, facts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("json", nargs="?", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--n", type=int, default=2048, help="nodes per axis (default 2048: 8 GiB)")
    ap.add_argument("--budget-mib", type=int, default=1024)
    ap.add_argument("--size", type=int, default=256, help="image width and height")
    ap.add_argument("--rate", type=float, default=0.5, help="slabs per voxel")
    ap.add_argument("--dir", type=Path, default=Path("/tmp"))
    ap.add_argument("--keep", action="store_true", help="keep the .npy file")
    args = ap.parse_args(argv)
    need = args.n ** 3
    free = shutil.disk_usage(args.dir).free
    if free < need + 4 * GIB:
        print(f"bench_stream: {args.dir} has {free / GIB:.1f} GiB free, the volume needs "
              f"{need / GIB:.1f} GiB + 4 GiB of margin; use --dir or a smaller --n", file=sys.stderr)
        return 2
    path = args.dir / f"bench_stream_{args.n}.npy"
    budget = args.budget_mib * 2 ** 20
    baseline = rss_anon_bytes()
    try:
        write_s = write_volume(path, args.n)
        print(f"wrote {path} ({need / GIB:.2f} GiB, {write_s:.1f} s)", flush=True)
        with PeakSampler() as sampler:
            records, image, facts = render_frames(path, budget=budget, size=args.size, rate=args.rate)
    finally:
        if not args.keep and path.exists():
            path.unlink()
    peak = sampler.peak
    goal = budget + GIB
    out = {"command": " ".join(["python3 -m benchmarks.bench_stream", *(argv or sys.argv[1:])]),
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "volume": {**facts, "write_s": round(write_s, 1)},
           "image": [args.size, args.size], "rate": args.rate, "budget_bytes": budget,
           "frames": records, "rss_anon": {"before_bytes": baseline, "peak_bytes": peak,
                                           "peak_gib": round(peak / GIB, 3),
                                           "goal_bytes": goal, "passed": bool(peak <= goal)}}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    _save_png(image, args.json.with_suffix(".png"))
    print(f"peak RssAnon {peak / GIB:.2f} GiB (goal <= {goal / GIB:.2f} GiB: "
          f"{'passed' if peak <= goal else 'FAILED'}); wrote {args.json}")
    return 0 if peak <= goal else 1


def _save_png(image, path):
    rgb = np.clip(image[..., :3] + (1 - image[..., 3:4]) * 0.0, 0, 1)
    Image.fromarray((rgb * 255 + 0.5).astype(np.uint8)).save(path)


if __name__ == "__main__":
    sys.exit(main())
