"""Tables and a plot of :mod:`benchmarks.fidelity`'s results (equal slices, equal time, pass/fail).

Per slicing (3D, 2D), three methods: *before* (``preint-*-plain``, ``split="none"``),
*after* (``preint-*``, ``split="nodes"``) and Riemann.  Issue 12's rule per scenario:
pre-integration's PSNR ≥ Riemann's + 3 dB at 1 and 2 slabs per voxel, and its cost of
40 dB (frame time at the slices it needs) ≤ Riemann's.  The cost is decided on the frame
times at the large image (``res["retimed_at"]``, 512²) where they exist: at the benchmark's
80–96² a frame is mostly fixed per-frame costs, not the renderer's per-fragment work.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["SLICINGS", "methods_of", "large_size", "frame_ms", "equal_slice_rows",
           "equal_time_rows", "check_rows", "summary_rows", "plot_time_to_target", "write_report"]

SLICINGS = ("3d", "2d")
MARGIN_DB = 3.0
PSNR_RATES = (1.0, 2.0)
VARIANTS = ("plain", "split", "best")
#: Slice counts timed at equal slices (besides each method's need for the target):
#: :func:`benchmarks.fidelity.retime` times them, the report tabulates them.
EQUAL_SLICES = (16, 64, 256)
EQUAL_SLICES_LARGE = (64,)
_INF = float("inf")


def methods_of(slicing):
    """``(before, after, riemann)`` method names of a slicing ("3d" or "2d")."""
    return f"preint-{slicing}-plain", f"preint-{slicing}", f"riemann-{slicing}"


def large_size(res):
    """The large image size of the stored frame times as a string ("512"), or None."""
    sizes = [s for s, times in res.get("retimed_at", {}).items() if times]
    return max(sizes, key=int) if sizes else None


def frame_ms(res, dataset, view, method, count, tf_label, size=None):
    """Median wall ms of one frame, or None when not measured.

    ``size`` None: the benchmark size (the interleaved times, else the suite's); a
    ``retimed_at`` key ("512"): the large image.
    """
    if count is None:
        return None
    key = f"{dataset}|{view}|{method}|{int(count)}"
    if size is not None:
        return res.get("retimed_at", {}).get(size, {}).get(f"{key}|{tf_label}")
    retimed = res.get("retimed", {})
    if f"{key}|{tf_label}" in retimed:
        return retimed[f"{key}|{tf_label}"]
    frame = res.get("frames", {}).get(key)
    return None if frame is None else frame["wall_ms"]


def _scenes(res):
    return [(h["dataset"], h["tf"], h["view"], h.get("tf_label") or h["tf"]) for h in res["headline"]]


def _psnr(res):
    return {(r["dataset"], r["tf"], r["view"], r["method"], r["rate"]): r["psnr"] for r in res["rates"]}


def equal_slice_rows(res, slicing):
    """PSNR (dB; inf = identical, None = not rendered) per scenario, rate and method."""
    psnr = _psnr(res)
    rows = []
    for dataset, tf, view, label in _scenes(res):
        for rate in res["config"]["check_rates"]:
            row = {"dataset": dataset, "tf": label, "view": view, "rate": rate}
            for m in methods_of(slicing):
                row[m] = psnr.get((dataset, tf, view, m, rate))
            rows.append(row)
    return rows


def _count(entry):
    return None if entry is None or entry["needed"] is None else int(math.ceil(entry["needed"] - 1e-9))


def equal_time_rows(res, slicing):
    """Per scenario and method: slices needed for the target, status, frame times there.

    Each method's entry: ``needed``, ``status`` ("interpolated", "at_first", "never"),
    ``count`` (the timed count), ``ms`` (benchmark size) and ``ms_large``.  Riemann's
    ``top_ms``/``top_ms_large``: its frame at the largest count (a bound when it never gets there).
    """
    size, top = large_size(res), max(res["config"]["slice_counts"])
    rows = []
    for h in res["headline"]:
        label = h.get("tf_label") or h["tf"]
        row = {"dataset": h["dataset"], "tf": label, "view": h["view"]}
        for m in methods_of(slicing):
            e = h["methods"].get(m)
            count = _count(e)
            row[m] = {"needed": None if e is None else e["needed"],
                      "status": "never" if count is None else e["status"], "count": count,
                      "ms": frame_ms(res, h["dataset"], h["view"], m, count, label),
                      "ms_large": frame_ms(res, h["dataset"], h["view"], m, count, label, size)}
        r = methods_of(slicing)[2]
        row[r]["top_ms"] = frame_ms(res, h["dataset"], h["view"], r, top, label)
        row[r]["top_ms_large"] = frame_ms(res, h["dataset"], h["view"], r, top, label, size)
        rows.append(row)
    return rows


def _cost(entry, use_large):
    return entry["ms_large"] if use_large else entry["ms"]


def _verdict(pairs, entry, riemann, use_large):
    """PSNR rule, cost rule and both for one pre-integration entry against Riemann."""
    ok_psnr = all(r is not None and p is not None and p >= r + MARGIN_DB for _, p, r in pairs)
    cost_p, cost_r = _cost(entry, use_large), _cost(riemann, use_large)
    ok_cost = cost_p is not None and (riemann["status"] == "never" or
                                      (cost_r is not None and cost_p <= cost_r))
    return ok_psnr, ok_cost


def check_rows(res, slicing, variant, *, large=True):
    """Issue 12's pass/fail per scenario of ``variant``: "plain", "split" or "best".

    ``large``: decide the cost rule on the large image's frame times where measured (the
    report's rule); False: on the benchmark size's (for comparison).

    "best": of the two pre-integrations that meet the PSNR rule, the one with the smaller
    cost (at the large size where measured); ``chosen`` names it (None: neither meets it).
    The cost rule counts Riemann never reaching the target as a pass and a pre-integration
    that never reaches it as a fail.
    """
    plain, split, riemann = methods_of(slicing)
    psnr = _psnr(res)
    times = {(r["dataset"], r["view"], r["tf"]): r for r in equal_time_rows(res, slicing)}
    use_large = large and large_size(res) is not None
    out = []
    for dataset, tf, view, label in _scenes(res):
        t = times[(dataset, view, label)]
        verdicts = {}
        for m in (plain, split):
            pairs = []
            for rate in PSNR_RATES:
                p, r = (psnr.get((dataset, tf, view, x, rate)) for x in (m, riemann))
                pairs.append((rate, p, r))
            verdicts[m] = (pairs,) + _verdict(pairs, t[m], t[riemann], use_large)
        if variant == "best":
            ok = [m for m in (plain, split) if verdicts[m][1]]
            costed = [m for m in ok if _cost(t[m], use_large) is not None]
            chosen = (min(costed, key=lambda m: _cost(t[m], use_large)) if costed
                      else ok[0] if ok else None)
        else:
            chosen = plain if variant == "plain" else split
        pairs, ok_psnr, ok_cost = verdicts[chosen or split]
        if chosen is None:
            ok_psnr = False
        out.append({"dataset": dataset, "tf": label, "view": view, "chosen": chosen,
                    "psnr": pairs, "cost": (t[chosen or split]["ms"], t[riemann]["ms"]),
                    "cost_large": (t[chosen or split]["ms_large"], t[riemann]["ms_large"]),
                    "riemann_status": t[riemann]["status"],
                    "psnr_ok": ok_psnr, "cost_ok": ok_cost, "passed": ok_psnr and ok_cost})
    return out


def summary_rows(res):
    """Per slicing and variant: scenarios, and how many meet the PSNR rule, the cost rule, both.

    ``cost_ok_small``/``passed_small``: the same with the cost decided at the benchmark size.
    """
    rows = []
    for slicing in SLICINGS:
        for variant in VARIANTS:
            c = check_rows(res, slicing, variant)
            small = check_rows(res, slicing, variant, large=False)
            rows.append({"slicing": slicing, "variant": variant, "scenarios": len(c),
                         "psnr_ok": sum(r["psnr_ok"] for r in c),
                         "cost_ok": sum(r["cost_ok"] for r in c),
                         "passed": sum(r["passed"] for r in c),
                         "cost_ok_small": sum(r["cost_ok"] for r in small),
                         "passed_small": sum(r["passed"] for r in small)})
    return rows


# ---- formatting -------------------------------------------------------------------------

def _db(v):
    return "–" if v is None else "identical" if v == _INF else f"{v:.1f}"


def _diff(p, q):
    return "–" if p is None or q is None else f"{p - q:+.1f}" if p != _INF else "+inf"


def _need(e):
    if e["needed"] is None:
        return "never"
    return ("≤ " if e["status"] == "at_first" else "") + f"{e['needed']:.1f}"


def _ms(v):
    return "–" if v is None else f"{v:.0f}" if v >= 100 else f"{v:.1f}"


def _ratio(entry, riemann, large):
    """Cost of ``entry`` over Riemann's; '< x' against Riemann's largest count when it never gets there."""
    a = entry["ms_large" if large else "ms"]
    if a is None:
        return "–"
    if riemann["status"] == "never":
        top = riemann["top_ms_large" if large else "top_ms"]
        return "–" if top is None else f"< {a / top:.2f}"
    q = riemann["ms_large" if large else "ms"]
    return "–" if q is None else f"{a / q:.2f}"


def _ok(flag):
    return "ok" if flag else "**no**"



def _clock(res):
    """What the frame times measure (``--clock``)."""
    if res.get("timing_clock", "wall") == "gpu":
        return "GPU ms per frame (the GL timer query around the draws, `--clock gpu`)"
    return "wall ms per frame (render + read-back + `finish`)"


def _packing(res):
    """The frame times' slabs per fragment, when the retime packed them (``--slabs-per-fragment``)."""
    n = res.get("timing_slabs_per_fragment", 1)
    return "" if n == 1 else (f", every method with `slabs_per_fragment={n}` ({n} slabs integrated per "
                              "fragment: the same images to 1e-4, less per-fragment work for each method)")

def _header(cols):
    return ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]


def _equal_slice_section(res, slicing):
    plain, split, riemann = methods_of(slicing)
    lines = ["", f"### {slicing.upper()}: equal slices, PSNR (dB)", ""]
    lines += _header(["dataset", "TF", "view", "slabs/voxel", "before", "after", "Riemann",
                      "before − R", "after − R"])
    for r in equal_slice_rows(res, slicing):
        p, s, q = r[plain], r[split], r[riemann]
        lines.append(f"| {r['dataset']} | {r['tf']} | {r['view']} | {r['rate']:g} | {_db(p)} | "
                     f"{_db(s)} | {_db(q)} | {_diff(p, q)} | {_diff(s, q)} |")
    return lines


def _equal_time_section(res, slicing):
    plain, split, riemann = methods_of(slicing)
    size = large_size(res)
    big = f"{size}²" if size else "large"
    lines = ["", f"### {slicing.upper()}: equal time, slices needed for {res['config']['psnr_target']:g} dB "
             "and the frame time there (ms)", ""]
    lines += _header(["dataset", "TF", "view", "slices before", "after", "Riemann",
                      "ms (80–96²) before", "after", "Riemann", f"ms {big} before", "after", "Riemann",
                      f"before / R ({big})", f"after / R ({big})"])
    for r in equal_time_rows(res, slicing):
        p, s, q = r[plain], r[split], r[riemann]
        lines.append(f"| {r['dataset']} | {r['tf']} | {r['view']} | {_need(p)} | {_need(s)} | "
                     f"{_need(q)} | {_ms(p['ms'])} | {_ms(s['ms'])} | {_ms(q['ms'])} | "
                     f"{_ms(p['ms_large'])} | {_ms(s['ms_large'])} | {_ms(q['ms_large'])} | "
                     f"{_ratio(p, q, True)} | {_ratio(s, q, True)} |")
    return lines


def _equal_cost_section(res, slicing, counts, size):
    plain, split, riemann = methods_of(slicing)
    label = f"{size}²" if size else "benchmark size"
    lines = ["", f"### {slicing.upper()}: frame cost at equal slices, {label} (ms)", ""]
    lines += _header(["dataset", "TF", "view", "slices", "before", "after", "Riemann",
                      "after / before", "Riemann / before"])
    for dataset, _, view, tf_label in _scenes(res):
        for c in counts:
            p, s, q = (frame_ms(res, dataset, view, m, c, tf_label, size) for m in (plain, split, riemann))
            if None in (p, s, q):
                continue
            lines.append(f"| {dataset} | {tf_label} | {view} | {c} | {_ms(p)} | {_ms(s)} | {_ms(q)} | "
                         f"{s / p:.2f} | {q / p:.2f} |")
    return lines


def _check_section(res, slicing, variant):
    size = large_size(res)
    big = f"{size}²" if size else "benchmark size"
    rows = check_rows(res, slicing, variant)
    name = {"plain": "before (no split)", "split": "after (node split)",
            "best": "best pre-integration per scenario"}[variant]
    n_ok = sum(r["passed"] for r in rows)
    lines = ["", f"### {slicing.upper()} pass/fail, {name}: {n_ok} of {len(rows)} scenarios pass", ""]
    cols = ["dataset", "TF", "view"] + (["chosen"] if variant == "best" else []) + [
        "P / R at 1", "P / R at 2", "PSNR", "P ms (80–96²)", "R ms (80–96²)", f"P ms {big}", f"R ms {big}",
        f"cost ({big})", "passed"]
    lines += _header(cols)
    for r in rows:
        (_, p1, r1), (_, p2, r2) = r["psnr"]
        chosen = ([("split" if r["chosen"] == methods_of(slicing)[1] else "plain")
                   if r["chosen"] else "neither"] if variant == "best" else [])
        never = " (never)" if r["riemann_status"] == "never" else ""
        cells = [r["dataset"], r["tf"], r["view"]] + chosen + [
            f"{_db(p1)} / {_db(r1)}", f"{_db(p2)} / {_db(r2)}", _ok(r["psnr_ok"]),
            _ms(r["cost"][0]), _ms(r["cost"][1]) + never, _ms(r["cost_large"][0]),
            _ms(r["cost_large"][1]) + never, _ok(r["cost_ok"]), "yes" if r["passed"] else "**no**"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _summary_section(res):
    size = large_size(res) or "large"
    lines = ["", "## Summary: scenarios passing issue 12's rule", ""]
    lines += _header(["slicing", "pre-integration", "scenarios", "PSNR rule", f"cost rule ({size}²)",
                      f"both ({size}²)", "cost rule (80–96²)", "both (80–96²)"])
    names = {"plain": "before (plain)", "split": "after (split)", "best": "best per scenario"}
    for r in summary_rows(res):
        lines.append(f"| {r['slicing'].upper()} | {names[r['variant']]} | {r['scenarios']} | "
                     f"{r['psnr_ok']} | {r['cost_ok']} | **{r['passed']}** | {r['cost_ok_small']} | "
                     f"{r['passed_small']} |")
    return lines


def plot_time_to_target(res, path):
    """Bars: frame time at the slices needed for the target, per scenario, plain/split/Riemann.

    One panel per slicing, log scale, the large image's times where measured.  A Riemann
    that never reaches the target is drawn hatched at its largest count's time (a lower
    bound); a pre-integration that never reaches it has no bar ("never" under the axis).
    Returns ``path``, or None without matplotlib.
    """
    try:
        import matplotlib  # deferred: matplotlib is an optional extra (bench)
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # deferred: matplotlib is an optional extra (bench)
    except ImportError:
        return None

    size = large_size(res)
    key = "ms_large" if size else "ms"
    colours = ("tab:purple", "tab:blue", "tab:red")
    fig, axes = plt.subplots(len(SLICINGS), 1, figsize=(12, 4.2 * len(SLICINGS)), squeeze=False)
    for ax, slicing in zip(axes[:, 0], SLICINGS):
        rows = equal_time_rows(res, slicing)
        x = np.arange(len(rows))
        for i, (m, c, name) in enumerate(zip(methods_of(slicing), colours,
                                             ("before (plain)", "after (split)", "Riemann"))):
            for j, r in enumerate(rows):
                e = r[m]
                v, hatch = e[key], None
                if e["status"] == "never" and m.startswith("riemann"):
                    v, hatch = e["top_" + key], "//"
                if v is None:
                    ax.text(x[j] + (i - 1) * 0.27, 0.02, "never", rotation=90, fontsize=6,
                            ha="center", va="bottom", color=c, transform=ax.get_xaxis_transform())
                    continue
                ax.bar(x[j] + (i - 1) * 0.27, v, 0.27, color=c, hatch=hatch,
                       edgecolor="white" if hatch else c, label=name if j == 0 else None)
        ax.set_yscale("log")
        ax.set_xlim(-0.6, len(rows) - 0.4)
        values = [r[m][k] for r in rows for m in methods_of(slicing) for k in (key, "top_" + key)
                  if r[m].get(k)]
        if values:
            ax.set_ylim(0.5 * min(values), 2.0 * max(values))
        ax.set_xticks(x, [f"{r['dataset'].replace('_', ' ')}\n{r['tf']} / {r['view']}" for r in rows],
                      fontsize=6, rotation=30, ha="right")
        ax.set_ylabel(f"ms per frame at {size}²" if size else "ms per frame (benchmark size)",
                      fontsize=8)
        ax.set_title(f"{slicing.upper()}: frame time at the slices needed for "
                     f"{res['config']['psnr_target']:g} dB (hatched: Riemann never, its "
                     f"{max(res['config']['slice_counts'])}-slice frame: a lower bound)", fontsize=9)
        handles, labels = ax.get_legend_handles_labels()
        seen = dict(zip(labels, handles))
        ax.legend(seen.values(), seen.keys(), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _intro(res):
    cfg = res["config"]
    run = res.get("run", {})
    size = large_size(res)
    rounds = res.get("retimed_rounds")
    rounds_l = (res.get("retimed_at_rounds") or {}).get(size)
    runs = res.get("runs") or [run]
    commands = "; ".join(f"`{r.get('command', '?')}` ({r.get('date', '?')}, {r.get('runtime_s', 0):.0f} s)"
                         for r in runs)
    return ["# Issue 12 fidelity run: pre-integration before (no split) and after (node split) vs Riemann",
            "", f"Command{'s' if len(runs) > 1 else ''}: {commands}, merged into one results.json "
            f"(GL: {res.get('gl', {}).get('renderer', '?')}). "
            f"Slice counts {', '.join(map(str, cfg['slice_counts']))}; table {cfg['table_size']}; "
            f"images {cfg['sizes']}. Datasets: {', '.join(d['name'] for d in res.get('datasets', []))}. "
            f"before = `preint-*-plain` (`split=\"none\"`), after = `preint-*` (`split=\"nodes\"`).", "",
            f"Frame times: {_clock(res)}, medians of interleaved "
            f"rounds (`benchmarks.fidelity.retime`, {res.get('retimed_date', '?')}): {rounds} rounds at "
            f"the benchmark size, {rounds_l} rounds at {size}² (the same view fitted at {size}², the same "
            f"slice counts){_packing(res)}. **The cost rule is decided at "
            f"{size}²**: at 80–96² a frame is a few ms of fixed per-frame work (planning, uniforms, "
            "read-back), which hides the per-fragment cost that the rule is about. "
            "'≤ N': met at the smallest count (an upper bound); 'never': not within "
            f"{max(cfg['slice_counts'])} slices; '< x': against Riemann's largest count.",
            "", "Rule (issue 12): PSNR ≥ Riemann + 3 dB at 1 and 2 slabs per voxel, and cost of "
            f"{cfg['psnr_target']:g} dB ≤ Riemann's (Riemann 'never': the cost rule passes; "
            "pre-integration 'never': it fails).", "",
            "Left out of the suite's full run, to fit about 45 minutes on two shared cores: the views "
            "axis and oblique-30-15 for the datasets other than the CT (the CT has only those two in "
            "the suite); Marschner–Lobb at 96² instead of 160²; slice count 1024; "
            "`preint-3d-approx`; the rate sweep below 1 slab per voxel, the wood-grain and image-grid "
            "cases; the suite's per-method frame-time repeats (one, unused: the times are those of "
            "the interleaved rounds)."]


def write_report(res, out):
    """Write OUT/REPORT.md and OUT/time_to_target.png; return the report's text."""
    size = large_size(res)
    lines = _intro(res) + _summary_section(res)
    lines += ["", "## Equal slices"]
    for slicing in SLICINGS:
        lines += _equal_slice_section(res, slicing)
    lines += ["", "## Equal time", "", "![time to target](time_to_target.png)"]
    for slicing in SLICINGS:
        lines += _equal_time_section(res, slicing)
    lines += ["", "## Frame cost at equal slices"]
    for slicing in SLICINGS:
        lines += _equal_cost_section(res, slicing, EQUAL_SLICES, None)
        if size:
            lines += _equal_cost_section(res, slicing, EQUAL_SLICES_LARGE, size)
    lines += ["", "## Pass/fail per scenario"]
    for slicing in SLICINGS:
        for variant in VARIANTS:
            lines += _check_section(res, slicing, variant)
    text = "\n".join(lines) + "\n"
    Path(out).mkdir(parents=True, exist_ok=True)
    Path(out, "REPORT.md").write_text(text, encoding="utf-8")
    plot_time_to_target(res, Path(out, "time_to_target.png"))
    return text
