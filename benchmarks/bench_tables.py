"""How fast and how exact is table baking?  ``python3 -m benchmarks.bench_tables [--quick] [JSON]``

Measured side by side in one run, on one fixed seeded TF (colour in [0, 1], extinction
in [0, 4] per world unit, lengths in world units):

* ``first_call_s``: the first bake in this process (Numba compile, or loading its
  on-disk cache when one exists: ``numba_cache`` says which);
* medians over repeats after a warm-up: exact 256^2 2D (target <= 10 ms), exact
  256^2 x 64 3D (target <= 0.25 s), also on one thread; the approx method and two
  O(n^3) brute forces as ratios to exact: "entrywise" (every entry integrates its own
  m segments) and "composite" (segments shared, each entry composited directly: what
  the sliding windows alone save);
* scaling of the exact 2D bake over n = 64 .. 512 (ratio per doubling, target
  <= ~4.5, and the fitted exponent; O(n^2) is 2);
* max abs error of every method against the float64 reference (benchmarks/table_reference.py) at
  a small size;
* VTK's ``vtkUnstructuredGridPreIntegration`` (when ``import vtk`` works), incremental
  (its default) and direct: time and max error at the same resolution.

Matching VTK's units: its integrator reads the scalar-opacity function as extinction
per ``ScalarOpacityUnitDistance`` (set to 1, so opacity points = tau), with colour and
extinction linear between control points, which we put at our n samples ``s_i`` (so
both see the same piecewise-linear TF).  In VTK 9 its scalar index
``x`` maps to ``lo + x (hi - lo)/(R - 1)`` (scale ``(R-1)/(hi-lo)``, checked at run time;
VTK 5-7 used ``R - 2``), so resolution ``R = n`` puts index i on ``s_i``.  Its length
index ``k`` is ``k / LengthScale`` with ``LengthScale = (Lres - 1)/MaxLength`` and
``MaxLength`` the largest cell-bounds diagonal: one tetrahedron of diagonal ``d_max``
fixes it; we read the step back from ``GetIntegrationTableLengthScale``.
Its table is ``[k][s_b][s_f][RGBA]`` (front index fastest); we transpose to ours.
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

from preint import kernels
from preint.table import exact_kernel_args, bake_arrays

from .table_reference import reference_table

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "tables.json"


def make_tf(n, seed=0):
    """A fixed random TF sampled at n points: colours in [0, 1], extinction in [0, 4]."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 1.0, n)
    knots = np.linspace(0.0, 1.0, 12)
    colors = np.stack([np.interp(x, knots, rng.random(12)) for _ in range(3)], axis=1)
    tau = np.interp(x, knots, 4.0 * rng.random(12) ** 2)
    return colors, tau


_MINIMA = {}


def median_time(fn, repeats, key=None):
    """Median seconds over ``repeats`` calls after one warm-up (the minimum goes to ``_MINIMA[key]``)."""
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    if key:
        _MINIMA[key] = float(np.min(times))
    return float(np.median(times))


def _bruteforce(colors, tau, lengths, kernel=None):
    out = np.empty((len(lengths), tau.shape[0], tau.shape[0], 4), dtype=np.float32)
    (kernel or kernels.bake_bruteforce)(colors, tau, np.asarray(lengths, dtype=np.float64), *exact_kernel_args(), out)
    return out


def _entrywise(colors, tau, lengths):
    return _bruteforce(colors, tau, lengths, kernels.bake_entrywise)


# ------------------------------------------------------------------ VTK

def vtk_table(colors, tau, lengths_count, d_max, *, incremental):
    """VTK's pre-integration table for our sampled TF on [0, 1].

    Returns (rgba (lengths_count, n, n, 4) float32 for length indices 1..lengths_count,
    their lengths (float64), seconds spent in Initialize).
    """
    import vtk  # deferred: vtk is an optional extra

    n = tau.shape[0]
    s = np.linspace(0.0, 1.0, n)
    ctf = vtk.vtkColorTransferFunction()
    ctf.SetColorSpaceToRGB()
    otf = vtk.vtkPiecewiseFunction()
    for i in range(n):
        ctf.AddRGBPoint(float(s[i]), *map(float, colors[i]))
        otf.AddPoint(float(s[i]), float(tau[i]))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(1.0)
    prop.ShadeOff()
    prop.SetInterpolationTypeToLinear()
    prop.IndependentComponentsOn()
    l_res = lengths_count + 1  # index 0 is d = 0; step = MaxLength/(l_res - 1) = d_max/lengths_count
    a = d_max / math.sqrt(3.0)  # a tetrahedron whose bounding-box diagonal is d_max
    points = vtk.vtkPoints()
    for p in ((0, 0, 0), (a, 0, 0), (0, a, 0), (0, 0, a)):
        points.InsertNextPoint(*p)
    grid = vtk.vtkUnstructuredGrid()
    grid.SetPoints(points)
    ids = vtk.vtkIdList()
    for q in range(4):
        ids.InsertNextId(q)
    grid.InsertNextCell(vtk.VTK_TETRA, ids)
    scalars = vtk.vtkDoubleArray()
    for v in (0.0, 1.0, 0.0, 1.0):
        scalars.InsertNextValue(v)
    grid.GetPointData().SetScalars(scalars)
    mapper = vtk.vtkUnstructuredGridVolumeRayCastMapper()
    mapper.SetInputData(grid)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    pre = vtk.vtkUnstructuredGridPreIntegration()
    pre.SetIntegrationTableScalarResolution(n)
    pre.SetIntegrationTableLengthResolution(l_res)
    pre.SetIncrementalPreIntegration(1 if incremental else 0)
    t0 = time.perf_counter()
    pre.Initialize(volume, scalars)
    seconds = time.perf_counter() - t0
    scale, shift = pre.GetIntegrationTableScalarScale(0), pre.GetIntegrationTableScalarShift(0)
    if abs(scale - (n - 1)) > 1e-9 or abs(shift) > 1e-12:
        raise RuntimeError(f"VTK scalar index mapping changed (scale {scale}, shift {shift}); fix vtk_table")
    address = int(pre.GetPreIntegrationTable(0).split("_")[1], 16)
    r = n
    flat = np.ctypeslib.as_array((ctypes.c_float * (4 * r * r * l_res)).from_address(address)).copy()
    table = flat.reshape(l_res, r, r, 4).transpose(0, 2, 1, 3)[1:lengths_count + 1, :n, :n]
    step = np.float32(1.0 / pre.GetIntegrationTableLengthScale())
    lengths = np.array([np.float32(k) * step for k in range(1, lengths_count + 1)], dtype=np.float64)
    return np.ascontiguousarray(table), lengths, seconds


@contextlib.contextmanager
def one_thread():
    """Run Numba kernels on one thread: steady on a shared machine, and like for like with VTK."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _vtk_available():
    try:
        # deferred: vtk is an optional extra
        import vtk  # noqa: F401
    except ImportError:
        return False
    return True


# ------------------------------------------------------------------ run

def run(quick: bool = False) -> dict:
    """Run every measurement; returns a JSON-ready dict (see the module docstring)."""
    reps = 5 if quick else 15

    res = {"quick": quick, "cpu_threads": numba.get_num_threads()}
    cache_dir = Path(kernels.__file__).parent / "__pycache__"
    res["numba_cache"] = "present" if any(cache_dir.glob("kernels.*.nbi")) else "absent (compiling)"
    colors, tau = make_tf(256)
    t0 = time.perf_counter()
    bake_arrays(colors, tau, lengths=1.0)
    res["first_call_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    bake_arrays(colors, tau, lengths=1.0, method="approx")
    res["first_call_approx_s"] = time.perf_counter() - t0
    _bruteforce(colors[:8], tau[:8], [1.0])
    _entrywise(colors[:8], tau[:8], [1.0])

    out2 = np.empty((1, 256, 256, 4), np.float32)
    res["exact_2d_256_s"] = median_time(lambda: bake_arrays(colors, tau, lengths=1.0, out=out2), reps * 2,
                                        "exact_2d_256_s")
    res["approx_2d_256_s"] = median_time(lambda: bake_arrays(colors, tau, lengths=1.0, method="approx", out=out2),
                                         reps * 2)
    res["approx_over_exact_2d"] = res["approx_2d_256_s"] / res["exact_2d_256_s"]
    lengths3 = np.linspace(4.0 / 64, 4.0, 64)
    out3 = np.empty((64, 256, 256, 4), np.float32)
    res["exact_3d_256x64_s"] = median_time(lambda: bake_arrays(colors, tau, lengths=lengths3, out=out3),
                                           max(3, reps // 3), "exact_3d_256x64_s")
    # One thread: steadier on a shared machine, and the per-core cost.
    with one_thread():
        res["exact_2d_256_1thread_s"] = median_time(lambda: bake_arrays(colors, tau, lengths=1.0, out=out2), reps)
        res["exact_3d_256x64_1thread_s"] = median_time(lambda: bake_arrays(colors, tau, lengths=lengths3, out=out3), 3)
    res["minimum_s"] = dict(_MINIMA)
    res["targets"] = {"exact_2d_256_s": 0.010, "exact_3d_256x64_s": 0.25, "doubling_ratio": 4.5}

    # Scaling: L = 8 lengths so the smallest size is not all call overhead; one thread,
    # so that scheduling on a shared machine does not bend the curve.
    sizes = [64, 128, 256, 512]
    lengths8 = np.linspace(0.5, 4.0, 8)
    times = []
    with one_thread():
        for n in sizes:
            c, t = make_tf(n)
            times.append(median_time(lambda: bake_arrays(c, t, lengths=lengths8), max(3, reps // 2)))
    res["scaling"] = {"sizes": sizes, "lengths": 8, "threads": 1, "seconds": times,
                      "doubling_ratios": [times[i + 1] / times[i] for i in range(3)],
                      "fitted_exponent": float(np.polyfit(np.log(sizes), np.log(times), 1)[0])}

    # Brute force O(n^3) at a size where it is feasible: "entrywise" integrates every
    # entry's m segments itself; "composite" shares the segments of each (length, m) and
    # only composites each entry directly (isolates what the sliding windows save).
    n_bf = 128 if quick else 256
    c, t = make_tf(n_bf)
    with one_thread():
        ex = median_time(lambda: bake_arrays(c, t, lengths=1.0), reps)
        ew = median_time(lambda: _entrywise(c, t, [1.0]), 3)
        bf = median_time(lambda: _bruteforce(c, t, [1.0]), 3)
    res["bruteforce"] = {"size": n_bf, "threads": 1, "exact_s": ex, "entrywise_s": ew, "entrywise_over_exact": ew / ex,
                         "composite_s": bf, "composite_over_exact": bf / ex}

    # Accuracy against the float64 reference.
    n_acc = 24 if quick else 32
    c, t = make_tf(n_acc, seed=1)
    acc_lengths = np.array([0.25, 1.0, 4.0, 25.0])
    ref = reference_table(c, t, acc_lengths)
    ref_approx = reference_table(c, t, acc_lengths, method="approx")
    res["accuracy"] = {
        "size": n_acc, "lengths": acc_lengths.tolist(),
        "exact_max_err": float(np.abs(bake_arrays(c, t, lengths=acc_lengths) - ref).max()),
        "bruteforce_max_err": float(np.abs(_bruteforce(c, t, acc_lengths) - ref).max()),
        "entrywise_max_err": float(np.abs(_entrywise(c, t, acc_lengths) - ref).max()),
        "approx_max_err_vs_exact_reference": float(np.abs(bake_arrays(c, t, lengths=acc_lengths, method="approx")
                                                          - ref).max()),
        "approx_max_err_vs_own_reference": float(np.abs(bake_arrays(c, t, lengths=acc_lengths, method="approx")
                                                        - ref_approx).max()),
    }

    if _vtk_available():
        res["vtk"] = _vtk_comparison(quick, reps, reference_table)
    else:
        res["vtk"] = None
    return res


def _vtk_comparison(quick, reps, reference_table):
    out = {}
    # Timing at VTK's default scalar resolution (128) and a 3D table of L lengths.
    n, count, d_max = (64, 16, 4.0) if quick else (128, 32, 4.0)
    c, t = make_tf(n)
    for mode in ("incremental", "direct"):
        table, lengths, _ = vtk_table(c, t, count, d_max, incremental=(mode == "incremental"))
        seconds = [vtk_table(c, t, count, d_max, incremental=(mode == "incremental"))[2]
                   for _ in range(1 if (quick or mode == "direct") else 3)]
        out[f"{mode}_s"] = float(np.median(seconds))
    ours = median_time(lambda: bake_arrays(c, t, lengths=lengths), reps)
    with one_thread():
        out["exact_1thread_s"] = median_time(lambda: bake_arrays(c, t, lengths=lengths), reps)
    out.update(size=n, lengths=count, d_max=d_max, exact_s=ours,
               incremental_over_exact_1thread=out["incremental_s"] / out["exact_1thread_s"],
               incremental_over_exact=out["incremental_s"] / ours, direct_over_exact=out["direct_s"] / ours)
    # Error against the reference at a small size, every VTK length.
    n_acc, count_acc = (16, 8) if quick else (48, 8)
    c, t = make_tf(n_acc, seed=1)
    for mode in ("incremental", "direct"):
        table, lengths, _ = vtk_table(c, t, count_acc, d_max, incremental=(mode == "incremental"))
        ref = reference_table(c, t, lengths)
        err = np.abs(table - ref)
        out[f"{mode}_max_err"] = float(err.max())
        out[f"{mode}_max_err_by_length"] = err.max(axis=(1, 2, 3)).tolist()
    # Once, at the last mode's lengths (one tetrahedron: both modes get the same ones).
    out["exact_max_err_same_lengths"] = float(np.abs(bake_arrays(c, t, lengths=lengths) - ref).max())
    out["accuracy_size"] = n_acc
    out["accuracy_lengths"] = lengths.tolist()
    return out


def _print(res):
    def ms(x):
        return f"{1e3 * x:9.2f} ms"

    rows = [
        ("numba threads", str(res["cpu_threads"])),
        ("first call (compile/cache load; %s)" % res["numba_cache"], ms(res["first_call_s"])),
        ("exact 256^2 2D (target 10 ms)", ms(res["exact_2d_256_s"])
         + f"  (min {ms(res['minimum_s']['exact_2d_256_s']).strip()})"),
        ("exact 256^2 x 64 3D (target 250 ms)", ms(res["exact_3d_256x64_s"])
         + f"  (min {ms(res['minimum_s']['exact_3d_256x64_s']).strip()})"),
        ("approx 256^2 2D", ms(res["approx_2d_256_s"]) + f"  ({res['approx_over_exact_2d']:.2f} x exact)"),
        ("exact 256^2 2D, 1 thread", ms(res["exact_2d_256_1thread_s"])),
        ("exact 256^2 x 64 3D, 1 thread", ms(res["exact_3d_256x64_1thread_s"])),
        ("brute force entrywise O(n^3) %d^2, 1 thread" % res["bruteforce"]["size"],
         ms(res["bruteforce"]["entrywise_s"]) + f"  ({res['bruteforce']['entrywise_over_exact']:.1f} x exact)"),
        ("brute force composite-only %d^2, 1 thread" % res["bruteforce"]["size"],
         ms(res["bruteforce"]["composite_s"]) + f"  ({res['bruteforce']['composite_over_exact']:.1f} x exact)"),
    ]
    sc = res["scaling"]
    for n, s in zip(sc["sizes"], sc["seconds"]):
        rows.append((f"exact {n}^2 x 8, 1 thread", ms(s)))
    rows.append(("doubling ratios (target <= 4.5)", ", ".join(f"{r:.2f}" for r in sc["doubling_ratios"])))
    rows.append(("fitted exponent (2 = O(n^2))", f"{sc['fitted_exponent']:.2f}"))
    acc = res["accuracy"]
    rows.append((f"max err exact (n={acc['size']})", f"{acc['exact_max_err']:.2e}"))
    rows.append(("max err brute force (composite, entrywise)",
                 f"{acc['bruteforce_max_err']:.2e}, {acc['entrywise_max_err']:.2e}"))
    rows.append(("max err approx vs exact ref", f"{acc['approx_max_err_vs_exact_reference']:.2e}"))
    rows.append(("max err approx vs its own ref", f"{acc['approx_max_err_vs_own_reference']:.2e}"))
    v = res["vtk"]
    if v:
        rows.append((f"VTK incremental {v['size']}^2 x {v['lengths']}",
                     ms(v["incremental_s"]) + f"  ({v['incremental_over_exact']:.1f} x exact {ms(v['exact_s']).strip()})"))
        rows.append(("  same, our exact on 1 thread (VTK's is serial)", ms(v["exact_1thread_s"])
                     + f"  (VTK incremental {v['incremental_over_exact_1thread']:.1f} x)"))
        rows.append((f"VTK direct {v['size']}^2 x {v['lengths']}",
                     ms(v["direct_s"]) + f"  ({v['direct_over_exact']:.1f} x exact)"))
        rows.append((f"max err VTK incremental (n={v['accuracy_size']})", f"{v['incremental_max_err']:.2e}"))
        rows.append(("max err VTK direct", f"{v['direct_max_err']:.2e}"))
        rows.append(("max err exact, same lengths", f"{v['exact_max_err_same_lengths']:.2e}"))
    else:
        rows.append(("VTK", "not installed"))
    width = max(len(k) for k, _ in rows)
    for k, val in rows:
        print(f"{k:<{width}}  {val}")


def main(argv=None):
    parser = argparse.ArgumentParser(description="Table-baking speed and accuracy benchmark.")
    parser.add_argument("json", nargs="?", default=str(DEFAULT_JSON), help=f"output JSON (default {DEFAULT_JSON})")
    parser.add_argument("--quick", action="store_true", help="fewer repeats and smaller comparison sizes")
    args = parser.parse_args(argv)
    res = run(args.quick)
    _print(res)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
