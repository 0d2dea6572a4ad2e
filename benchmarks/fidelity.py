"""Issue 12's fidelity run: pre-integration with and without the node split against Riemann.

``python3 -m benchmarks.fidelity [OUT] [--only DATASET,...] [--retime] [--report-only]
[--no-large] [--slabs-per-fragment N]``

Every scenario of the quality benchmark (:mod:`benchmarks.suite`): Marschner–Lobb 41³,
the CT phantom ``ct_head_ds2``, ``mri_t1_small`` and ``mri_colin27_t1_ds2``; their TFs
(two each, one for the CT); the views oblique-30, oblique-45 and perspective (the CT: the
suite's axis and oblique-30-15).  Six methods (:data:`METHODS`): for 3D slicing and for 2D
stacks, pre-integration before (``-plain``, ``split="none"``) and after (``split="nodes"``)
the node split, and Riemann.

Reduced from the suite's full run to fit about 45 minutes on two shared cores: images 96²
(Marschner–Lobb: the full run's 160²; the MRI scans as in the suite) and 80² (CT), slice
counts 4..512 (from 4, so that the split's need for 40 dB is measured rather than bounded;
no 1024), one frame-time repeat in the suite's loop (the frame times used are those of
:func:`retime`), rates 1, 2 and 4 slabs per voxel only, no wood-grain or image-grid case.

Frame times (:func:`retime`) are measured twice, interleaved, per scenario: at the
benchmark size (``res["retimed"]``, 7 rounds) and at :data:`LARGE`² with the same view fitted
to it and the same slice counts (``res["retimed_at"]["512"]``, 3 rounds).  At 80–96² a
frame is a few ms of fixed costs (planning, uniforms, read-back); at 512² the fragment work
dominates, so the cost criterion is decided there.

Options: ``--only`` measures some datasets and merges them into OUT/results.json (the
others are kept); ``--retime`` re-measures both frame-time sets of the stored results
(with ``--only``: of those datasets) and rewrites the report; ``--report-only`` rewrites
OUT/REPORT.md and the plot; ``--no-large`` skips the 512² timing.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from pathlib import Path

from . import suite
from .__main__ import jsonable
from .fidelity_report import EQUAL_SLICES, EQUAL_SLICES_LARGE, write_report

METHODS_3D = ("preint-3d-plain", "preint-3d", "riemann-3d")
METHODS_2D = ("preint-2d-plain", "preint-2d", "riemann-2d")
METHODS = METHODS_3D + METHODS_2D
DATASETS = ("marschner_lobb_41", "ct_head_ds2", "mri_t1_small", "mri_colin27_t1_ds2")
VIEWS = ("oblique-30", "oblique-45", "perspective")
CHECK_RATES = (1.0, 2.0, 4.0)
#: Image width = height of the second frame-time set, where fragment work dominates.
LARGE = 512
ROUNDS, ROUNDS_LARGE = 7, 3

RESULTS = Path(__file__).resolve().parent / "results" / "fidelity"


def config(smoke=False):
    """The suite's full configuration cut to this run (module docstring); ``smoke``: tiny."""
    cfg = dataclasses.replace(
        suite.config(False), sizes={"ml": 96, "mri": 96, "ct": 80},
        slice_counts=(4, 8, 16, 32, 64, 128, 256, 512), repeats=1, methods=METHODS,
        views=VIEWS, rates=CHECK_RATES, check_rates=CHECK_RATES,
        wood={"n": 9, "size": 16, "slices": (16,)},
        grid={"dataset": None, "tf": None, "view": None, "slices": 16})
    if smoke:
        cfg = dataclasses.replace(cfg, sizes={"ml": 24, "mri": 24, "ct": 24}, slice_counts=(4, 16),
                                  check_rates=(1.0, 2.0), rates=(1.0, 2.0), tol=1e-3,
                                  max_halvings=4, family_views=(("ct", ("oblique-30-15",)),))
    return cfg


def _of(key_or_row, names):
    """Whether a ``dataset|...`` key or a record with ``dataset`` belongs to ``names``."""
    name = key_or_row.split("|")[0] if isinstance(key_or_row, str) else key_or_row["dataset"]
    return name in names


def merge(old, new, names):
    """``old`` results with the datasets ``names`` replaced by those of ``new``.

    Lists of records (``references``, ``quality``, ``rates``, ``headline``, ``runs``: one per
    run, with the datasets it measured) and dicts keyed
    ``dataset|...`` (``frames``, ``retimed``, each of ``retimed_at``) keep ``old``'s entries
    of other datasets; ``datasets`` likewise; the rest (config, GL, run) is ``new``'s.
    """
    out = dict(new)
    for key in ("references", "quality", "rates", "headline"):
        out[key] = [r for r in old.get(key, []) if not _of(r, names)] + list(new.get(key, []))
    out["datasets"] = ([d for d in old.get("datasets", []) if d["name"] not in names]
                       + list(new.get("datasets", [])))
    for key in ("frames", "retimed"):
        out[key] = {k: v for k, v in old.get(key, {}).items() if not _of(k, names)}
        out[key].update(new.get(key, {}))
    out["retimed_at"] = {}
    for size in set(old.get("retimed_at", {})) | set(new.get("retimed_at", {})):
        kept = {k: v for k, v in old.get("retimed_at", {}).get(size, {}).items() if not _of(k, names)}
        out["retimed_at"][size] = {**kept, **new.get("retimed_at", {}).get(size, {})}
    out["runs"] = ([r for r in old.get("runs", []) if not set(r.get("datasets", ())) <= set(names)]
                   + list(new.get("runs", [])))
    for key in ("retimed_rounds", "retimed_at_rounds"):
        if key in old and key not in new:
            out[key] = old[key]
    return out


def run(out, *, only=DATASETS, smoke=False):
    """Measure the datasets ``only``, merge them into OUT/results.json, and return the results."""
    t0 = time.time()
    res = suite.run_suite(config(smoke), progress=False, keep_grid=False, only=set(only))
    res["run"] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                  "command": "python3 -m benchmarks.fidelity " + str(out)
                  + ("" if set(only) == set(DATASETS) else " --only " + ",".join(only)),
                  "runtime_s": time.time() - t0, "datasets": sorted(only)}
    res["runs"] = [res["run"]]
    path = Path(out) / "results.json"
    if path.is_file() and set(only) != set(DATASETS):
        res = merge(json.loads(path.read_text()), jsonable(res), set(only))
    return res


def _needed_count(entry):
    """The slice count timed for a headline entry: its need for the target, rounded up."""
    return None if entry["needed"] is None else int(math.ceil(entry["needed"] - 1e-9))


def timing_key(dataset, view, method, count, tf_label):
    """``dataset|view|method|count|tf label``: the key of a retimed frame."""
    return suite.frame_key(dataset, view, method, count) + "|" + tf_label


def retime_jobs(res, size=None, *, equal_slices=EQUAL_SLICES, only=None):
    """The frames to time, grouped by scenario.

    Per scenario (headline row) and method: the count it needs for the PSNR target, Riemann's
    largest count where Riemann never reaches it (the bound of the cost ratio), and
    ``equal_slices``.  ``size``: image width = height (None: the benchmark's size).

    Returns
    -------
    dict
        ``{(dataset, view, tf label): {key: (volume, camera, tf, method, count)}}``.
    """
    cfg = res["config"]
    top = max(cfg["slice_counts"])
    vols = {v.name: (v, fam) for v, fam in suite.datasets(suite.config(False))[0]}
    scenes = {}
    for h in res["headline"]:
        if only is not None and h["dataset"] not in only:
            continue
        vol, family = vols[h["dataset"]]
        label = h["tf_label"]
        tf = suite.transfer_functions(vol, family)[label]
        cam = suite.make_camera(vol, h["view"], size or cfg["sizes"][family])
        jobs = scenes.setdefault((h["dataset"], h["view"], label), {})
        for method in METHODS:
            entry = h["methods"].get(method)
            if entry is None:
                continue
            need = _needed_count(entry)
            counts = [need] if need is not None else [top] if method.startswith("riemann") else []
            for count in counts + list(equal_slices):
                jobs.setdefault(timing_key(vol.name, h["view"], method, count, label),
                                (vol, cam, tf, method, count))
    return scenes


def time_frame(job, renderer, table_size, slabs_per_fragment=1, clock="wall"):
    """One frame's ms: wall clock with the read-back, or (``clock="gpu"``) the timer query's
    time of its draws (on a GPU the fragment work alone; a few ms of per-frame Python then
    hide it from the wall clock)."""
    from slicer.engine.renderer import render  # deferred: moderngl, only when measuring frames

    vol, cam, tf, method, count = job
    opts = dict(suite.frame_options(method, count, table_size, None), slabs_per_fragment=slabs_per_fragment)
    t0 = time.perf_counter()
    frame = render(vol, cam, tf, **opts, renderer=renderer)
    frame.image
    renderer.ctx.finish()
    wall = 1e3 * (time.perf_counter() - t0)
    if clock == "wall":
        return wall
    if frame.info.gpu_time_ms is None:
        raise SystemExit("--clock gpu: this GL has no timer query (or a frame took over 4.29 s); "
                         "use --clock wall")
    return frame.info.gpu_time_ms


def time_scene(jobs, *, rounds, table_size, warm=None, slabs_per_fragment=1, clock="wall"):
    """Median wall ms per job of one scenario, interleaved over ``rounds``.

    One renderer per method (its table cache then holds every count's table, so that no timed
    frame bakes).  Warm-up: each job once at ``warm`` (a ``{key: job}`` of the same frames at
    a smaller image: programs and tables for a fraction of the cost) or at its own size, then
    the cheapest job of each method once at its own size (framebuffers).
    """
    from slicer.engine.renderer import Renderer  # deferred: moderngl, only when measuring frames

    methods = sorted({job[3] for job in jobs.values()})
    renderers = {m: Renderer() for m in methods}
    times = {key: [] for key in jobs}
    try:
        for key, job in (warm or jobs).items():
            time_frame(job, renderers[job[3]], table_size, slabs_per_fragment, clock)
        if warm:
            for m in methods:
                job = min((j for j in jobs.values() if j[3] == m), key=lambda j: j[4])
                time_frame(job, renderers[m], table_size, slabs_per_fragment, clock)
        for _ in range(rounds):
            for key, job in jobs.items():
                times[key].append(time_frame(job, renderers[job[3]], table_size, slabs_per_fragment, clock))
    finally:
        for r in renderers.values():
            r.release()
    return {key: statistics.median(v) for key, v in times.items()}


def retime(res, *, large=True, only=None, rounds=ROUNDS, rounds_large=ROUNDS_LARGE, size=LARGE,
           slabs_per_fragment=1, clock="wall", log=lambda line: print(line, flush=True)):
    """Frame times again, interleaved, at the benchmark size and (``large``) at ``size``².

    The suite times one method after the other; on shared cores the load drifts between
    them.  Here every frame of a scenario is timed once per round and the median over the
    rounds kept, so the methods see the same load.  Frames: :func:`retime_jobs` (the TF is
    part of the key: the split skips pieces in zero extinction).  Adds ``res["retimed"]``
    and ``res["retimed_at"][str(size)]`` (``{key: median wall ms}``, keys of
    :func:`timing_key`), ``res["retimed_rounds"]`` and ``res["retimed_at_rounds"]``;
    with ``only``, the other datasets' times are kept.  ``slabs_per_fragment``: every frame
    integrates that many slabs per fragment (recorded as ``res["timing_slabs_per_fragment"]``); ``clock``:
    ``"wall"`` or ``"gpu"`` (:func:`time_frame`; recorded as ``res["timing_clock"]``).
    """
    table_size = res["config"]["table_size"]
    small = retime_jobs(res, only=only)
    big = retime_jobs(res, size, equal_slices=EQUAL_SLICES_LARGE, only=only) if large else {}
    new, new_large = {}, {}
    for scene, jobs in small.items():
        t0 = time.time()
        new.update(time_scene(jobs, rounds=rounds, table_size=table_size,
                              slabs_per_fragment=slabs_per_fragment, clock=clock))
        if scene in big:
            new_large.update(time_scene(big[scene], rounds=rounds_large, table_size=table_size,
                                        slabs_per_fragment=slabs_per_fragment,
                                        clock=clock,
                                        warm={k: small_job for k, small_job in jobs.items()
                                              if k in big[scene]}))
        log(f"retimed {'/'.join(scene)} in {time.time() - t0:.0f} s")
    keep = (lambda k: only is not None and not _of(k, only))
    res["retimed"] = {**{k: v for k, v in res.get("retimed", {}).items() if keep(k)}, **new}
    res["retimed_rounds"] = rounds
    if large:
        at = res.setdefault("retimed_at", {})
        old = at.get(str(size), {})
        at[str(size)] = {**{k: v for k, v in old.items() if keep(k)}, **new_large}
        res["retimed_at_rounds"] = {str(size): rounds_large}
        res["retimed_at_date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    res["retimed_date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    res["timing_slabs_per_fragment"] = slabs_per_fragment
    res["timing_clock"] = clock
    return res


def _write(res, out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(jsonable(res)) + "\n")


def parse_args(argv):
    p = argparse.ArgumentParser(prog="python3 -m benchmarks.fidelity", description=__doc__.split("\n")[0])
    p.add_argument("out", nargs="?", default=str(RESULTS), help="results folder")
    p.add_argument("--only", default=None, help="comma-separated dataset names (default: all)")
    p.add_argument("--retime", action="store_true", help="re-measure the frame times only")
    p.add_argument("--report-only", action="store_true", help="rewrite REPORT.md and the plot")
    p.add_argument("--no-large", action="store_true", help=f"skip the {LARGE}² frame times")
    p.add_argument("--smoke", action="store_true", help="tiny images and counts (a test)")
    p.add_argument("--slabs-per-fragment", type=int, default=1, metavar="N",
                   help="time every method's frames with N slabs per fragment (default 1)")
    p.add_argument("--clock", choices=("wall", "gpu"), default="wall",
                   help="frame time: wall clock with the read-back (default), or the GL timer "
                        "query's time of the draws (on a real GPU, where per-frame Python would "
                        "hide the fragment work)")
    args = p.parse_args(argv)
    if args.only is not None:
        args.only = tuple(s.strip() for s in args.only.split(",") if s.strip())
        unknown = set(args.only) - set(DATASETS)
        if unknown:
            p.error(f"unknown dataset(s) {sorted(unknown)}; choose from {', '.join(DATASETS)}")
    return args


def main(argv):
    args = parse_args(argv)
    out = Path(args.out)
    if args.report_only or args.retime:
        res = json.loads((out / "results.json").read_text())
    else:
        res = run(out, only=args.only or DATASETS, smoke=args.smoke)
        _write(res, out)
    if not args.report_only:
        retime(res, large=not args.no_large, only=set(args.only) if args.only else None,
               rounds=2 if args.smoke else ROUNDS, rounds_large=1 if args.smoke else ROUNDS_LARGE,
               size=48 if args.smoke else LARGE, slabs_per_fragment=args.slabs_per_fragment, clock=args.clock)
        _write(res, out)
    print(write_report(res, out))


if __name__ == "__main__":
    main(sys.argv[1:])
