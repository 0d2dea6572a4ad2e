"""The benchmark suite's scenarios and the loop that measures them.

A *scenario* is one (dataset, transfer function, view): one CPU reference
image (:func:`slicer.reference.render_reference`, computed once and reused by
every method and slice count) and the GL renders measured against it.

* Datasets: the Marschner–Lobb signal (41³, the standard resolution) and, when
  the files are found (:func:`data_dir`), the two real MRI scans of
  ``../shared/data``: ``mri_t1_small`` (128×128×62, 2×2×3 mm, anisotropic) and
  ``mri_colin27_t1`` box-downsampled by 2 (91×109×91 at 2 mm, to keep the
  reference affordable).  Missing files are skipped with a note.  The CT head
  phantom (:func:`slicer.io.synthetic.ct_head`, oriented LPS, downsampled 2× to
  128×128×55 at 1.8×1.8×3 mm) with ``ct-bone``, seen along the axis and at
  azimuth 30°, elevation 15° (``oblique-30-15``), 80² pixels: thin dense shells.
* Transfer functions: one smooth and the high-frequency ``spikes`` preset
  (:func:`transfer_functions`); on MRI the spikes are rescaled to the data range.
* Views (:data:`VIEWS`): along the z axis; oblique, azimuth 30° (elevation
  20°) and azimuth 45° (elevation 35.26°: along the cube's diagonal), both
  orthographic; and the 30°/20° view in perspective (fov 30°).  The oblique
  views are raised on purpose: Marschner–Lobb is a sum of a z term and an
  (x, y) term, so along any ray with no y component its trilinear scalar is
  exactly linear in every cell, which would favour the linear-segment methods.
* Methods: :data:`benchmarks.quality.METHODS` (pre-integration with the node
  split, ``split="nodes"``, and without it, the renderer's default: ``-plain``).
* Every scenario is also rendered at ``check_rates`` (1 and 2 slabs per voxel)
  for :func:`fidelity_check`; the rate view at ``rates`` as well.

Frame times are medians over repeats after a warm-up frame, ending each frame
with ``ctx.finish()`` (:func:`frame_time`); they depend on geometry and method,
not on the TF, so they are measured once per (dataset, view, method, slices).
"""
from __future__ import annotations

import dataclasses
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from preint.presets import get_preset
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.reference.rays import render_reference
from slicer.io.synthetic import ct_head, marschner_lobb
from slicer.io.readers import load_volume

from . import quality

__all__ = ["DATA_ENV", "VIEWS", "Config", "config", "data_dir", "datasets", "transfer_functions",
           "make_camera", "frame_options", "frame_time", "Progress", "run_suite", "fidelity_check"]

#: Environment variable naming the folder with the MRI volumes (default ``../shared/data``).
DATA_ENV = "PREINT_DATA"

#: View name → :class:`slicer.model.camera.Camera` angles and projection.
VIEWS = {
    "axis": {"azimuth": 0.0, "elevation": 0.0, "projection": "orthographic"},
    "oblique-30": {"azimuth": 30.0, "elevation": 20.0, "projection": "orthographic"},
    "oblique-45": {"azimuth": 45.0, "elevation": 35.26, "projection": "orthographic"},
    "perspective": {"azimuth": 30.0, "elevation": 20.0, "projection": "perspective"},
    "oblique-30-15": {"azimuth": 30.0, "elevation": 15.0, "projection": "orthographic"},
}

MRI_FILES = {"mri_t1_small": "mri_t1_small.nii.gz", "mri_colin27_t1": "mri_colin27_t1.nii.gz"}


@dataclasses.dataclass(frozen=True)
class Config:
    """What one run measures (see :func:`config`)."""

    quick: bool
    sizes: dict              # dataset family ("ml", "mri") -> image width = height in pixels
    slice_counts: tuple
    rates: tuple
    views: tuple
    rate_view: str           # the view of the rate-invariance sweep
    grid: dict               # the image-grid scenario: dataset, tf, view, slices
    methods: tuple
    repeats: int             # frame-time repeats after one warm-up frame
    tol: float               # reference convergence tolerance (max channel change per halving)
    max_halvings: int
    psnr_target: float
    table_size: int
    wood: dict               # wood_grain_case options and its slice counts
    mri: bool                # include the MRI datasets when found
    colin_factor: int
    ct: bool = False         # include the CT phantom (slicer.io.synthetic.ct_head, downsampled)
    ct_factor: int = 2
    family_views: tuple = () # ((family, views), ...): views of a family other than `views`
    check_rates: tuple = (1.0, 2.0)   # slabs per voxel of the fidelity check, every scenario


def config(quick=False):
    """The full or the quick (CI smoke) configuration."""
    if quick:
        return Config(quick=True, sizes={"ml": 48, "mri": 48}, slice_counts=(16, 64),
                      rates=(0.5, 1.0, 2.0), views=("oblique-30",), rate_view="oblique-30",
                      grid={"dataset": "marschner_lobb_41", "tf": "spikes", "view": "oblique-30",
                            "slices": 16},
                      methods=tuple(m for m in quality.METHODS if not m.endswith("-plain")),
                      repeats=2, tol=1e-3, max_halvings=6,
                      psnr_target=40.0, table_size=256,
                      wood={"n": 17, "size": 48, "slices": (16, 32)}, mri=False, colin_factor=2)
    return Config(quick=False, sizes={"ml": 160, "mri": 96, "ct": 80},
                  slice_counts=(16, 32, 64, 128, 256, 512, 1024),
                  rates=(0.25, 0.5, 1.0, 1.5, 2.0), views=tuple(VIEWS), rate_view="oblique-30",
                  grid={"dataset": "marschner_lobb_41", "tf": "spikes", "view": "oblique-30",
                        "slices": 32},
                  methods=tuple(quality.METHODS), repeats=5, tol=1e-4, max_halvings=8,
                  psnr_target=40.0, table_size=256,
                  wood={"n": 33, "size": 128, "slices": (16, 32, 64, 128)}, mri=True, colin_factor=2,
                  ct=True, ct_factor=2, family_views=(("ct", ("axis", "oblique-30-15")),))


def data_dir():
    """The folder holding the MRI volumes: ``$PREINT_DATA`` or ``<repo>/../shared/data``."""
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def datasets(cfg, *, folder=None):
    """The volumes to benchmark, and notes on those skipped.

    Returns
    -------
    volumes : list of (Volume, family)
        ``family`` is "ml" or "mri" (selects the image size and the TFs).
    skipped : list of str
    """
    out = [(marschner_lobb(41), "ml")]
    skipped = []
    if cfg.ct:
        f = cfg.ct_factor
        ct = ct_head().downsample(f)
        ct.name = f"ct_head_ds{f}"          # a fresh Volume: naming it changes nothing else
        out.append((ct, "ct"))
    if not cfg.mri:
        skipped.append("MRI volumes: not part of the quick run")
        return out, skipped
    folder = Path(folder) if folder is not None else data_dir()
    for key, fname in MRI_FILES.items():
        path = folder / fname
        if not path.is_file():
            skipped.append(f"{key}: {path} not found (set {DATA_ENV} to the folder holding {fname})")
            continue
        try:
            vol = load_volume(path)
        except Exception as exc:  # nibabel missing or unreadable file: the suite goes on without it
            skipped.append(f"{key}: could not read {path}: {exc}")
            continue
        if key == "mri_colin27_t1" and cfg.colin_factor > 1:
            f = cfg.colin_factor
            vol = vol.downsample(f)
            vol = type(vol)(vol.data, spacing=vol.spacing, name=f"{key}_ds{f}", source=vol.source)
        out.append((vol, "mri"))
    return out, skipped


def _renamed(tf, name, *, extinction_scale=1.0, domain=None):
    tf = TransferFunction(tf.scalars, tf.colors, tf.extinction * extinction_scale, name=name,
                          source=tf.source, domain=tf.domain)
    return tf if domain is None else tf.with_domain(*domain)


def transfer_functions(volume, family):
    """``{label: TransferFunction}``: one smooth TF and the spikes TF for this volume.

    CT phantom (HU): the ``ct-bone`` preset alone.
    Marschner–Lobb (values 0..1, box 2 units deep): the ``ramp`` and ``spikes``
    presets with extinction ×20 and ×10, so the image is neither empty nor
    opaque.  MRI (intensities, mm): the ``mri`` preset (0..255, as the data)
    and ``spikes`` rescaled to the data range (:meth:`TransferFunction.with_domain`).
    """
    if family == "ct":
        return {"ct-bone": get_preset("ct-bone")}
    if family == "ml":
        return {"smooth": _renamed(get_preset("ramp"), "ramp x20", extinction_scale=20.0),
                "spikes": _renamed(get_preset("spikes"), "spikes x10", extinction_scale=10.0)}
    lo, hi = volume.data_range
    return {"smooth": _renamed(get_preset("mri"), "mri"),
            "spikes": _renamed(get_preset("spikes"), "spikes (data range)", domain=(lo, hi))}


def make_camera(volume, view, size):
    """The camera of ``view`` (a :data:`VIEWS` key), fitted to the volume, ``size``² pixels."""
    v = VIEWS[view]
    return Camera.fit(volume.extent, width=size, height=size, azimuth=v["azimuth"],
                      elevation=v["elevation"], projection=v["projection"])


def frame_options(method, slices, table_size, scalar_range):
    """The ``render`` keywords of ``method`` (a :data:`benchmarks.quality.METHODS` name) at ``slices``."""
    return dict(quality.render_options(method, table_size=table_size, scalar_range=scalar_range),
                slices=int(slices))


def frame_time(renderer, volume, camera, tf, method, slices, *, repeats, table_size=256,
               scalar_range=None):
    """Median frame time of one method at one slice count.

    One warm-up frame (programs, textures, table bake) is not timed; each timed
    frame is ``render`` (which reads the image back) followed by
    ``ctx.finish()``.

    Returns
    -------
    dict
        ``wall_ms`` (median wall clock), ``gpu_ms`` (median timer-query time or
        None), ``repeats``, ``slices`` (slabs drawn).
    """
    from slicer.engine.renderer import render  # deferred: moderngl; --help and --report-only load no GL

    opts = frame_options(method, slices, table_size, scalar_range)
    render(volume, camera, tf, **opts, renderer=renderer).image
    walls, gpus = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        render(volume, camera, tf, **opts, renderer=renderer).image
        renderer.ctx.finish()
        walls.append(1e3 * (time.perf_counter() - t0))
        gpus.append(renderer.last_info.get("gpu_time_ms"))
    gpu = statistics.median(gpus) if all(g is not None for g in gpus) else None
    return {"wall_ms": statistics.median(walls), "gpu_ms": gpu, "repeats": int(repeats),
            "slices": int(renderer.last_info.slices)}


class Progress:
    """A progress bar: tqdm when installed, else a line on stderr every 10 %."""

    def __init__(self, total, desc, *, enabled=True):
        self.total, self.desc, self.done, self._bar, self._shown = total, desc, 0, None, -1
        self.enabled = enabled
        if enabled:
            try:
                from tqdm import tqdm  # deferred: tqdm is an optional extra (bench)
                self._bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False)
            except ImportError:
                pass

    def update(self, k=1, note=None):
        self.done += k
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(k)
        elif self.enabled:
            tenth = int(10 * self.done / max(self.total, 1))
            if tenth != self._shown:
                self._shown = tenth
                print(f"{self.desc}: {self.done}/{self.total}", file=sys.stderr, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.close()


def _reference(volume, camera, tf, cfg):
    image, info = render_reference(volume, camera, tf, table_size=cfg.table_size, tol=cfg.tol,
                                   max_halvings=cfg.max_halvings)
    return image, info


def _ref_row(volume, tf_label, tf, view, info):
    return {"dataset": volume.name, "tf": tf.name, "tf_label": tf_label, "view": view,
            "step": info["step"], "halvings": info["halvings"], "max_change": info["max_change"],
            "converged": info["converged"], "tol": info["tol"], "time_s": info["time"]}


def frame_key(dataset, view, method, slices):
    return f"{dataset}|{view}|{method}|{int(slices)}"


def headline_rows(records, frames, renderer, scenes, cfg, bar):
    """Slices to reach the PSNR target per method, frame time there, and Riemann/preint ratios."""
    needed = quality.slices_needed(records, cfg.psnr_target)
    by_scene = {}
    for row in needed:
        by_scene.setdefault((row["dataset"], row["tf"], row["view"]), {})[row["method"]] = row
    top = max(cfg.slice_counts)
    labels = {(r["dataset"], r["tf"]): r.get("tf_label") for r in records}
    rows = []
    for (dataset, tf_name, view), per in by_scene.items():
        vol, tf, cam = scenes[(dataset, tf_name, view)]
        out = {"dataset": dataset, "tf": tf_name, "tf_label": labels.get((dataset, tf_name)),
               "view": view, "psnr_target": cfg.psnr_target, "methods": {}}
        for method, row in per.items():
            entry = {"needed": row["needed"], "status": row["status"], "frame_ms": None,
                     "frame_gpu_ms": None, "timed_slices": None}
            if row["needed"] is not None:
                count = int(math.ceil(row["needed"] - 1e-9))
                key = frame_key(dataset, view, method, count)
                if key not in frames:
                    frames[key] = frame_time(renderer, vol, cam, tf, method, count,
                                             repeats=cfg.repeats, table_size=cfg.table_size)
                entry.update(frame_ms=frames[key]["wall_ms"], frame_gpu_ms=frames[key]["gpu_ms"],
                             timed_slices=count)
            bar.update(note=f"headline {dataset} {view}")
            out["methods"][method] = entry
        for pre, rie, label in (("preint-3d", "riemann-3d", "3d"), ("preint-2d", "riemann-2d", "2d")):
            p, r = out["methods"].get(pre), out["methods"].get(rie)
            both_first = (p is not None and r is not None and p["status"] == "at_first"
                          and r["status"] == "at_first")
            if both_first:  # both met it at the smallest count: no ratio is known
                out[f"ratio_slices_{label}"] = None
                out[f"ratio_time_{label}"] = None
                out[f"ratio_bound_{label}"] = "both_at_first"
                continue
            if p is None or r is None or p["needed"] is None:
                out[f"ratio_slices_{label}"] = None
                out[f"ratio_time_{label}"] = None
                out[f"ratio_bound_{label}"] = None
                continue
            if r["needed"] is None:  # Riemann never got there: a lower bound from the largest count
                out[f"ratio_slices_{label}"] = top / p["needed"]
                key = frame_key(dataset, view, rie, top)
                rt = frames[key]["wall_ms"] if key in frames else None
                out[f"ratio_time_{label}"] = None if rt is None else rt / p["frame_ms"]
                out[f"ratio_bound_{label}"] = ">"
            else:
                out[f"ratio_slices_{label}"] = r["needed"] / p["needed"]
                out[f"ratio_time_{label}"] = r["frame_ms"] / p["frame_ms"]
                # A sample that met the target at the first count only bounds its need from above.
                out[f"ratio_bound_{label}"] = ("<=" if r["status"] == "at_first" else
                                               ">=" if p["status"] == "at_first" else "=")
        rows.append(out)
    return rows


def table_length_scaling(*, n=256, lengths=(8, 16, 32, 64), repeats=3):
    """Median exact bake time of an ``n``² × L table for each L, and the fitted exponent in L."""
    # deferred: Numba table kernels, for the speed run only
    from preint.table import bake_arrays

    from .bench_tables import make_tf, median_time  # deferred: Numba, as above

    colors, tau = make_tf(n)
    times = []
    for count in lengths:
        ls = np.linspace(4.0 / count, 4.0, count)
        out = np.empty((count, n, n, 4), np.float32)
        times.append(median_time(lambda: bake_arrays(colors, tau, lengths=ls, out=out), repeats))
    return {"size": n, "lengths": list(lengths), "seconds": times,
            "fitted_exponent": float(np.polyfit(np.log(lengths), np.log(times), 1)[0])}


def run_suite(cfg, *, folder=None, progress=True, keep_grid=True, only=None):
    """Measure every scenario of ``cfg`` (``only``: a set of dataset names to keep, or None).

    Returns
    -------
    dict
        ``config``, ``skipped``, ``references`` (one row per scenario: step,
        halvings, max_change, converged, time), ``quality`` (records of
        :func:`benchmarks.quality.quality_sweep` plus ``frame_ms``/``frame_gpu_ms``),
        ``frames`` (frame times by ``dataset|view|method|slices``), ``headline``,
        ``rates`` (:func:`benchmarks.quality.rate_sweep` records),
        ``rate_invariance``, ``wood_grain`` (records) and, with ``keep_grid``,
        ``grid`` (the images of the grid scenario, not JSON: reference and one
        render per method).
    """
    # deferred: moderngl; --help and --report-only load no GL
    from slicer.gl.context import context_info
    from slicer.engine.renderer import Renderer, render  # deferred: moderngl, as above

    vols, skipped = datasets(cfg, folder=folder)
    if only is not None:
        vols = [(v, family) for v, family in vols if v.name in only]
    plan = []
    views = dict(cfg.family_views)
    for vol, family in vols:
        for label, tf in transfer_functions(vol, family).items():
            for view in views.get(family, cfg.views):
                plan.append((vol, family, label, tf, view))
    n_methods = len(cfg.methods)
    per_scene = 1 + n_methods * len(cfg.slice_counts) + n_methods
    n_rate = sum(len(_scene_rates(cfg, p[4])) for p in plan)
    total = (len(plan) * per_scene + n_rate * n_methods
             + len(vols) * len(cfg.views) * n_methods * len(cfg.slice_counts)
             + 1 + n_methods * len(cfg.wood["slices"]))
    bar = Progress(total, "benchmark" + (" (quick)" if cfg.quick else ""), enabled=progress)
    res = {"config": dataclasses.asdict(cfg), "skipped": skipped, "references": [], "quality": [],
           "rates": [], "frames": {}, "datasets": []}
    scenes = {}
    grid = None
    try:
        with Renderer() as renderer:
            res["gl"] = context_info(renderer.ctx)
            for vol, family in vols:
                res["datasets"].append({"name": vol.name, "shape_xyz": list(vol.shape_xyz),
                                        "spacing": list(vol.spacing), "dtype": str(vol.data.dtype),
                                        "data_range": list(vol.data_range), "family": family,
                                        "image_size": cfg.sizes[family]})
            for vol, family, label, tf, view in plan:
                cam = make_camera(vol, view, cfg.sizes[family])
                ref = _reference(vol, cam, tf, cfg)
                res["references"].append(_ref_row(vol, label, tf, view, ref[1]))
                scenes[(vol.name, tf.name, view)] = (vol, tf, cam)
                bar.update(note=f"reference {vol.name} {label} {view}")
                res["quality"] += quality.quality_sweep(
                    vol, tf, cam, cfg.slice_counts, methods=cfg.methods,
                    table_size=cfg.table_size, renderer=renderer, reference=ref, view=view,
                    progress=lambda rec: bar.update(note=f"{rec['method']} {rec['slices']}"))
                for rec in res["quality"][-n_methods * len(cfg.slice_counts):]:
                    rec["tf_label"] = label
                rates = _scene_rates(cfg, view)
                res["rates"] += quality.rate_sweep(
                    vol, tf, cam, rates, methods=cfg.methods, table_size=cfg.table_size,
                    renderer=renderer, reference=ref, view=view,
                    progress=lambda rec: bar.update(note=f"rate {rec['method']} {rec['rate']}"))
                for rec in res["rates"][-n_methods * len(rates):]:
                    rec["tf_label"] = label
                g = cfg.grid
                if keep_grid and (vol.name, label, view) == (g["dataset"], g["tf"], g["view"]):
                    grid = {"reference": ref[0], "renders": {}, "slices": g["slices"],
                            "dataset": vol.name, "tf": tf.name, "view": view}
                    for method in cfg.methods:
                        img = render(vol, cam, tf, **frame_options(
                            method, g["slices"], cfg.table_size, tuple(ref[1]["range"])), renderer=renderer).image
                        grid["renders"][method] = img.copy()
            # Frame times: once per (dataset, view, method, slices), for the error-vs-time plot.
            done = set()
            for vol, family, label, tf, view in plan:
                if (vol.name, view) in done:
                    continue
                done.add((vol.name, view))
                cam = make_camera(vol, view, cfg.sizes[family])
                for method in cfg.methods:
                    for count in cfg.slice_counts:
                        key = frame_key(vol.name, view, method, count)
                        res["frames"][key] = frame_time(renderer, vol, cam, tf, method, count,
                                                        repeats=cfg.repeats,
                                                        table_size=cfg.table_size)
                        bar.update(note=f"frame {method} {count}")
            for rec in res["quality"]:
                f = res["frames"].get(frame_key(rec["dataset"], rec["view"], rec["method"],
                                                 rec["slices_requested"]))
                rec["frame_ms"] = None if f is None else f["wall_ms"]
                rec["frame_gpu_ms"] = None if f is None else f["gpu_ms"]
            res["headline"] = headline_rows(res["quality"], res["frames"], renderer, scenes, cfg, bar)
            res["rate_invariance"] = quality.rate_invariance(
                [r for r in res["rates"] if r["view"] == cfg.rate_view])
            # Wood grain: a thin absorbing layer seen at 30 degrees.
            w = cfg.wood
            wvol, wtf, wcam, ring = quality.wood_grain_case(n=w["n"], size=w["size"])
            wref = render_reference(wvol, wcam, wtf, table_size=cfg.table_size, tol=cfg.tol,
                                    max_halvings=cfg.max_halvings)
            res["references"].append(_ref_row(wvol, "thin-layer", wtf, "wood-grain", wref[1]))
            bar.update(note="wood-grain reference")
            res["wood_grain"] = quality.quality_sweep(
                wvol, wtf, wcam, w["slices"], methods=cfg.methods, table_size=cfg.table_size,
                renderer=renderer, reference=wref, ring=ring, view="wood-grain",
                progress=lambda rec: bar.update(note=f"wood {rec['method']} {rec['slices']}"))
    finally:
        bar.close()
    if grid is not None:
        res["grid"] = grid
    return res


def _scene_rates(cfg, view):
    """Rates rendered in a scenario: the rate sweep's at the rate view, else the check's."""
    if view == cfg.rate_view:
        return tuple(sorted(set(cfg.rates) | set(cfg.check_rates)))
    return tuple(cfg.check_rates)


def fidelity_check(res, *, margin_db=3.0):
    """Issue 12's bounds: pre-integration beats Riemann at equal rate and per millisecond.

    Per scenario (dataset, TF, view) and slicing: pre-integration's PSNR at each
    of ``config["check_rates"]`` slabs per voxel is at least Riemann's +
    ``margin_db``, and its cost of the PSNR target (the frame time at the slice
    count it needs for the target, from the headline) is at most Riemann's
    (Riemann never reaching the target counts as a pass).

    Returns
    -------
    dict
        ``passed`` and ``rows``: one per (dataset, tf, view, slicing) with the
        PSNRs per rate, both costs (ms) and ``passed``.
    """
    psnr = {(r["dataset"], r["tf"], r["view"], r["method"], r["rate"]): r["psnr"]
            for r in res["rates"]}
    rates = res["config"]["check_rates"]
    rows = []
    for h in res["headline"]:
        for label in ("3d", "2d"):
            p, q = h["methods"].get(f"preint-{label}"), h["methods"].get(f"riemann-{label}")
            if p is None or q is None:
                continue
            key = (h["dataset"], h["tf"], h["view"])
            pairs = [(rate, psnr.get(key + (f"preint-{label}", rate)),
                      psnr.get(key + (f"riemann-{label}", rate))) for rate in rates]
            cost = [None if e["needed"] is None else e["frame_ms"] for e in (p, q)]
            ok_psnr = all(a is not None and b is not None and a >= b + margin_db for _, a, b in pairs)
            ok_cost = cost[0] is not None and (cost[1] is None or cost[0] <= cost[1])
            rows.append({"dataset": h["dataset"], "tf": h["tf"], "view": h["view"],
                         "slicing": label, "psnr": pairs, "cost_preint": cost[0],
                         "cost_riemann": cost[1], "passed": bool(ok_psnr and ok_cost)})
    return {"passed": bool(rows) and all(r["passed"] for r in rows), "rows": rows,
            "margin_db": margin_db}


def quick_check(res):
    """The quick run's assertion: pre-integrated error below Riemann at equal slices, spikes TF.

    Returns
    -------
    dict
        ``passed`` and ``pairs``: one row per (dataset, view, slicing, slices)
        with both RMSEs.
    """
    recs = {(r["dataset"], r["view"], r["method"], r["slices_requested"]): r
            for r in res["quality"] if r.get("tf_label") == "spikes"}
    pairs = []
    for (dataset, view, method, slices), r in recs.items():
        if not method.startswith("preint-") or method.endswith("approx"):
            continue
        slicing = method.split("-")[1]
        other = recs.get((dataset, view, f"riemann-{slicing}", slices))
        if other is None:
            continue
        pairs.append({"dataset": dataset, "view": view, "slicing": slicing, "slices": slices,
                      "preint_rmse": r["rmse"], "riemann_rmse": other["rmse"],
                      "passed": bool(r["rmse"] < other["rmse"])})
    return {"passed": bool(pairs) and all(p["passed"] for p in pairs), "pairs": pairs}
