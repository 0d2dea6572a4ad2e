"""Run the benchmark suite: ``python3 -m benchmarks [--quick] [--out DIR]`` (or ``slicer-bench``).

Writes into ``--out`` (default ``benchmarks/results``): ``results.json``, the
plots (matplotlib, when installed), ``image_grid.png`` and ``REPORT.md``.

``--quick`` is the CI smoke run: Marschner–Lobb at 48², two slice counts, one
view.  It asserts only that the pre-integrated error is below the Riemann error
at equal slices on the spikes TF, and exits with code 1 and a message if not
(the full run reports the same check without failing on it).
Bad options exit with code 2 and one line on stderr.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from preint.atomic import atomic_path
from preint.errors import InputError

from . import plots, report, suite

DEFAULT_OUT = Path(__file__).resolve().parent / "results"


def build_parser():
    p = argparse.ArgumentParser(
        prog="slicer-bench",
        description="Pre-integration vs Riemann benchmark suite: quality against a converged CPU "
                    "reference, frame times, table build times; writes JSON, plots and REPORT.md.")
    p.add_argument("--quick", action="store_true",
                   help="smoke run for CI (well under a minute): ML 41^3 at 48^2, 2 slice counts, 1 view")
    p.add_argument("--out", default=None,
                   help=f"output folder (default {DEFAULT_OUT}); created if missing, files replaced")
    p.add_argument("--data", default=None,
                   help=f"folder with the MRI volumes (default ${suite.DATA_ENV} or ../shared/data)")
    p.add_argument("--no-speed", action="store_true",
                   help="skip the table-baking and frame-time benchmarks")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--report-only", action="store_true",
                   help="measure nothing: rewrite REPORT.md and the plots from OUT/results.json")
    return p


def jsonable(value):
    """Plain JSON: tuples to lists, numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _versions():
    import numba  # deferred: Numba, for the run record only
    return {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__}


def _speed(quick, progress):
    """Table-baking and frame-time benchmarks, each in its own try: one failing keeps the other."""
    # deferred: moderngl and Numba, for the speed run only (--help and --report-only load no GL)
    from . import bench_interactive, bench_render, bench_tables

    out = {}
    steps = [("tables", lambda: bench_tables.run(quick)),
             ("table_lengths", lambda: suite.table_length_scaling(
                 lengths=(4, 8, 16) if quick else (8, 16, 32, 64), repeats=2 if quick else 3)),
             ("render", lambda: bench_render.run(quick)),
             ("interactive", lambda: bench_interactive.run(quick))]
    bar = suite.Progress(len(steps), "speed", enabled=progress)
    try:
        for key, fn in steps:
            try:
                out[key] = fn()
            except Exception as exc:  # report what failed; the quality results still count
                out[f"{key}_error"] = f"{type(exc).__name__}: {exc}"
            bar.update(note=key)
    finally:
        bar.close()
    return out


def _report_only(out_dir):
    path = out_dir / "results.json"
    if not path.is_file():
        raise InputError(f"--report-only needs {str(path)!r}, which does not exist; run the suite "
                         "first or point --out at a folder holding results.json")
    res = json.loads(path.read_text())
    if "check_rates" in res.get("config", {}):      # derived from the records: recomputed
        res["fidelity_check"] = suite.fidelity_check(res)
    figures, note = plots.make_plots(res, out_dir)
    grid_file = (res.get("grid_info") or {}).get("file")
    if grid_file and not (out_dir / grid_file).is_file():
        grid_file = None
    text = report.render_report(res, figures=figures, grid_file=grid_file, plot_note=note)
    with atomic_path(out_dir / "REPORT.md", force=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {out_dir / 'REPORT.md'} from {path}")
    return 0


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.report_only:
        try:
            return _report_only(Path(args.out) if args.out else DEFAULT_OUT)
        except InputError as exc:
            print(f"slicer-bench: error: {exc}", file=sys.stderr)
            return 2
    command = ("python3 -m benchmarks " + " ".join(shlex.quote(a) for a in
                                                  (sys.argv[1:] if argv is None else argv))).strip()
    out_dir = Path(args.out) if args.out else DEFAULT_OUT
    try:
        if out_dir.exists() and not out_dir.is_dir():
            raise InputError(f"--out {str(out_dir)!r} is a file; give a folder for the results")
        out_dir.mkdir(parents=True, exist_ok=True)
        if args.data is not None and not Path(args.data).is_dir():
            raise InputError(f"--data {args.data!r} is not a folder; give the folder holding "
                             "mri_t1_small.nii.gz and mri_colin27_t1.nii.gz")
        cfg = suite.config(args.quick)
        start = time.perf_counter()
        load = os.getloadavg() if hasattr(os, "getloadavg") else None
        res = suite.run_suite(cfg, folder=args.data, progress=not args.no_progress)
        res["speed"] = {} if args.no_speed else _speed(args.quick, not args.no_progress)
    except InputError as exc:
        print(f"slicer-bench: error: {exc}", file=sys.stderr)
        return 2
    grid = res.pop("grid", None)
    res["run"] = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  "command": command, "runtime_s": time.perf_counter() - start,
                  "cpu": report.cpu_model(), "cpu_count": os.cpu_count(),
                  "load_average_at_start": None if load is None else list(load), **_versions()}
    if load is not None:
        res["run"]["load_note"] = (f"Load average at the start: {load[0]:.2f} (1 min) on "
                                   f"{os.cpu_count()} cores; CPU timings include whatever else ran.")
    check = suite.quick_check(res)
    res["quick_check"] = check
    res["fidelity_check"] = suite.fidelity_check(res)

    grid_file = None
    if grid is not None:
        grid_file = "image_grid.png"
        vmax = plots.image_grid(grid, out_dir / grid_file)
        res["grid_info"] = {"dataset": grid["dataset"], "tf": grid["tf"], "view": grid["view"],
                            "slices": grid["slices"], "vmax": vmax, "file": grid_file}
    figures, note = plots.make_plots(res, out_dir)
    res["figures"] = figures
    res["plot_note"] = note
    with atomic_path(out_dir / "results.json", force=True) as tmp:
        tmp.write_text(json.dumps(jsonable(res), indent=None, separators=(",", ":")) + "\n")
    text = report.render_report(res, figures=figures, grid_file=grid_file, plot_note=note)
    with atomic_path(out_dir / "REPORT.md", force=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    if note:
        print(note, file=sys.stderr)
    for row in res["headline"]:
        r3, r2 = row.get("ratio_slices_3d"), row.get("ratio_slices_2d")
        print(f"{row['dataset']:>22s} {row['tf']:>20s} {row['view']:>12s}: Riemann/preint slices "
              f"3d {'-' if r3 is None else f'{r3:.2f}'}, 2d {'-' if r2 is None else f'{r2:.2f}'}")
    print(f"wrote {out_dir / 'REPORT.md'} in {res['run']['runtime_s']:.0f} s")
    if args.quick and not check["passed"]:
        bad = [p for p in check["pairs"] if not p["passed"]] or [{"slicing": "?", "slices": "?"}]
        p = bad[0]
        print(f"slicer-bench: check failed: pre-integrated error is not below Riemann's at equal "
              f"slices on the spikes TF ({p['slicing']} slicing, {p['slices']} slices"
              + (f": RMSE {p['preint_rmse']:.4g} vs {p['riemann_rmse']:.4g}" if "preint_rmse" in p else "")
              + ")", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
