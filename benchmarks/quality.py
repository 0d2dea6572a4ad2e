"""Image quality of the GL renderer against the CPU reference: the benchmark's building blocks.

The suite runner (``python -m benchmarks``), plots and report are built on these
functions; nothing here writes files.  Every function returns *records*: flat
dicts of plain Python values (str, int, float, None, tuples), one per rendered
image, ready for ``json.dump`` or a table.

Methods compared (:data:`METHODS`, name → :meth:`slicer.engine.renderer.Renderer.render`
options):

==================  ==================================================
``preint-3d``        exact pre-integration, view-aligned 3D slicing, slabs split at node planes
``preint-2d``        exact pre-integration, object-aligned 2D stacks, split at node planes
``preint-3d-plain``  exact pre-integration, 3D, one linear segment per slab (``split="none"``)
``preint-2d-plain``  exact pre-integration, 2D stacks, ``split="none"``
``riemann-3d``       Riemann (one TF sample per slab), 3D slicing
``riemann-2d``       Riemann, 2D stacks
``preint-3d-approx`` Engel et al. 2001 tables (no self-attenuation), 3D
==================  ==================================================

Record keys (:func:`quality_sweep` and :func:`rate_sweep`):

* what was rendered: ``dataset`` (volume name), ``shape_xyz``, ``spacing``,
  ``tf`` (name), ``tf_digest``, ``view`` (the caller's label), ``camera`` (the
  Camera's fields as a dict), ``method`` (a :data:`METHODS` key), ``slicing``,
  ``table_method``, ``table_size``, ``scalar_range``;
* sampling: ``slices_requested`` (or None), ``rate`` (or None), ``slices``
  (slabs the renderer used), ``slab_spacing`` (world units between planes
  along their normal), ``slices_per_voxel`` (``min(spacing) / slab_spacing``),
  ``stack_axis`` (2D only);
* error against the reference (:mod:`benchmarks.metrics`): ``rmse``,
  ``psnr`` (dB, RGBA premultiplied, peak 1; ``inf`` if identical), ``max_abs``,
  ``de_mean``, ``de_max`` (CIEDE2000 over ``background``), ``alpha_bias``
  (mean render α minus mean reference α: the brightness drift a rate change
  must not cause), ``ring_amplitude`` and ``ring_period_px`` (None unless a
  ``ring`` rule is given);
* cost: ``gpu_time_ms`` (None where no timer query), ``wall_time_ms``;
* the reference: ``reference_step``, ``reference_max_change``,
  ``reference_converged``, ``reference_time_s``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.reference.rays import render_reference
from slicer.io.synthetic import ramp_volume

from . import metrics

__all__ = ["METHODS", "render_options", "compare", "quality_sweep", "rate_sweep", "slices_needed",
           "rate_invariance", "wood_grain_case"]

METHODS = {
    "preint-3d": {"method": "preint", "slicing": "3d", "table_method": "exact", "split": "nodes"},
    "preint-2d": {"method": "preint", "slicing": "2d", "table_method": "exact", "split": "nodes"},
    "riemann-3d": {"method": "riemann", "slicing": "3d", "table_method": None},
    "riemann-2d": {"method": "riemann", "slicing": "2d", "table_method": None},
    "preint-3d-approx": {"method": "preint", "slicing": "3d", "table_method": "approx"},
    "preint-3d-plain": {"method": "preint", "slicing": "3d", "table_method": "exact",
                        "split": "none"},
    "preint-2d-plain": {"method": "preint", "slicing": "2d", "table_method": "exact",
                        "split": "none"},
}


def compare(image, reference, *, background=(1.0, 1.0, 1.0), ring=None):
    """Error metrics of one render against its reference.

    Parameters
    ----------
    image, reference : (H, W, 4) float ndarray
        Premultiplied linear RGBA.
    background : 3 floats
        Linear RGB used for the ΔE comparison.
    ring : dict, optional
        ``{"period_px": P, "angle_deg": φ}`` (and optionally ``"channel"``,
        default ``"alpha"``): measure :func:`benchmarks.metrics.ring_amplitude`
        of the error over the pixels where the reference is not empty.

    Returns
    -------
    dict
        ``rmse, psnr, max_abs, de_mean, de_max, de_formula, alpha_bias,
        ring_amplitude, ring_period_px``.
    """
    de = metrics.delta_e(image, reference, background=background)
    rec = {"rmse": metrics.rmse(image, reference), "psnr": metrics.psnr(image, reference),
           "max_abs": metrics.max_abs(image, reference), "de_mean": de["mean"], "de_max": de["max"],
           "de_formula": de["formula"],
           "alpha_bias": float(np.mean(image[..., 3], dtype=np.float64) - np.mean(reference[..., 3])),
           "ring_amplitude": None, "ring_period_px": None}
    if ring is not None:
        err = metrics.error_field(image, reference, channel=ring.get("channel", "alpha"))
        mask = np.asarray(reference)[..., 3] > 1e-6
        rec["ring_amplitude"] = metrics.ring_amplitude(err, period_px=ring["period_px"],
                                                       angle_deg=ring.get("angle_deg", 0.0),
                                                       mask=mask)
        rec["ring_period_px"] = float(ring["period_px"])
    return rec


def _reference(volume, camera, tf, table_size, scalar_range, reference, tol):
    if reference is None:
        return render_reference(volume, camera, tf, table_size=table_size,
                                scalar_range=scalar_range, tol=tol)
    image, info = reference
    if np.shape(image) != (camera.height, camera.width, 4):
        raise InputError(f"reference image has shape {np.shape(image)} but the camera renders "
                         f"({camera.height}, {camera.width}, 4); pass the reference of this camera")
    return image, info


def render_options(name, *, table_size, scalar_range):
    """:meth:`slicer.engine.renderer.Renderer.render` options of method ``name`` (a :data:`METHODS` key)."""
    opts = METHODS[name]
    out = {"method": opts["method"], "slicing": opts["slicing"], "table_size": table_size,
           "scalar_range": scalar_range}
    if opts["table_method"] is not None:
        out["table_method"] = opts["table_method"]
    if "split" in opts:
        out["split"] = opts["split"]
    return out


def _check_methods(methods):
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise InputError(f"unknown method(s) {unknown!r}; choose from {', '.join(METHODS)}")
    return list(methods)


def _base_record(volume, tf, camera, view, table_size, ref_info):
    return {"dataset": volume.name, "shape_xyz": tuple(int(v) for v in volume.shape_xyz),
            "spacing": tuple(float(v) for v in volume.spacing), "tf": tf.name,
            "tf_digest": tf.digest(), "view": view, "camera": dataclasses.asdict(camera),
            "table_size": int(table_size), "scalar_range": tuple(ref_info["range"]),
            "reference_step": ref_info["step"], "reference_max_change": ref_info["max_change"],
            "reference_converged": ref_info["converged"], "reference_time_s": ref_info["time"]}


def _render_records(renderer, volume, tf, camera, sampling, *, methods, table_size, scalar_range,
                    reference, background, ring, view, tol, progress):
    """Render every (method, sampling) pair; ``sampling`` is a list of ("slices"|"rate", value)."""
    methods = _check_methods(methods)
    ref_image, ref_info = _reference(volume, camera, tf, table_size, scalar_range, reference, tol)
    base = _base_record(volume, tf, camera, view, table_size, ref_info)
    records = []
    from slicer.engine.renderer import Renderer, render  # deferred: moderngl, only when rendering is asked for

    own = renderer is None
    if own:
        renderer = Renderer()
    try:
        for name in methods:
            opts = METHODS[name]
            for kind, value in sampling:
                render_opts = render_options(name, table_size=table_size,
                                             scalar_range=ref_info["range"])
                render_opts[kind] = value
                image = render(volume, camera, tf, **render_opts, renderer=renderer).image
                info = renderer.last_info
                spec = ring(name, info) if ring is not None else None
                rec = dict(base)
                rec.update(method=name, slicing=opts["slicing"], table_method=opts["table_method"],
                           slices_requested=value if kind == "slices" else None,
                           rate=float(value) if kind == "rate" else None,
                           slices=int(info["slices"]), slab_spacing=float(info["slab_spacing"]),
                           slices_per_voxel=float(min(volume.spacing)) / float(info["slab_spacing"]),
                           stack_axis=info.get("stack_axis"),
                           gpu_time_ms=info.get("gpu_time_ms"), wall_time_ms=info.get("wall_time_ms"))
                rec.update(compare(image, ref_image, background=background, ring=spec))
                records.append(rec)
                if progress is not None:
                    progress(rec)
    finally:
        if own:
            renderer.release()
    return records


def quality_sweep(volume, tf, camera, slice_counts, *, methods=tuple(METHODS), table_size=256,
                  scalar_range=None, renderer=None, reference=None, background=(1.0, 1.0, 1.0),
                  ring=None, view=None, tol=1e-4, progress=None):
    """Render each method at each slice count and measure it against the reference.

    Parameters
    ----------
    volume : slicer.model.volume.Volume
    tf : preint.transfer.TransferFunction
    camera : slicer.model.camera.Camera
    slice_counts : sequence of int
        Slabs across the volume (``slices=`` of the renderer: along the view
        for 3D slicing, along the stack axis for 2D).
    methods : sequence of str
        Keys of :data:`METHODS`.
    table_size : int
        TF samples, shared by the reference, the tables and Riemann's TF texture.
    scalar_range : None, "data" or (lo, hi)
        Resolved once by the reference and passed to every render as (lo, hi).
    renderer : slicer.engine.renderer.Renderer, optional
        Reuse a renderer (and its GL context); default: one made and released here.
    reference : (image, info), optional
        A :func:`slicer.reference.render_reference` result for this volume,
        camera, TF, table size and range; default: computed here (the slow part).
    background : 3 floats
        Background for ΔE.
    ring : callable, optional
        ``ring(method_name, last_info) -> {"period_px": ..., "angle_deg": ...}``
        or None: which ring frequency to measure for that render (see
        :func:`wood_grain_case`).
    view : str, optional
        A label for the camera, copied into the records.
    tol : float
        Reference convergence tolerance.
    progress : callable, optional
        Called with each record as it is made.

    Returns
    -------
    list of dict
        One record per (method, slice count); keys in the module docstring.
    """
    counts = [int(c) for c in slice_counts]
    if not counts or any(c < 1 for c in counts):
        raise InputError(f"slice_counts must be whole numbers >= 1, got {list(slice_counts)!r}")
    return _render_records(renderer, volume, tf, camera, [("slices", c) for c in counts],
                           methods=methods, table_size=table_size, scalar_range=scalar_range,
                           reference=reference, background=background, ring=ring, view=view,
                           tol=tol, progress=progress)


def rate_sweep(volume, tf, camera, rates=(0.25, 0.5, 1.0, 1.5, 2.0), *, methods=tuple(METHODS),
               table_size=256, scalar_range=None, renderer=None, reference=None,
               background=(1.0, 1.0, 1.0), view=None, tol=1e-4, progress=None):
    """Sampling-rate invariance: render at each ``rate`` (slabs per voxel) against the reference.

    A correct renderer's image converges to the reference as the rate grows and
    keeps its overall opacity at any rate (opacity correction): compare
    ``alpha_bias`` and ``psnr`` across rates, or use :func:`rate_invariance`.
    Parameters are as for :func:`quality_sweep`, with ``rates`` (floats > 0)
    passed as the renderer's ``rate=`` instead of slice counts.

    Returns
    -------
    list of dict
        One record per (method, rate); ``rate`` set, ``slices_requested`` None.
    """
    rates = [float(r) for r in rates]
    if not rates or not all(math.isfinite(r) and r > 0 for r in rates):
        raise InputError(f"rates must be positive numbers (slabs per voxel), got {rates!r}")
    return _render_records(renderer, volume, tf, camera, [("rate", r) for r in rates],
                           methods=methods, table_size=table_size, scalar_range=scalar_range,
                           reference=reference, background=background, ring=None, view=view,
                           tol=tol, progress=progress)


_GROUP = ("dataset", "tf_digest", "view", "table_size", "method")


def slices_needed(records, psnr=40.0, *, x="slices"):
    """Slices each method needs to reach a PSNR, interpolated linearly in log(slices).

    Parameters
    ----------
    records : list of dict
        :func:`quality_sweep` records (any mix of datasets, TFs, views, methods).
    psnr : float
        Target PSNR in dB.
    x : {"slices", "slices_per_voxel"}
        The sampling measure to report.

    Returns
    -------
    list of dict
        One row per (dataset, tf_digest, view, table_size, method), in first-seen
        order, with those keys plus ``tf``, ``psnr_target``, ``x`` and
        ``needed``: the first crossing of the target as the measure grows,
        ``exp(log x0 + (target − p0)/(p1 − p0) · (log x1 − log x0))`` between the
        last sample below and the first at or above it; ``status`` is
        ``"interpolated"``, ``"at_first"`` (the smallest sample already reaches
        it: ``needed`` is that sample, an upper bound) or ``"never"``
        (``needed`` None).
    """
    if x not in ("slices", "slices_per_voxel"):
        raise InputError(f"x={x!r} is unknown; use \"slices\" or \"slices_per_voxel\"")
    groups = {}
    for rec in records:
        if rec.get("slices_requested") is None and x == "slices" and rec.get("rate") is not None:
            continue  # rate-sweep rows are not slice-count samples
        groups.setdefault(tuple(rec.get(k) for k in _GROUP), []).append(rec)
    rows = []
    for key, recs in groups.items():
        pts = sorted((float(r[x]), float(r["psnr"])) for r in recs)
        needed, status = None, "never"
        for i, (xi, pi) in enumerate(pts):
            if pi >= psnr:
                if i == 0:
                    needed, status = xi, "at_first"
                else:
                    x0, p0 = pts[i - 1]
                    if math.isinf(pi) or x0 == xi:
                        needed = xi
                    else:
                        f = (psnr - p0) / (pi - p0)
                        needed = math.exp(math.log(x0) + f * (math.log(xi) - math.log(x0)))
                    status = "interpolated"
                break
        row = dict(zip(_GROUP, key))
        row.update(tf=recs[0].get("tf"), psnr_target=float(psnr), x=x, needed=needed, status=status)
        rows.append(row)
    return rows


def rate_invariance(records):
    """Per method, how much the image changes with the sampling rate.

    Parameters
    ----------
    records : list of dict
        :func:`rate_sweep` records.

    Returns
    -------
    list of dict
        One row per (dataset, tf_digest, view, table_size, method): ``rates``,
        ``psnr`` and ``alpha_bias`` (lists in rate order), ``alpha_bias_spread``
        (max − min of ``alpha_bias`` over the rates: 0 for a perfectly
        rate-invariant renderer) and ``psnr_min``.
    """
    groups = {}
    for rec in records:
        if rec.get("rate") is not None:
            groups.setdefault(tuple(rec.get(k) for k in _GROUP), []).append(rec)
    rows = []
    for key, recs in groups.items():
        recs = sorted(recs, key=lambda r: r["rate"])
        bias = [float(r["alpha_bias"]) for r in recs]
        row = dict(zip(_GROUP, key))
        row.update(tf=recs[0].get("tf"), rates=[r["rate"] for r in recs],
                   psnr=[r["psnr"] for r in recs], alpha_bias=bias,
                   alpha_bias_spread=max(bias) - min(bias), psnr_min=min(r["psnr"] for r in recs))
        rows.append(row)
    return rows


def wood_grain_case(*, n=33, tilt_deg=30.0, size=128, layer=0.5, width=0.01, extinction=3.0):
    """A scene made to show slice rings, and the ring rule that measures them.

    A ramp volume (scalar linear in world z, ``n`` nodes per axis, spacing 1)
    with a TF that is one thin absorbing layer at normalised scalar ``layer``
    (half width ``width``, peak extinction ``extinction`` per world unit): an
    opaque-ish plane ``z = const``.  The orthographic camera turns by
    ``tilt_deg`` about world y, so the layer's normal makes that angle with the
    view direction and projects onto image columns.  View-aligned slabs then
    cut the layer every ``slab_spacing / tan(tilt)`` world units across the
    image (:func:`benchmarks.metrics.ring_period_px`), vertical rings: a
    Riemann renderer shows them, exact pre-integration of this (linear) scalar
    does not.

    Returns
    -------
    volume : slicer.model.volume.Volume
    tf : preint.transfer.TransferFunction
    camera : slicer.model.camera.Camera
    ring : callable
        ``ring(method_name, last_info)`` for :func:`quality_sweep`: the 3D
        slicing ring period and ``angle_deg = 0``; None for 2D stacks (their
        z planes are parallel to the layer: no rings).
    """
    vol = ramp_volume((n, n, n), axis="z", lo=0.0, hi=1.0)
    s = [0.0, layer - width, layer, layer + width, 1.0]
    tf = TransferFunction(s, [[1.0, 0.6, 0.2]] * 5, [0.0, 0.0, extinction, 0.0, 0.0],
                          name="thin-layer")
    # Half the box's width keeps every ray crossing both z faces (no box edges in view).
    view_height = 0.5 * (n - 1)
    cam = Camera(width=size, height=size, azimuth=tilt_deg, view_height=view_height,
                 distance=4.0 * n)
    pixel = view_height / size

    def ring(method_name, info):
        if info.get("slicing") != "3d":
            return None
        return {"period_px": metrics.ring_period_px(slab_spacing=info["slab_spacing"],
                                                    tilt_deg=tilt_deg, pixel_size=pixel),
                "angle_deg": 0.0}

    return vol, tf, cam, ring
