"""Isosurfaces (``compositing="iso"``): hit accuracy on a sphere, frame cost on the CT phantom.

``python3 -m benchmarks.bench_iso [--quick] [JSON]``.  Measured side by side in one run on
one context:

* ``sphere``: ``f = |p|`` on 64³ nodes of a unit box (spacing 1/63), iso value R = 0.3,
  48² pixels, azimuth 30°, elevation 20°.  Per projection, rate (slabs per voxel), split
  ("none": one linear segment per slab; "nodes": pieces between node planes) and jitter:
  the largest and mean radial error of the GL hits (read with the
  ``benchmarks/shaders/iso_hit_main.glsl`` instrument) against the analytic radius, and
  against the exact crossing of the trilinear field (:func:`slicer.reference.reference_iso`),
  whose own error against R is reported once (the trilinear reconstruction of ``|p|``).
  World units; the box edge is 1 (one voxel = 0.0159).
* ``cost``: the CT head phantom (:func:`slicer.io.synthetic.ct_head`, 256×256×110 int16) at
  512² (``--quick``: 256²), default view, rate 1: median frame wall time (read-back
  included) and GPU time of "iso" (bone at 400 HU; skin at -300 HU, opacity 0.35, over bone)
  (also with ``split="nodes"``, and with 32-cell bricks, empty ones skipped) and of "over"
  with ``ct-bone`` (unshaded, bricked, shaded), after a warm-up frame (tables baked and cached).  GPU times come from the renderer's timer query,
  which wraps at 2³² ns (4295 ms): longer ones are reported as None.
"""
from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time
from pathlib import Path

import numpy as np

from slicer import Camera, Classification, Isosurfaces, Lighting, Sampling, Volume
from slicer.reference.rays import reference_iso
from slicer.engine.renderer import Renderer
from slicer.io.synthetic import ct_head
from slicer.gl.context import create_context

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "iso.json"
HIT_MAIN = (Path(__file__).resolve().parent / "shaders" / "iso_hit_main.glsl").read_text()
R = 0.3
#: The renderer's timer query counts nanoseconds in 32 bits.
TIMER_WRAP_MS = 2 ** 32 / 1e6 - 1e-3
#: The phantom's two surfaces: skin (semi-transparent) over bone.
SKIN_BONE = Isosurfaces(values=[-300.0, 400.0], colors=[(0.95, 0.72, 0.6), (0.95, 0.93, 0.85)],
                        opacities=[0.35, 1.0])


def sphere_volume(n=64):
    ax = np.linspace(-0.5, 0.5, n)
    z, y, x = np.meshgrid(ax, ax, ax, indexing="ij")
    return Volume(np.sqrt(x * x + y * y + z * z).astype(np.float32), spacing=(1 / (n - 1),) * 3)


def sphere_errors(quick=False):
    vol = sphere_volume()
    rates = (1.0,) if quick else (0.25, 0.5, 1.0, 2.0)
    rows, reference = [], {}
    with Renderer(fragment_main=HIT_MAIN) as hits:
        for projection in ("orthographic", "perspective"):
            cam = Camera.fit(vol.extent, width=48, height=48, azimuth=30, elevation=20,
                             projection=projection)
            _, info = reference_iso(vol, cam, R)
            ref = info["hit_points"]
            reference[projection] = float(np.nanmax(np.abs(np.linalg.norm(ref, axis=-1) - R)))
            for rate, split, jitter in itertools.product(rates, ("none", "nodes"), (False, True)):
                img = hits.render(vol, cam, Classification(iso=R),
                                  Sampling(compositing="iso", rate=rate, jitter=jitter,
                                           split=split)).image
                hit = (img[..., 3] > 0) & np.isfinite(ref[..., 0])
                r_gl = np.linalg.norm(img[..., :3][hit], axis=-1)
                r_ref = np.linalg.norm(ref[hit], axis=-1)
                rows.append({"projection": projection, "rate": rate, "split": split,
                             "jitter": jitter, "max_abs_vs_R": float(np.max(np.abs(r_gl - R))),
                             "mean_vs_R": float(np.mean(r_gl - R)),
                             "max_abs_vs_trilinear": float(np.max(np.abs(r_gl - r_ref))),
                             "pixels": int(hit.sum()),
                             "pixels_differ": int(np.sum((img[..., 3] > 0) != np.isfinite(ref[..., 0])))})
    return {"rows": rows, "trilinear_vs_R_max": reference, "unit": "world (box edge 1, voxel 1/63)"}


def _median_frame(renderer, vol, cam, cls, sampling, repeats):
    renderer.render(vol, cam, cls, sampling)          # warm-up: programs, textures, tables
    walls, gpus = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = renderer.render(vol, cam, cls, sampling)
        walls.append(1e3 * (time.perf_counter() - t0))
        gpus.append(frame.info.gpu_time_ms)
    gpu = None if None in gpus else statistics.median(gpus)
    if gpu is not None and gpu >= TIMER_WRAP_MS:
        gpu = None
    return {"wall_ms": statistics.median(walls), "gpu_ms": gpu, "slices": frame.info.slices}


def frame_cost(quick=False, repeats=3):
    size = 256 if quick else 512
    vol = ct_head()
    cam = Camera.fit(vol, width=size, height=size, azimuth=30, elevation=15)
    cases = {
        "iso bone": (Classification(iso=400.0), Sampling(compositing="iso")),
        "iso skin+bone": (Classification(iso=SKIN_BONE), Sampling(compositing="iso")),
        "iso skin+bone split=nodes": (Classification(iso=SKIN_BONE),
                                      Sampling(compositing="iso", split="nodes")),
        "iso skin+bone bricks=32": (Classification(iso=SKIN_BONE),
                                    Sampling(compositing="iso", bricks=32)),
        "over ct-bone": (Classification(tf="ct-bone"), Sampling()),
        "over ct-bone bricks=32": (Classification(tf="ct-bone"), Sampling(bricks=32)),
        "over ct-bone shaded": (Classification(tf="ct-bone", lighting=Lighting()), Sampling()),
    }
    out = {"image": [size, size], "volume": "ct_head 256x256x110 int16", "repeats": repeats,
           "view": "default (anterior), azimuth 30, elevation 15, rate 1"}
    with Renderer() as renderer:
        for name, (cls, sampling) in cases.items():
            out[name] = _median_frame(renderer, vol, cam, cls, sampling, repeats)
            if renderer.last_info.bricks is not None:      # a bricked frame (bricks "auto": as drawn)
                info = renderer.last_info.bricks
                out[name]["bricks_drawn"] = [info.drawn, info.total]
            print(f"  {name}: {out[name]}", flush=True)
    base = out["over ct-bone"]["wall_ms"]
    out["ratio_wall_iso_skin_bone_over_unshaded"] = out["iso skin+bone"]["wall_ms"] / base
    out["ratio_wall_iso_skin_bone_over_shaded"] = (out["iso skin+bone"]["wall_ms"] /
                                                   out["over ct-bone shaded"]["wall_ms"])
    return out


def run(quick=False):
    ctx = create_context()
    renderer_name = ctx.info.get("GL_RENDERER", "?")
    ctx.release()
    return {"quick": quick, "gl_renderer": renderer_name, "sphere": sphere_errors(quick),
            "cost": frame_cost(quick)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer rates, a 256² image")
    p.add_argument("json", nargs="?", default=str(DEFAULT_JSON), help="output JSON")
    args = p.parse_args(argv)
    res = run(args.quick)
    Path(args.json).write_text(json.dumps(res, indent=1))
    print(json.dumps(res["sphere"]["trilinear_vs_R_max"]))
    for row in res["sphere"]["rows"]:
        print(row)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
