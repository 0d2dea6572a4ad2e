"""How fast does the GL renderer slice?  ``python3 -m benchmarks.bench_render [--quick] [JSON]``

Measured side by side in one run, on one context, orthographic 3/4 view of a smooth
uint8 volume (256^3 at 512^2; ``--quick``: 128^3 at 256^2), a fixed 256-sample TF:

* ``upload_ms``: creating the volume texture (3D, and one 2D stack) from host memory;
* ``bake_ms``: baking the 3D table the renderer needs (256^2 x 32 lengths, exact);
* per (slicing, method, slices): median frame time over repeats after a warm-up, as
  wall time including read-back (``ctx.finish()`` semantics: ``fbo.read`` waits for the
  GPU) and as GPU time from a timer query when the driver has one;
* slab fragments per frame: the slice polygons' projected area in pixels (orthographic:
  area x |cos| / pixel area), so fragments/s = fragments / GPU (or wall) time;
* ``ceiling``, per method: the same geometry and texture fetches with a trivial shader
  (pre-integrated: volume at front and back, one table fetch; Riemann: volume at the
  front, one TF fetch) and none of the method's arithmetic; ``fraction_of_ceiling`` =
  ceiling time / frame time.  The ceiling renderer is the product's, with the slab
  shader's ``main()`` replaced by ``benchmarks/shaders/fetch_main.glsl``
  (``Renderer(fragment_main=...)``).

Tables are cached by the renderer after the first frame of a setting, so frame times
exclude baking (reported separately).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from preint.table import bake_arrays
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.gl.context import context_info
from slicer.planning.proxy import slice_polygons
from slicer.model.options import split_options
from slicer.engine.renderer import Renderer
from slicer.model.volume import Volume

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "render.json"
FETCH_MAIN = (Path(__file__).resolve().parent / "shaders" / "fetch_main.glsl").read_text()


def make_volume(n):
    """A smooth uint8 n^3 volume (sum of a few radial waves), deterministic."""
    x = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    zz, yy, xx = np.meshgrid(x, x, x, indexing="ij", sparse=True)
    r = np.sqrt(xx * xx + yy * yy + zz * zz)
    v = 0.5 + 0.25 * np.cos(9.0 * r) + 0.2 * np.sin(5.0 * xx) * np.cos(4.0 * yy + zz)
    return Volume(np.clip(np.rint(v * 255), 0, 255).astype(np.uint8),
                  spacing=(1.0, 1.0, 1.0), name=f"waves_{n}")


def make_tf():
    return TransferFunction([0, 60, 110, 160, 210, 255],
                            [[0, 0, 0], [0.9, 0.4, 0.2], [0.2, 0.8, 0.3], [0.2, 0.4, 1.0],
                             [1.0, 1.0, 0.8], [1.0, 1.0, 1.0]],
                            [0.0, 0.02, 0.005, 0.06, 0.01, 0.2], domain=(0, 255))


def slab_fragments(renderer, volume, camera):
    """Projected pixel area of the last frame's slice polygons (orthographic)."""
    info = renderer.last_info
    normal = np.array(info["plane_normal"])
    depths = info["first_plane_depth"] + info["slab_spacing"] * np.arange(info["planes"])
    verts, counts = slice_polygons(volume.box_min, volume.box_max, normal, depths)
    area = 0.0
    for k, c in enumerate(counts):
        p = verts[k, :c]
        area += 0.5 * abs(float(np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0) @ normal))
    cos = abs(float(normal @ camera.view_direction))
    pixel = (camera.view_height / camera.height) ** 2
    return area * cos / pixel


def _frame(renderer, volume, camera, tf, repeats, **opts):
    classification, sampling = split_options(tf, **opts)
    renderer.render(volume, camera, classification, sampling)   # warm-up: programs, textures, table
    walls, gpus = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = renderer.render(volume, camera, classification, sampling)
        walls.append(1e3 * (time.perf_counter() - t0))
        gpus.append(frame.info.gpu_time_ms)
    gpu = statistics.median(gpus) if all(g is not None for g in gpus) else None
    return statistics.median(walls), gpu


def run(quick: bool = False) -> dict:
    n, size = (128, 256) if quick else (256, 512)
    slice_counts = (64, 128) if quick else (64, 128, 256, 512)
    repeats = 3 if quick else 7
    volume, tf = make_volume(n), make_tf()
    camera = Camera.fit(volume.extent, width=size, height=size, azimuth=30.0, elevation=20.0)
    res = {"quick": quick, "volume": f"{n}^3 uint8", "image": f"{size}^2", "repeats": repeats}
    with Renderer() as renderer, Renderer(ctx=renderer.ctx, fragment_main=FETCH_MAIN) as ceiling:
        res["gl"] = context_info(renderer.ctx)
        # Upload: a fresh data array forces a new texture each time.
        ups3, ups2 = [], []
        with renderer.ctx:  # outside render() the renderer's context is not made current for us
            for _ in range(2 if quick else 3):
                fresh = Volume(volume.data.copy(), spacing=volume.spacing)
                t0 = time.perf_counter()
                renderer.resources.volume_texture(fresh)
                renderer.ctx.finish()
                ups3.append(1e3 * (time.perf_counter() - t0))
                t0 = time.perf_counter()
                renderer.resources.stack_texture(fresh, 2)
                renderer.ctx.finish()
                ups2.append(1e3 * (time.perf_counter() - t0))
        res["upload_ms"] = {"3d": statistics.median(ups3), "2d_stack": statistics.median(ups2)}
        colors, tau = tf.sample(256)
        lengths = np.linspace(1.0 / 32, 1.0, 32)
        bake_arrays(colors, tau, lengths=lengths)                # compile / cache load
        t0 = time.perf_counter()
        bake_arrays(colors, tau, lengths=lengths)
        res["bake_ms"] = 1e3 * (time.perf_counter() - t0)

        rows = []
        for slicing in ("3d", "2d"):
            for slices in slice_counts:
                for method in ("preint", "riemann"):
                    ceiling_wall, ceiling_gpu = _frame(ceiling, volume, camera, tf, repeats,
                                                       slicing=slicing, slices=slices, method=method)
                    frags = slab_fragments(ceiling, volume, camera)
                    wall, gpu = _frame(renderer, volume, camera, tf, repeats, slicing=slicing,
                                       slices=slices, method=method)
                    t = gpu if gpu is not None else wall
                    t_ceiling = ceiling_gpu if ceiling_gpu is not None else ceiling_wall
                    rows.append({
                        "slicing": slicing, "method": method, "slices": slices,
                        "frame_wall_ms": wall, "frame_gpu_ms": gpu,
                        "slab_fragments": frags, "fragments_per_s": frags / (t / 1e3),
                        "ceiling_wall_ms": ceiling_wall, "ceiling_gpu_ms": ceiling_gpu,
                        "fraction_of_ceiling": t_ceiling / t,
                    })
        res["frames"] = rows
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description="GL texture-slicing renderer speed benchmark.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON),
                        help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="128^3 at 256^2, fewer slice counts")
    args = parser.parse_args(argv)
    res = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{res['gl']['renderer']}: {res['volume']} at {res['image']}, upload "
          f"{res['upload_ms']['3d']:.1f} ms (3d) / {res['upload_ms']['2d_stack']:.1f} ms (2d stack), "
          f"table bake {res['bake_ms']:.1f} ms")
    for r in res["frames"]:
        gpu = "-" if r["frame_gpu_ms"] is None else f"{r['frame_gpu_ms']:.1f}"
        print(f"{r['slicing']} {r['method']:8s} {r['slices']:4d} slices: wall {r['frame_wall_ms']:8.1f} ms, "
              f"gpu {gpu} ms, {r['fragments_per_s'] / 1e6:8.1f} Mfrag/s, "
              f"{100 * r['fraction_of_ceiling']:5.1f}% of ceiling")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
