"""Zarr read amplification for bricks vs chunks, and the pyramid levels chosen at three zooms.

A brick of ``B`` cells is drawn from its ``B + 1`` nodes per axis plus the
apron that filtering needs (``slicer.planning.bricks.apron_nodes``: segments that run
into the next brick, ``ceil(reach / s) + 1`` nodes each side).  Reading that
block from a store chunked by ``C`` fetches every chunk it touches, so

* ``amp_rendered`` = bytes read from the store / bytes of the brick's own cells (``B^3``),
* ``amp_requested`` = bytes read / bytes of the block asked for (nodes + apron),

measured by a counting store (:class:`slicer.io.readers.zarr_files.CountingStore`)
around an uncompressed store (store bytes = decoded chunk bytes) and checked
against the chunks each block touches, computed on paper; bricks are read in
the visibility order of an oblique view, without and with the LazyArray's
decoded-chunk cache: a quarter of the volume (as for a volume 4x the default cache) and
:data:`slicer.model.lazy.CHUNK_CACHE_BYTES`.  One compressed
(zarr's default codec) run gives the bytes actually moved for the CT phantom.

Then a 3-level OME-Zarr pyramid of the same data: the level chosen
(:mod:`slicer.planning.lod`) for a 512-pixel image fitting the volume, and 4x and 8x zoomed out,
each frame rendered (256^2, so llvmpipe stays quick: the pixel size of the
512 image is kept by scaling view_height) with the bytes it read.

Run: ``python3 -m benchmarks.bench_zarr [JSON] [--shape X Y Z] [--chunks ...] [--bricks ...]``
(default 256^3 CT phantom int16 = 32 MiB; results in ``benchmarks/results/zarr.json``).
``--large 2048`` instead writes a 2048^3 uint8 (8 GiB) 4-level pyramid of a procedural
pattern slab by slab, opens it and draws the levels chosen at three zooms (levels over 512^3
are chosen but not drawn: one texture cannot hold 8 GiB; streaming is issue 11's)
(``benchmarks/results/zarr_large.json``).
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from preint import get_preset
from slicer.io.readers.zarr_files import CountingStore, read_zarr
from slicer.io.synthetic import ct_head
from slicer.model.camera import Camera
from slicer.model.lazy import CHUNK_CACHE_BYTES
from slicer.model.options import Classification, Sampling
from slicer.model.volume import Volume, read_block
from slicer.planning.bricks import apron_nodes, brick_grid, visibility_order
from slicer.planning.frameplan import box_view
from slicer.planning.lod import level_volume, pixel_size

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "zarr.json"
#: The volume drawn 1x, 4x and 8x smaller than fitting the image.
ZOOMS_OUT = (1.0, 4.0, 8.0)
#: The large volume drawn 4x and 2x magnified and fitting the 512-pixel image (levels 0, 1, 2 at 2048^3).
LARGE_ZOOMS = (4.0, 2.0, 1.0)


def _store(path, *, read_only=True):
    from zarr.storage import LocalStore  # deferred: zarr is an optional extra

    return CountingStore(LocalStore(str(path), read_only=read_only))


def write_level(group, name, data, chunk, compressed):
    """One array ``name`` of ``group`` holding ``data`` (chunks ``chunk``^3, uncompressed unless asked)."""
    kwargs = {} if compressed else {"compressors": None}
    arr = group.create_array(name, shape=data.shape, dtype=data.dtype, chunks=(chunk,) * 3, **kwargs)
    arr[:] = data
    return arr


def chunks_touched(lo, hi, chunk):
    """Chunks of edge ``chunk`` a block of nodes ``lo..hi`` (inclusive, per axis) overlaps."""
    return math.prod(h // chunk - l // chunk + 1 for l, h in zip(lo, hi))


def amplification(path, volume, brick, chunk, apron, cache_bytes=0):
    """Read every brick (+ apron) of ``volume`` stored at ``path`` in a frame's visibility order.

    ``cache_bytes``: the LazyArray's decoded-chunk LRU cache (0: none, each block read
    straight from the store).  Returns the byte counts.
    """
    store = _store(path)
    lazy = read_zarr(store, spacing=volume.spacing)
    lazy.data.cache_bytes = int(cache_bytes)
    grid = brick_grid(volume, brick)
    cam = Camera.fit(lazy.extent, width=256, height=256, azimuth=30.0, elevation=20.0, target=lazy.center)
    order = visibility_order(grid, box_view(lazy, cam), cam.projection)
    n = np.array(volume.shape_xyz)
    item = volume.data.dtype.itemsize
    store.counts.reset()
    requested = predicted = rendered = 0
    t0 = time.perf_counter()
    for lo, hi in zip(grid.node_lo[order], grid.node_hi[order]):
        a, b = np.maximum(lo - apron, 0), np.minimum(hi + apron, n - 1)
        block = read_block(lazy, a, b)
        requested += block.nbytes
        rendered += int(np.prod(hi - lo)) * item
        predicted += chunks_touched(a[::-1], b[::-1], chunk) * chunk ** 3 * item
    seconds = time.perf_counter() - t0
    read = store.counts.chunk_bytes()
    unique = store.counts.unique_chunk_bytes()
    return dict(chunk=chunk, brick=brick, apron=int(np.max(apron)), bricks=int(grid.n), rendered_bytes=rendered,
                requested_bytes=requested, read_bytes=int(read), predicted_bytes=int(predicted),
                amp_rendered=read / rendered, amp_requested=read / requested,
                unique_chunk_bytes=int(unique), amp_unique_chunks=unique / rendered,
                cache_bytes=int(cache_bytes),
                store_reads=store.counts.reads, seconds=seconds)


def _write_pyramid(path, volume, chunk):
    import zarr  # deferred: zarr is an optional extra

    g = zarr.open_group(str(path), mode="w")
    datasets, level = [], volume
    for k in range(3):
        write_level(g, str(k), np.asarray(level.data), chunk, compressed=True)
        s = np.array(level.spacing)[::-1]
        t = 0.5 * (2 ** k - 1) * np.array(volume.spacing)[::-1]
        datasets.append({"path": str(k), "coordinateTransformations": [
            {"type": "scale", "scale": s.tolist()}, {"type": "translation", "translation": t.tolist()}]})
        level = level.downsample(2)
    g.attrs["ome"] = {"version": "0.5", "multiscales": [{"axes": [
        {"name": a, "type": "space", "unit": "millimeter"} for a in "zyx"], "datasets": datasets}]}


def lod_frames(path, size=512, render_size=256):
    """Level chosen and bytes read per zoom-out factor (:data:`ZOOMS_OUT`) for a ``size``-pixel image."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    store = _store(path)
    pyr = read_zarr(store)
    cls = Classification(tf=get_preset("ct-bone"), table_size=128)
    out = []
    with Renderer() as r:
        for zoom in ZOOMS_OUT:
            cam = Camera.fit(pyr.extent, width=size, height=size, azimuth=30.0, elevation=20.0,
                             target=pyr.center, zoom=1.0 / zoom)   # zoom < 1: the volume looks smaller
            small = cam.replace(width=render_size, height=render_size,
                                view_height=cam.view_height * render_size / size)
            store.counts.reset()
            t0 = time.perf_counter()
            info = r.render(pyr, small, cls, Sampling()).info
            ms = 1e3 * (time.perf_counter() - t0)
            t0 = time.perf_counter()
            r.render(pyr, small, cls, Sampling())           # warm: texture and table cached
            warm_ms = 1e3 * (time.perf_counter() - t0)
            lv = pyr.levels[info.level]
            out.append(dict(zoom_out=zoom, image=size, pixel_mm=pixel_size(pyr, cam), level=info.level,
                            level_shape_xyz=lv.shape_xyz, level_spacing=lv.spacing,
                            read_bytes=store.counts.chunk_bytes(), level_bytes=lv.data.nbytes,
                            first_frame_ms=ms, warm_frame_ms=warm_ms, slab_spacing=info.slab_spacing))
    return out


def shells(z, y, x):
    """uint8 test pattern on node coordinates in [-1, 1]: nested shells with a ripple (separable, cheap)."""
    r2 = (z * z)[:, None, None] + (y * y)[None, :, None] + (x * x)[None, None, :]
    ripple = (np.cos(9 * z)[:, None, None] + np.cos(7 * y)[None, :, None]
              + np.cos(5 * x)[None, None, :]).astype(np.float32)
    value = np.float32(255) * (np.float32(0.5) + np.float32(0.5) * np.cos(np.float32(24) * r2 + ripple))
    value[r2 > 1] = 0
    return value.astype(np.uint8)


def write_large(path, n, chunk=64, levels=4):
    """An OME-Zarr 0.5 pyramid of :func:`shells` at n^3 uint8 (zarr's default codec), slab by slab.

    Level k samples the same function at its own nodes (spacing 2^k, NGFF half-voxel
    translation), so no level is read back to make the next.  Returns seconds per level.
    """
    import zarr  # deferred: zarr is an optional extra

    g = zarr.open_group(str(path), mode="w")
    datasets, seconds = [], []
    for k in range(levels):
        m = n >> k
        t0 = time.perf_counter()
        arr = g.create_array(str(k), shape=(m, m, m), dtype="uint8", chunks=(min(chunk, m),) * 3)
        coords = np.linspace(-1, 1, n, dtype=np.float32)
        nodes = (coords.reshape(m, -1).mean(axis=1) if k else coords).astype(np.float32)
        for z0 in range(0, m, chunk):
            arr[z0:z0 + chunk] = shells(nodes[z0:z0 + chunk], nodes, nodes)
        seconds.append(time.perf_counter() - t0)
        datasets.append({"path": str(k), "coordinateTransformations": [
            {"type": "scale", "scale": [2.0 ** k] * 3},
            {"type": "translation", "translation": [0.5 * (2 ** k - 1)] * 3}]})
        print(f"large: level {k} {m}^3 written in {seconds[-1]:.0f} s")
    g.attrs["ome"] = {"version": "0.5", "multiscales": [{"axes": [
        {"name": a, "type": "space", "unit": "micrometer"} for a in "zyx"], "datasets": datasets}]}
    return seconds


def large_case(tmp, n, draw_max_nodes=512 ** 3):
    """Write the n^3 pyramid, open it (metadata only) and draw three zooms; levels over
    ``draw_max_nodes`` nodes are chosen but not drawn (a 2048^3 level 0 is 8 GiB: one texture
    cannot hold it, and llvmpipe on 2 shared cores would take minutes for 1024^3)."""
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    path = Path(tmp) / "large.zarr"
    written = write_large(path, n)
    disk = int(sum(f.stat().st_size for f in path.rglob("*") if f.is_file()))
    store = _store(path)
    t0 = time.perf_counter()
    pyr = read_zarr(store)
    open_s, open_bytes = time.perf_counter() - t0, store.counts.nbytes
    cls = Classification(tf=_tf_u8(), table_size=128)
    rows = []
    with Renderer() as r:
        for zoom in LARGE_ZOOMS:
            cam = Camera.fit(pyr.extent, width=512, height=512, azimuth=30.0, elevation=20.0,
                             target=pyr.center, zoom=zoom)
            lv, level = level_volume(pyr, cam)
            row = dict(zoom_in=zoom, image=512, pixel_um=1e3 * pixel_size(pyr, cam), level=level,
                       level_shape_xyz=lv.shape_xyz, level_bytes=lv.data.nbytes)
            if lv.data.size <= draw_max_nodes:
                small = cam.replace(width=256, height=256, view_height=cam.view_height / 2)
                store.counts.reset()
                t0 = time.perf_counter()
                r.render(pyr, small, cls, Sampling())
                row.update(frame_s=time.perf_counter() - t0, read_bytes=store.counts.chunk_bytes())
            rows.append(row)
            print(f"large: zoom in {zoom:g}: pixel {row['pixel_um']:.3g} um -> level {level} "
                  f"{lv.shape_xyz}" + (f", first frame {row['frame_s']:.1f} s reading "
                                        f"{row['read_bytes'] / 2**10:.1f} KiB" if "frame_s" in row else
                                        " (not drawn here)"))
    return dict(n=n, dtype="uint8", level0_bytes=n ** 3, disk_bytes=disk, write_s=written,
                open_s=open_s, open_bytes=int(open_bytes), zooms=rows)


def _tf_u8():
    return get_preset("ct-bone").with_domain(0, 255)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="?", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--shape", type=int, nargs=3, default=(256, 256, 256), metavar=("X", "Y", "Z"))
    ap.add_argument("--chunks", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--bricks", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--reach", type=float, default=math.sqrt(3),
                    help="the longest segment in spacings (apron = ceil(reach) + 1 nodes)")
    ap.add_argument("--large", type=int, default=0, metavar="N",
                    help="instead: write an N^3 uint8 pyramid (N a power of 2; 2048: 8 GiB), open it "
                         "and draw three zooms (results/zarr_large.json)")
    ap.add_argument("--tmp", default=None, help="folder for the large pyramid (default: the system's)")
    args = ap.parse_args(argv)

    import zarr  # deferred: zarr is an optional extra

    if args.large:
        return _main_large(args)

    ct = ct_head(shape=tuple(args.shape))
    volume = Volume(np.ascontiguousarray(ct.data), spacing=ct.spacing, name="ct_head")
    apron = apron_nodes(args.reach * min(volume.spacing), volume.spacing)
    rows, compressed = [], {}
    with tempfile.TemporaryDirectory(prefix="bench_zarr_") as tmp:
        for chunk in args.chunks:
            path = Path(tmp) / f"c{chunk}.zarr"
            _plain(path, volume, chunk, compressed=False)
            for brick in args.bricks:
                for a, cache in ((np.zeros(3, int), 0), (np.array(apron), 0),
                                 (np.array(apron), volume.data.nbytes // 4),
                                 (np.array(apron), CHUNK_CACHE_BYTES)):
                    row = amplification(path, volume, brick, chunk, a, cache)
                    rows.append(row)
                    print(f"chunk {chunk:4d} brick {brick:4d} apron {row['apron']} cache "
                          f"{cache >> 20:3d} MiB: read/rendered {row['amp_rendered']:.3f}, read/requested "
                          f"{row['amp_requested']:.3f} ({row['read_bytes'] / 2**20:.1f} MiB"
                          + (f", predicted {row['predicted_bytes'] / 2**20:.1f}" if not cache else "")
                          + f"); distinct chunks {row['amp_unique_chunks']:.3f}")
        path = Path(tmp) / "zstd.zarr"
        _plain(path, volume, 64, compressed=True)
        compressed = amplification(path, volume, 64, 64, np.array(apron), CHUNK_CACHE_BYTES)
        compressed["stored_bytes"] = int(sum(f.stat().st_size for f in path.rglob("*") if f.is_file()))
        print(f"compressed (zarr default codec), chunk 64 brick 64, cache on: read {compressed['read_bytes'] / 2**20:.1f} MiB "
              f"for {compressed['rendered_bytes'] / 2**20:.1f} MiB rendered ({compressed['amp_rendered']:.3f})")
        pyr = Path(tmp) / "pyramid.zarr"
        _write_pyramid(pyr, volume, 64)
        lod = lod_frames(pyr)
        for row in lod:
            print(f"zoom out {row['zoom_out']:g}: pixel {row['pixel_mm']:.3g} mm -> level {row['level']} "
                  f"{row['level_shape_xyz']}, read {row['read_bytes'] / 2**20:.2f} MiB (first frame: the level's "
                  f"texture unless cached), {row['first_frame_ms']:.0f} ms first, {row['warm_frame_ms']:.0f} ms warm")
    out = dict(volume=dict(name="ct_head", shape_xyz=volume.shape_xyz, dtype=volume.data.dtype.name,
                           spacing=volume.spacing, nbytes=volume.data.nbytes),
               reach_spacings=args.reach, apron=list(map(int, apron)), amplification=rows,
               compressed=compressed, lod=lod,
               machine=dict(python=platform.python_version(), zarr=zarr.__version__,
                            processor=platform.processor() or platform.machine()))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.json}")
    return 0


def _main_large(args):
    """``--large N``: only the large pyramid, its JSON next to the default one (``zarr_large.json``)."""
    import zarr  # deferred: zarr is an optional extra

    out = args.json if args.json != DEFAULT_JSON else DEFAULT_JSON.with_name("zarr_large.json")
    tmp = tempfile.mkdtemp(prefix="bench_zarr_large_", dir=args.tmp)
    try:
        result = large_case(tmp, args.large)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result["machine"] = dict(python=platform.python_version(), zarr=zarr.__version__,
                             processor=platform.processor() or platform.machine())
    out.write_text(json.dumps(result, indent=1, default=float))
    print(f"wrote {out}")
    return 0


def _plain(path, volume, chunk, *, compressed):
    """A Zarr v3 array (not a group) of ``volume.data`` at ``path``."""
    import zarr  # deferred: zarr is an optional extra

    kwargs = {} if compressed else {"compressors": None}
    arr = zarr.create_array(str(path), shape=volume.data.shape, dtype=volume.data.dtype,
                            chunks=(chunk,) * 3, **kwargs)
    arr[:] = np.asarray(volume.data)


if __name__ == "__main__":
    raise SystemExit(main())
