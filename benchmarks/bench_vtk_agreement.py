"""Agreement with VTK's GPU ray caster: the same data, TF, camera and sample distance.

``python3 -m benchmarks.bench_vtk_agreement [JSON] [--size PX]`` (needs ``pip install vtk``;
the MRI scenario needs ``../shared/data`` or ``$PREINT_DATA``).  Per scenario, against this
project's converged CPU reference (:func:`slicer.reference.render_reference`, tolerance
1e-4): VTK 9's ``vtkGPUVolumeRayCastMapper`` (:mod:`benchmarks.vtk_raycast`: the TF as VTK
colour and scalar opacity at unit distance 1, ``alpha_i = 1 - exp(-tau_i)``) at sample
distances of 1, 1/4 and 1/16 of the smallest voxel spacing, and this project's GL renderer
at 1 and 4 slabs per voxel (pre-integration as by default, the node-plane split, Riemann).
Metrics over RGB premultiplied colour (both over black): PSNR, max and mean abs; VTK reads
back an 8-bit framebuffer, so its agreement is capped near the reference's own 8-bit
rounding (``ceiling_8bit``; ``ceiling_8bit_floor`` for truncation); ``bias`` is the mean signed
difference over the pixels the reference covers.  Writes JSON (default ``benchmarks/results/vtk_agreement.json``)
and one picture per scenario beside it (reference, renders, error maps).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from preint import get_preset
from slicer.model.camera import Camera

from .plots import image_grid
from .records import run_record, write_json
from .vtk_raycast import load_source, vtk_images

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "vtk_agreement.json"
#: (name, source for benchmarks.vtk_raycast.load_source, preset, camera keywords)
SCENARIOS = (
    ("ct_bone_oblique", ("ct_head", (128, 128, 55)), "ct-bone",
     dict(azimuth=30.0, elevation=15.0, projection="orthographic")),
    ("ct_skin_perspective", ("ct_head", (128, 128, 55)), "ct-skin",
     dict(azimuth=-60.0, elevation=15.0, projection="perspective", fov=35.0)),
    ("mri_t1_small_oblique", ("file", "mri_t1_small.nii.gz"), "mri",
     dict(azimuth=30.0, elevation=20.0, projection="orthographic")),
)
VTK_RATES = (1.0, 4.0, 16.0)        # samples per smallest voxel spacing
OURS = {"preint": {}, "preint split": {"split": "nodes"}, "riemann": {"method": "riemann"}}
OUR_RATES = (1.0, 4.0)


def metrics(image, reference):
    """PSNR (dB), max and mean abs over the premultiplied RGB of ``image`` against ``reference``,
    and ``bias``: the mean signed difference where the reference is not empty (alpha > 1e-3)."""
    ref = np.asarray(reference, np.float64)
    d = np.asarray(image, np.float64)[..., :3] - ref[..., :3]
    mse = float(np.mean(d * d))
    covered = ref[..., 3] > 1e-3
    return {"psnr": 10 * np.log10(1.0 / mse) if mse > 0 else float("inf"),
            "max_abs": float(np.abs(d).max()), "mean_abs": float(np.abs(d).mean()),
            "bias": float(d[covered].mean()) if covered.any() else 0.0}


def _source(source):
    if source[0] != "file":
        return source
    from .suite import data_dir  # deferred: Numba (benchmarks.suite's CPU reference)
    path = data_dir() / source[1]
    return ("file", str(path)) if path.is_file() else None


def _ours(volume, camera, tf, value_range):
    from slicer.engine.renderer import Renderer, render  # deferred: moderngl, only when measuring frames
    out = {}
    with Renderer() as r:
        for name, kw in OURS.items():
            for rate in OUR_RATES:
                im = render(volume, camera, tf, rate=rate, table_size=256, scalar_range=value_range,
                            renderer=r, **kw)
                out[f"{name}, {rate:g}/voxel"] = (im.image, float(r.last_info.slab_spacing))
    return out


def scenario(name, source, preset, view, size):
    """One scenario's record and its images (``{label: RGBA}``, the reference under "reference")."""
    from slicer.reference.rays import render_reference  # deferred: Numba (the CPU reference)

    vol = load_source(source)
    cam = Camera.fit(vol.extent, width=size, height=size, target=vol.center, **view)
    tf = get_preset(preset)
    t0 = time.perf_counter()
    ref, info = render_reference(vol, cam, tf, table_size=256, tol=1e-4)
    ref_s = time.perf_counter() - t0
    lo, hi = info["range"]
    h = float(min(vol.spacing))
    renders = _ours(vol, cam, tf, (lo, hi))
    vtk = vtk_images([(source, preset, cam, h / rate, (lo, hi)) for rate in VTK_RATES])
    renders.update({f"VTK, {rate:g}/voxel": (im, h / rate) for rate, im in zip(VTK_RATES, vtk)})
    rounded, floored = np.round(ref * 255.0) / 255.0, np.floor(ref * 255.0) / 255.0
    rec = {"scenario": name, "volume": repr(vol), "preset": preset, "view": view, "size": size,
           "scalar_range": [lo, hi], "reference_step": info["step"],
           "reference_converged": bool(info["converged"]), "reference_s": round(ref_s, 1),
           "ceiling_8bit": metrics(rounded, ref), "ceiling_8bit_floor": metrics(floored, ref),
           "renders": {}}
    for label, (im, spacing) in renders.items():
        rec["renders"][label] = {"sample_distance": spacing, **metrics(im, ref)}
    for rate in OUR_RATES:        # ours against VTK at the same sample distance
        vtk_im = renders[f"VTK, {rate:g}/voxel"][0]
        rec[f"preint_vs_vtk_{rate:g}"] = metrics(renders[f"preint, {rate:g}/voxel"][0], vtk_im)
    return rec, {"reference": ref, **{k: v[0] for k, v in renders.items()}}


def _picture(images, path):
    ref = images["reference"]
    # VTK's alpha read-back is not part of the comparison: show its colour with our alpha.
    shown = {k: np.concatenate([v[..., :3], ref[..., 3:]], -1) for k, v in images.items()
             if k != "reference" and (k.startswith("VTK") or k.endswith(", 1/voxel"))}
    image_grid({"reference": ref, "renders": shown}, path, background=(0.0, 0.0, 0.0))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("json", nargs="?", default=str(DEFAULT_JSON))
    p.add_argument("--size", type=int, default=128, help="image width = height, pixels")
    args = p.parse_args(argv)
    try:
        # deferred: vtk is an optional extra
        import vtk  # noqa: F401
    except ImportError:
        raise SystemExit("bench_vtk_agreement needs VTK: pip install vtk")
    t0 = time.time()
    out, skipped = [], []
    for name, source, preset, view in SCENARIOS:
        src = _source(source)
        if src is None:
            skipped.append(f"{name}: {source[1]} not found in the data folder")
            continue
        rec, images = scenario(name, src, preset, view, args.size)
        out.append(rec)
        _picture(images, Path(args.json).with_name(f"vtk_agreement_{name}.png"))
        print(name, {k: round(v["psnr"], 1) for k, v in rec["renders"].items()}, flush=True)
    import vtk  # deferred: vtk is an optional extra
    res = run_record("bench_vtk_agreement", argv, t0, vtk=vtk.vtkVersion.GetVTKVersion(),
                     scenarios=out, skipped=skipped)
    write_json(args.json, res)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
