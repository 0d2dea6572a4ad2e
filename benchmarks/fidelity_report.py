"""Markdown tables of :mod:`benchmarks.fidelity`'s results (equal slices, equal time, pass/fail)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["equal_slice_rows", "equal_time_rows", "check_rows", "write_report"]

PLAIN, SPLIT, RIEMANN = "preint-3d-plain", "preint-3d", "riemann-3d"
MARGIN_DB = 3.0
RETIME_EQUAL = (16, 64, 256)        # the equal-slice counts of benchmarks.fidelity.retime


def _scenes(res):
    return [(h["dataset"], h["tf"], h["view"], h.get("tf_label")) for h in res["headline"]]


def _psnr(res):
    return {(r["dataset"], r["tf"], r["view"], r["method"], r["rate"]): r["psnr"] for r in res["rates"]}


def _ms(res, dataset, view, method, count, tf_label=None):
    """Frame time at ``count`` slices: the interleaved one when measured, else the suite's."""
    key = f"{dataset}|{view}|{method}|{int(count)}"
    retimed = res.get("retimed", {})
    if tf_label is not None and f"{key}|{tf_label}" in retimed:
        return retimed[f"{key}|{tf_label}"]
    frame = res["frames"].get(key)
    return None if frame is None else frame["wall_ms"]


def equal_slice_rows(res):
    """PSNR (dB; None = identical) per scenario, rate and method."""
    psnr = _psnr(res)
    rows = []
    for dataset, tf, view, label in _scenes(res):
        for rate in res["config"]["check_rates"]:
            row = {"dataset": dataset, "tf": label or tf, "view": view, "rate": rate}
            for m in (PLAIN, SPLIT, RIEMANN):
                row[m] = psnr.get((dataset, tf, view, m, rate))
            rows.append(row)
    return rows


def equal_time_rows(res):
    """Per scenario and method: slices needed for the target, status and the frame time there."""
    import math
    rows = []
    for h in res["headline"]:
        row = {"dataset": h["dataset"], "tf": h.get("tf_label") or h["tf"], "view": h["view"]}
        for m in (PLAIN, SPLIT, RIEMANN):
            e = h["methods"].get(m)
            if e is None or e["needed"] is None:
                row[m] = {"needed": None, "status": "never", "ms": None}
                continue
            count = int(math.ceil(e["needed"] - 1e-9))
            row[m] = {"needed": e["needed"], "status": e["status"],
                      "ms": _ms(res, h["dataset"], h["view"], m, count, h.get("tf_label"))}
        rows.append(row)
    return rows


def check_rows(res, preint):
    """Issue 12's pass/fail of ``preint`` (PLAIN or SPLIT) against Riemann, per scenario."""
    psnr = _psnr(res)
    times = {(r["dataset"], r["view"], r["tf"]): r for r in equal_time_rows(res)}
    out = []
    for dataset, tf, view, label in _scenes(res):
        t = times[(dataset, view, label or tf)]
        pairs = []
        for rate in (1.0, 2.0):
            p, r = psnr.get((dataset, tf, view, preint, rate)), psnr.get((dataset, tf, view, RIEMANN, rate))
            p = float("inf") if p is None else p
            pairs.append((rate, p, r))
        ok_psnr = all(r is not None and p >= r + MARGIN_DB for _, p, r in pairs)
        cost_p, cost_r = t[preint]["ms"], t[RIEMANN]["ms"]
        ok_cost = cost_p is not None and (cost_r is None or cost_p <= cost_r)
        out.append({"dataset": dataset, "tf": label or tf, "view": view, "psnr": pairs,
                    "cost": (cost_p, cost_r), "psnr_ok": ok_psnr, "cost_ok": ok_cost,
                    "passed": ok_psnr and ok_cost})
    return out


def _db(v):
    return "identical" if v is None or v == float("inf") else f"{v:.1f}"


def _need(e):
    if e["needed"] is None:
        return "never"
    return ("≤ " if e["status"] == "at_first" else "") + f"{e['needed']:.1f}"


def _fmt_ms(v):
    return "–" if v is None else f"{v:.1f}"


def write_report(res, out):
    """Write OUT/REPORT.md and return its text."""
    cfg = res["config"]
    top = max(cfg["slice_counts"])
    lines = ["# Issue 12 fidelity run: pre-integration before (no split) and after (node split) vs Riemann",
             "", f"Command: `{res['run']['command']}` ({res['run']['date']}, {res['run']['runtime_s']:.0f} s; "
             f"GL: {res.get('gl', {}).get('renderer', '?')}). Slice counts {', '.join(map(str, cfg['slice_counts']))}; "
             f"table {cfg['table_size']}, 3D slicing, images {cfg['sizes']}. before = `{PLAIN}` "
             f"(`split=\"none\"`), after = `{SPLIT}` (`split=\"nodes\"`).", "",
             "## Equal slices: PSNR (dB) at 1, 2, 4 slabs per voxel", "",
             "| dataset | TF | view | slabs/voxel | before | after | Riemann | before − R | after − R |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in equal_slice_rows(res):
        p, s, q = r[PLAIN], r[SPLIT], r[RIEMANN]
        inf = float("inf")
        dp = "–" if q is None else f"{(inf if p is None else p) - q:+.1f}"
        ds = "–" if q is None else f"{(inf if s is None else s) - q:+.1f}"
        lines.append(f"| {r['dataset']} | {r['tf']} | {r['view']} | {r['rate']:g} | {_db(p)} | {_db(s)} | "
                     f"{_db(q)} | {dp} | {ds} |")
    rounds = res.get("retimed_rounds")
    lines += ["", f"## Equal time: slices needed for {cfg['psnr_target']:g} dB and the frame time there", "",
              "Frame times: wall ms per frame (render + read-back + finish), "
              + (f"median of {rounds} interleaved rounds (`retime`)" if rounds else "the suite's medians")
              + f"; '≤ N': met at the smallest count; 'never': not within {top} slices.", "",
              "| dataset | TF | view | before slices | after slices | Riemann slices | before ms | after ms | "
              "Riemann ms | before / R cost | after / R cost |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in equal_time_rows(res):
        p, s, q = r[PLAIN], r[SPLIT], r[RIEMANN]

        def ratio(a):
            if a["ms"] is None:
                return "–"
            if q["ms"] is None:
                top_ms = _ms(res, r["dataset"], r["view"], RIEMANN, top, r["tf"])
                return "–" if top_ms is None else f"< {a['ms'] / top_ms:.2f}"
            return f"{a['ms'] / q['ms']:.2f}"
        lines.append(f"| {r['dataset']} | {r['tf']} | {r['view']} | {_need(p)} | {_need(s)} | {_need(q)} | "
                     f"{_fmt_ms(p['ms'])} | {_fmt_ms(s['ms'])} | {_fmt_ms(q['ms'])} | {ratio(p)} | {ratio(s)} |")
    eq = res.get("retimed", {})
    counts = sorted({int(k.split("|")[3]) for k in eq if k.split("|")[2] == SPLIT
                     and int(k.split("|")[3]) in RETIME_EQUAL})
    if eq:
        lines += ["", "## Frame cost at equal slices (ms; after / before, Riemann / before)", "",
                  "| dataset | TF | view | slices | before | after | Riemann | after / before | Riemann / before |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for dataset, _, view, label in _scenes(res):
            for c in counts:
                p, s, q = (_ms(res, dataset, view, m, c, label) for m in (PLAIN, SPLIT, RIEMANN))
                if None in (p, s, q):
                    continue
                lines.append(f"| {dataset} | {label} | {view} | {c} | {p:.1f} | {s:.1f} | {q:.1f} | "
                             f"{s / p:.2f} | {q / p:.2f} |")
    for name, preint in (("before (no split)", PLAIN), ("after (node split)", SPLIT)):
        rows = check_rows(res, preint)
        n_ok = sum(r["passed"] for r in rows)
        lines += ["", f"## Pass/fail, {name}: {n_ok} of {len(rows)} scenarios pass", "",
                  f"PSNR ≥ Riemann + {MARGIN_DB:g} dB at 1 and 2 slabs per voxel, and cost of "
                  f"{cfg['psnr_target']:g} dB ≤ Riemann's ('never' for Riemann: passes).", "",
                  "| dataset | TF | view | P / R at 1 | P / R at 2 | PSNR | P ms | R ms | cost | passed |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            (_, p1, r1), (_, p2, r2) = r["psnr"]
            lines.append(f"| {r['dataset']} | {r['tf']} | {r['view']} | {_db(p1)} / {_db(r1)} | "
                         f"{_db(p2)} / {_db(r2)} | {'ok' if r['psnr_ok'] else '**no**'} | "
                         f"{_fmt_ms(r['cost'][0])} | {_fmt_ms(r['cost'][1])} | "
                         f"{'ok' if r['cost_ok'] else '**no**'} | {'yes' if r['passed'] else '**no**'} |")
    text = "\n".join(lines) + "\n"
    Path(out, "REPORT.md").write_text(text, encoding="utf-8")
    return text
