"""The Markdown report of a benchmark run (``REPORT.md``), from the results dict alone."""
from __future__ import annotations

import math

__all__ = ["cpu_model", "render_report", "fidelity_section"]


def cpu_model():
    """The CPU model name from ``/proc/cpuinfo`` (None where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _f(v, fmt=".3g"):
    if v is None:
        return "–"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    return format(v, fmt)


def _table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _ratio(row, label):
    r = row.get(f"ratio_slices_{label}")
    t = row.get(f"ratio_time_{label}")
    bound = row.get(f"ratio_bound_{label}")
    if bound == "both_at_first":
        return "both ≤ first", "–"
    if r is None:
        return "–", "–"
    pre = {">": "> ", ">=": "≥ ", "<=": "≤ "}.get(bound, "")
    return pre + f"{r:.2f}", ("–" if t is None else pre + f"{t:.2f}")


def _needed(entry):
    if entry is None:
        return "–"
    if entry["needed"] is None:
        return "never"
    mark = "≤ " if entry["status"] == "at_first" else ""
    return f"{mark}{entry['needed']:.0f}"


def headline_section(res):
    methods = res["config"]["methods"]
    head = ["dataset", "TF", "view"] + [f"{m} slices" for m in methods] + \
           [f"{m} ms" for m in methods] + ["3D R/P slices", "3D R/P time", "2D R/P slices",
                                           "2D R/P time"]
    rows = []
    for row in res["headline"]:
        ms = row["methods"]
        r3, t3 = _ratio(row, "3d")
        r2, t2 = _ratio(row, "2d")
        rows.append([row["dataset"], row["tf"], row["view"]]
                    + [_needed(ms.get(m)) for m in methods]
                    + [_f((ms.get(m) or {}).get("frame_ms"), ".1f") for m in methods]
                    + [r3, t3, r2, t2])
    return _table(head, rows)


def _median(values):
    v = sorted(values)
    return v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])


def summary_section(res):
    """Headline ratios per TF kind (smooth, spikes) and slicing: medians of exact crossings, bounds apart."""
    lines = []
    kinds = list(dict.fromkeys(r.get("tf_label") or r["tf"] for r in res["headline"]))
    for kind in kinds:
        rows = [r for r in res["headline"] if (r.get("tf_label") or r["tf"]) == kind]
        for label in ("3d", "2d"):
            exact = [r for r in rows if r.get(f"ratio_bound_{label}") == "="]
            lower = [r for r in rows if r.get(f"ratio_bound_{label}") == ">"]
            upper = [r for r in rows if r.get(f"ratio_bound_{label}") == ">="]
            parts = []
            if exact:
                sl = [r[f"ratio_slices_{label}"] for r in exact]
                tm = [r[f"ratio_time_{label}"] for r in exact if r.get(f"ratio_time_{label}")]
                parts.append(f"Riemann needs a median **{_median(sl):.2f}×** the slices of "
                             f"pre-integration (range {min(sl):.2f}–{max(sl):.2f}, {len(exact)} "
                             f"scenarios)" + (f" and **{_median(tm):.2f}×** its frame time"
                                              if tm else ""))
            if lower:
                sl = [r[f"ratio_slices_{label}"] for r in lower]
                tm = [r[f"ratio_time_{label}"] for r in lower if r.get(f"ratio_time_{label}")]
                parts.append(f"in {len(lower)} scenarios Riemann never reached the target within "
                             f"{max(res['config']['slice_counts'])} slices: ratio > "
                             f"{min(sl):.2f}–{max(sl):.2f} in slices"
                             + (f", > {min(tm):.2f}–{max(tm):.2f} in time" if tm else ""))
            if upper:
                parts.append(f"in {len(upper)} scenarios pre-integration already met it at the "
                             f"smallest count (ratios are then lower bounds: "
                             + ", ".join(f"≥ {r[f'ratio_slices_{label}']:.2f}" for r in upper) + ")")
            riemann_first = [r for r in rows if r.get(f"ratio_bound_{label}") == "<="]
            if riemann_first:
                parts.append(f"in {len(riemann_first)} scenarios Riemann already met it at the "
                             f"smallest count (ratios are then upper bounds: "
                             + ", ".join(f"≤ {r[f'ratio_slices_{label}']:.2f}" for r in riemann_first)
                             + ")")
            both = [r for r in rows if r.get(f"ratio_bound_{label}") == "both_at_first"]
            if both:
                parts.append(f"in {len(both)} scenarios both met it at the smallest count "
                             f"({min(res['config']['slice_counts'])}: no ratio)")
            missing = (len(rows) - len(exact) - len(lower) - len(upper) - len(riemann_first)
                       - len(both))
            if missing:
                parts.append(f"{missing} scenarios without a pre-integrated crossing")
            lines.append(f"* **{kind}** TF, {label.upper()} slicing: " + ("; ".join(parts) or "no data")
                         + ".")
    return "\n".join(lines)


def equal_slices_section(res):
    """Median Riemann/pre-integrated RMSE at equal slice counts, per TF kind and slicing."""
    by = {}
    for r in res["quality"]:
        by[(r["dataset"], r["tf"], r["view"], r["method"], r["slices_requested"])] = r
    lines = []
    kinds = list(dict.fromkeys(r.get("tf_label") or r["tf"] for r in res["quality"]))
    for kind in kinds:
        for label in ("3d", "2d"):
            ratios = []
            for (d, tf, v, m, n), r in by.items():
                if m != f"preint-{label}" or (r.get("tf_label") or tf) != kind:
                    continue
                other = by.get((d, tf, v, f"riemann-{label}", n))
                if other is not None and r["rmse"] > 0:
                    ratios.append(other["rmse"] / r["rmse"])
            if ratios:
                lines.append(f"* **{kind}** TF, {label.upper()} slicing: Riemann RMSE / "
                             f"pre-integrated RMSE at equal slices: median **{_median(ratios):.2f}×** "
                             f"(range {min(ratios):.2f}–{max(ratios):.2f}, {len(ratios)} pairs)")
    return "\n".join(lines)


def fidelity_section(res):
    """Issue 12's pass/fail table (:func:`benchmarks.suite.fidelity_check`)."""
    check = res.get("fidelity_check")
    if not check or not check["rows"]:
        return "No fidelity check (no scenario with both methods)."
    rates = res["config"]["check_rates"]
    head = ["dataset", "TF", "view", "slicing"] + \
           [f"P / R dB at {_f(r, 'g')}/voxel" for r in rates] + \
           ["P ms to target", "R ms to target", "passed"]
    rows = []
    for r in check["rows"]:
        rows.append([r["dataset"], r["tf"], r["view"], r["slicing"].upper()]
                    + [f"{_f(a, '.1f')} / {_f(b, '.1f')}" for _, a, b in r["psnr"]]
                    + [_f(r["cost_preint"], ".1f"), _f(r["cost_riemann"], ".1f") if
                       r["cost_riemann"] is not None else "never", "yes" if r["passed"] else "**no**"])
    verdict = (f"**{'All' if check['passed'] else 'Not all'}** {len(check['rows'])} scenario × "
               f"slicing rows pass: pre-integrated PSNR ≥ Riemann's + {check['margin_db']:g} dB at "
               f"{', '.join(_f(r, 'g') for r in rates)} slabs per voxel, and its cost of the PSNR "
               "target (frame time at the slices it needs) ≤ Riemann's.")
    return verdict + "\n\n" + _table(head, rows)


def render_report(res, *, figures, grid_file=None, plot_note=None):
    """The report's Markdown text.

    Parameters
    ----------
    res : dict
        The results written to ``results.json`` (see :mod:`benchmarks.__main__`).
    figures : dict
        ``{caption: file name}`` of the plots, relative to the report.
    grid_file : str, optional
        The image grid's file name.
    plot_note : str, optional
        Why plots are missing.
    """
    cfg, run, gl = res["config"], res["run"], res.get("gl") or {}
    out = [f"# Benchmark report{' (quick run)' if cfg['quick'] else ''}", ""]
    out += ["Pre-integrated vs Riemann texture slicing against a converged CPU reference.", ""]
    out += ["## Machine and run", "",
            f"* Date: {run['date']}",
            f"* Command: `{run['command'].strip()}`",
            f"* Runtime: {run['runtime_s']:.0f} s",
            f"* CPU: {run.get('cpu') or 'unknown'} ({run.get('cpu_count')} logical cores)",
            f"* GL: {gl.get('renderer')} / {gl.get('version')} ({gl.get('vendor')})",
            f"* Python {run.get('python')}, numpy {run.get('numpy')}, numba {run.get('numba')}",
            ""]
    if "llvmpipe" in str(gl.get("renderer", "")).lower():
        out += ["GL is Mesa **llvmpipe**: the GPU is emulated on the CPU cores above, so frame "
                "times measure a software rasteriser sharing cores with everything else; ratios "
                "between methods measured side by side are the meaningful numbers.", ""]
    if run.get("load_note"):
        out += [run["load_note"], ""]
    if res.get("skipped"):
        out += ["Skipped: " + "; ".join(res["skipped"]) + ".", ""]
    out += ["## Setup", "",
            f"* Datasets: " + "; ".join(
                f"{d['name']} ({'×'.join(map(str, d['shape_xyz']))} {d['dtype']}, spacing "
                f"{'×'.join(_f(s, 'g') for s in d['spacing'])}, image {d['image_size']}²)"
                for d in res["datasets"]),
            "* TFs: *smooth* = the `ramp` preset with extinction ×20 on Marschner–Lobb, the `mri` "
            "preset on MRI; *spikes* = the `spikes` preset (five narrow peaks) with extinction ×10 "
            "on Marschner–Lobb, rescaled to the data range on MRI; `ct-bone` on the CT phantom",
            f"* Views: {', '.join(cfg['views'])} (axis: looking down −z; oblique-30: azimuth "
            f"30°, elevation 20°; oblique-45: azimuth 45°, elevation 35.26°; perspective: "
            f"azimuth 30°, elevation 20°, fov 30°)"
            + "".join(f"; {fam}: {', '.join(v)}" for fam, v in cfg.get("family_views") or ())
            + " (oblique-30-15: azimuth 30°, elevation 15°)",
            f"* Slice counts: {', '.join(map(str, cfg['slice_counts']))}; methods: "
            f"{', '.join(cfg['methods'])}; TF table size {cfg['table_size']}",
            f"* Errors over all pixels and RGBA channels (premultiplied, linear); ΔE is CIEDE2000 "
            f"of the sRGB image over white; frame time: median wall clock over {cfg['repeats']} "
            f"frames after a warm-up, each ending with `ctx.finish()` (read-back included)",
            ""]

    out += ["## Headline: slices and time to reach PSNR "
            f"{cfg['psnr_target']:g} dB", "",
            "Slices each method needs (interpolated in log slices between measured counts; "
            "`≤` = already at the smallest count, `never` = not within "
            f"{max(cfg['slice_counts'])}), its frame time at that count (ms, rendered at "
            "⌈slices⌉), and Riemann/pre-integrated ratios (R/P; `>` = Riemann never got "
            "there, so the ratio is a lower bound from the largest count; `≥`/`≤` = "
            "pre-integration/Riemann met it at the smallest count, so the ratio is a "
            "lower/upper bound).", "",
            summary_section(res), "", "At equal slices (equal cost in slabs):", "", equal_slices_section(res), "",
            headline_section(res), ""]
    out += ["## Fidelity check (issue 12)", "", fidelity_section(res), ""]

    if figures:
        out += ["## Figures", ""]
        for cap, name in figures.items():
            out += [f"### {cap}", "", f"![{cap}]({name})", ""]
    elif plot_note:
        out += [f"Plots: {plot_note}.", ""]
    if grid_file:
        g = res.get("grid_info") or {}
        out += ["### Image grid", "",
                f"{g.get('dataset')} / {g.get('tf')} / {g.get('view')} at {g.get('slices')} "
                f"slices over white; bottom row: max abs RGBA error per pixel "
                f"(black 0 → white {_f(g.get('vmax'))}).", "", f"![image grid]({grid_file})", ""]

    out += ["## Sampling-rate invariance", "",
            f"Rates {', '.join(_f(r, 'g') for r in cfg['rates'])} slabs per voxel, view "
            f"{cfg['rate_view']}. `alpha bias` is mean render α − mean reference α: opacity "
            "correction must keep it near 0 at every rate; spread = max − min over the rates.", ""]
    rows = [[r["dataset"], r["tf"], r["method"], _f(r["alpha_bias_spread"]),
             ", ".join(_f(b, ".2g") for b in r["alpha_bias"]),
             ", ".join(_f(p, ".1f") for p in r["psnr"])] for r in res.get("rate_invariance", [])]
    out += [_table(["dataset", "TF", "method", "alpha-bias spread", "alpha bias per rate",
                    "PSNR per rate (dB)"], rows), ""]

    out += ["## Wood grain", "",
            "A thin absorbing layer seen at 30°: view-aligned slabs cut it into rings. "
            "Ring amplitude = amplitude of the α error at the slice-ring frequency (3D slicing; "
            "2D stacks are parallel to the layer and show none).", ""]
    rows = [[r["method"], r["slices"], _f(r["ring_amplitude"]), _f(r["ring_period_px"], ".3g"),
             _f(r["psnr"], ".1f"), _f(r["max_abs"])] for r in res.get("wood_grain", [])]
    out += [_table(["method", "slices", "ring amplitude", "ring period (px)", "PSNR (dB)",
                    "max abs"], rows), ""]

    out += ["## Reference convergence", "",
            f"Each reference halves its sub-step until no pixel channel changes by more than "
            f"tol = {cfg['tol']:g} (at most {cfg['max_halvings']} halvings; the error left is "
            "about tol/3).", ""]
    rows = [[r["dataset"], r["tf"], r["view"], _f(r["step"], ".3g"), r["halvings"],
             _f(r["max_change"], ".2g"), "yes" if r["converged"] else "**no**",
             _f(r["time_s"], ".1f")] for r in res["references"]]
    out += [_table(["dataset", "TF", "view", "final step", "halvings", "max change",
                    "converged", "time (s)"], rows), ""]

    speed = res.get("speed") or {}
    out += ["## Speed", ""]
    t = speed.get("tables")
    if t:
        sc = t.get("scaling") or {}
        out += ["Table baking (`benchmarks/bench_tables.py`, medians after warm-up, "
                f"{t.get('cpu_threads')} threads unless noted):", "",
                f"* first call (Numba compile or cache load, {t.get('numba_cache')}): "
                f"{_f(t.get('first_call_s'))} s",
                f"* exact 256² 2D: {_f(1e3 * t['exact_2d_256_s'])} ms; exact 256²×64 3D: "
                f"{_f(t.get('exact_3d_256x64_s'))} s; approx/exact (2D) = "
                f"{_f(t.get('approx_over_exact_2d'))}",
                f"* scaling in n ({sc.get('threads', '?')} thread, L={sc.get('lengths')}): "
                f"sizes {sc.get('sizes')}, fitted exponent {_f(sc.get('fitted_exponent'))}",
                ]
        bf = t.get("bruteforce") or {}
        if bf:
            out.append(f"* O(n³) brute force / exact at n={bf.get('size')}: "
                       f"{_f(bf.get('entrywise_over_exact'))}×")
        vtk = t.get("vtk") or {}
        if vtk:
            out.append(f"* VTK `vtkUnstructuredGridPreIntegration` at {vtk['size']}²×{vtk['lengths']}: "
                       f"incremental / exact {_f(vtk['incremental_over_exact'])}× (max error "
                       f"{_f(vtk['incremental_max_err'], '.2g')}), direct / exact "
                       f"{_f(vtk['direct_over_exact'])}× (max error {_f(vtk['direct_max_err'], '.2g')}); "
                       f"exact max error {_f(vtk['exact_max_err_same_lengths'], '.2g')}")
        out.append("")
    ls = speed.get("table_lengths")
    if ls:
        out += [f"Exact bake time vs lengths L at n={ls['size']}: "
                + ", ".join(f"L={L}: {_f(s)} s" for L, s in zip(ls["lengths"], ls["seconds"]))
                + f"; fitted exponent {_f(ls['fitted_exponent'])}.", ""]
    r = speed.get("render")
    if r:
        out += [f"Frame times (`benchmarks/bench_render.py`): {r['volume']} at {r['image']}, "
                f"upload {_f(r['upload_ms']['3d'])} ms (3D) / {_f(r['upload_ms']['2d_stack'])} ms "
                f"(2D stack), table bake {_f(r['bake_ms'])} ms (reported apart from frames).", ""]
        rows = []
        frames = {(f["slicing"], f["slices"], f["method"]): f for f in r["frames"]}
        for (slicing, slices, method), f in frames.items():
            if method != "preint":
                continue
            rie = frames.get((slicing, slices, "riemann"))
            rows.append([slicing, slices, _f(f["frame_wall_ms"], ".1f"),
                         _f(rie["frame_wall_ms"] if rie else None, ".1f"),
                         _f(f["frame_wall_ms"] / rie["frame_wall_ms"] if rie else None, ".2f"),
                         _f(f["fraction_of_ceiling"], ".2f"),
                         _f(rie["fraction_of_ceiling"] if rie else None, ".2f")])
        out += [_table(["slicing", "slices", "preint ms", "riemann ms", "preint/riemann",
                        "preint fraction of ceiling", "riemann fraction of ceiling"], rows), ""]
    out += interactive_section(speed.get("interactive"))
    for key in ("tables", "table_lengths", "render", "interactive"):
        if speed.get(f"{key}_error"):
            out += [f"* {key} benchmark failed: {speed[f'{key}_error']}", ""]
    if res.get("quick_check"):
        q = res["quick_check"]
        n_ok = sum(p["passed"] for p in q["pairs"])
        out += ["## Equal-slices check (what `--quick` asserts)", "",
                f"Pre-integrated RMSE below Riemann's at equal slices on the spikes TF, same "
                f"slicing: **{'passed' if q['passed'] else 'FAILED'}** ({n_ok} of "
                f"{len(q['pairs'])} pairs).", ""]
        shown = q["pairs"] if len(q["pairs"]) <= 20 else [p for p in q["pairs"] if not p["passed"]]
        if shown:
            out += [_table(["dataset", "view", "slicing", "slices", "preint RMSE", "riemann RMSE"],
                           [[p["dataset"], p["view"], p["slicing"], p["slices"],
                             _f(p["preint_rmse"]), _f(p["riemann_rmse"])] for p in shown]), ""]
    out += ["All numbers: `results.json` beside this report.", ""]
    return "\n".join(out)


def interactive_section(res):
    """Report lines of ``benchmarks/bench_interactive.py``: TF edit -> next exact frame."""
    if not res:
        return []
    rows = [[c["shading"], c["renderer"], _f(c["draw_ms"], ".1f"), _f(c["edit_ms"], ".1f"),
             _f(c["added_ms"], ".1f"), _f(c["bake_and_upload_ms"], ".1f"),
             _f(c.get("updated_fraction"), ".2f"), _f(c["max_diff_vs_cold"], ".1e")]
            for c in res["cases"]]
    return [f"TF edit -> next exact frame (`benchmarks/bench_interactive.py`): {res['volume']} at "
            f"{res['image']}, table {res['table']}, orthographic 3D slicing; before: a new TF bakes "
            "the whole table, after: `Renderer(live_tables=True)` re-bakes what the edit reaches.", "",
            _table(["shading", "renderer", "draw ms", "edit frame ms", "added ms", "bake+upload ms",
                    "updated share", "settled vs cold"], rows), ""] + _kernel_lines(res.get("kernel"))


def _kernel_lines(rows):
    if not rows:
        return []
    table = [[r["shading"], r["edit"], _f(r["update_ms"], ".1f"), _f(r["full_bake_ms"], ".1f"),
              _f(r["update_ms"] / r["full_bake_ms"], ".2f"), _f(r["updated_fraction"], ".2f")]
             for r in rows]
    return ["Table work alone (minimum of repeats, interleaved):", "",
            _table(["shading", "edit", "re-bake ms", "full bake ms", "ratio", "updated share"], table), ""]
