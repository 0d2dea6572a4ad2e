"""Figures of a benchmark run: matplotlib plots (optional extra) and the image grid (Pillow).

:func:`make_plots` returns ``{figure name: file name}`` of what it wrote, or
raises nothing and returns an empty dict with a note when matplotlib is not
installed.  :func:`image_grid` needs only Pillow (a project dependency).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from preint.atomic import atomic_path
from slicer.io.image import to_display

__all__ = ["make_plots", "image_grid", "heat_colors", "pyplot", "save_figure"]

_STYLE = {"preint-3d": ("tab:blue", "-", "o"), "preint-2d": ("tab:cyan", "-", "s"),
          "riemann-3d": ("tab:red", "--", "o"), "riemann-2d": ("tab:orange", "--", "s"),
          "preint-3d-approx": ("tab:green", ":", "^"),
          "preint-3d-plain": ("tab:purple", "--", "o"), "preint-2d-plain": ("tab:pink", "--", "s")}


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend; ImportError without matplotlib."""
    import matplotlib  # deferred: matplotlib is an optional extra (bench)
    matplotlib.use("Agg")  # files only: no display on CI or this machine
    import matplotlib.pyplot as plt  # deferred: matplotlib is an optional extra (bench)
    return plt


def save_figure(fig, path):
    """Write ``fig`` to ``path`` as a PNG at 80 dpi, atomically (no half-written file)."""
    with atomic_path(path, force=True) as tmp:
        fig.savefig(tmp, dpi=80, format="png")


def _series(records, **match):
    out = {}
    for r in records:
        if all(r.get(k) == v for k, v in match.items()):
            out.setdefault(r["method"], []).append(r)
    return out


def _error_vs_slices(plt, res, dataset, path):
    recs = [r for r in res["quality"] if r["dataset"] == dataset]
    tfs = list(dict.fromkeys(r["tf"] for r in recs))
    views = list(dict.fromkeys(r["view"] for r in recs))
    fig, axes = plt.subplots(len(tfs), len(views), figsize=(3.2 * len(views), 2.8 * len(tfs)),
                             squeeze=False, sharex=True)
    target = res["config"]["psnr_target"]
    for i, tf in enumerate(tfs):
        for j, view in enumerate(views):
            ax = axes[i][j]
            for method, rows in _series(recs, tf=tf, view=view).items():
                rows = sorted(rows, key=lambda r: r["slices"])
                c, ls, mk = _STYLE.get(method, ("k", "-", "."))
                ax.loglog([r["slices"] for r in rows], [r["rmse"] for r in rows], color=c,
                          linestyle=ls, marker=mk, markersize=3, label=method)
            # PSNR target as an RMSE line (peak 1).
            ax.axhline(10 ** (-target / 20), color="grey", linewidth=0.8)
            ax.set_title(f"{tf} / {view}", fontsize=8)
            counts = sorted({r["slices_requested"] for r in recs})
            ax.set_xticks(counts, [str(c) for c in counts], minor=False)
            ax.set_xticks([], minor=True)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel("RMSE (RGBA)", fontsize=8)
            if i == len(tfs) - 1:
                ax.set_xlabel("slices", fontsize=8)
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"{dataset}: error vs slices (grey: PSNR {target:g} dB)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _error_vs_time(plt, res, path):
    view = res["config"]["rate_view"]
    recs = [r for r in res["quality"] if r["view"] == view and r.get("frame_ms")]
    keys = list(dict.fromkeys((r["dataset"], r["tf"]) for r in recs))
    cols = min(len(keys), 2) or 1
    rows_n = max(1, math.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.0 * cols, 3.0 * rows_n), squeeze=False)
    for k, (dataset, tf) in enumerate(keys):
        ax = axes[k // cols][k % cols]
        for method, rows in _series(recs, dataset=dataset, tf=tf).items():
            rows = sorted(rows, key=lambda r: r["frame_ms"])
            c, ls, mk = _STYLE.get(method, ("k", "-", "."))
            ax.loglog([r["frame_ms"] for r in rows], [r["rmse"] for r in rows], color=c,
                      linestyle=ls, marker=mk, markersize=3, label=method)
        ax.set_title(f"{dataset} / {tf} / {view}", fontsize=8)
        ax.set_xlabel("frame time (ms, median wall)", fontsize=8)
        ax.set_ylabel("RMSE", fontsize=8)
        ax.tick_params(labelsize=7)
    for k in range(len(keys), rows_n * cols):
        axes[k // cols][k % cols].set_visible(False)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _rate_invariance(plt, res, path):
    rows = res["rate_invariance"]
    kind = {(r["dataset"], r["tf"]): r.get("tf_label") or r["tf"] for r in res["rates"]}
    kinds = list(dict.fromkeys(kind.get((r["dataset"], r["tf"])) for r in rows))
    fig, axes = plt.subplots(len(kinds), 2, figsize=(9, 2.8 * len(kinds)), squeeze=False)
    for i, k in enumerate(kinds):
        ax_bias, ax_psnr = axes[i]
        for row in rows:
            if kind.get((row["dataset"], row["tf"])) != k:
                continue
            c, ls, mk = _STYLE.get(row["method"], ("k", "-", "."))
            ax_bias.plot(row["rates"], row["alpha_bias"], color=c, linestyle=ls, marker=mk,
                         markersize=3, label=row["method"])
            ax_psnr.plot(row["rates"], row["psnr"], color=c, linestyle=ls, marker=mk, markersize=3)
        ax_bias.axhline(0.0, color="grey", linewidth=0.8)
        ax_bias.set_ylabel("mean α − reference mean α", fontsize=8)
        ax_psnr.set_ylabel("PSNR (dB)", fontsize=8)
        ax_bias.set_title(f"{k} TF: opacity drift", fontsize=8)
        ax_psnr.set_title(f"{k} TF: PSNR", fontsize=8)
        for ax in (ax_bias, ax_psnr):
            ax.tick_params(labelsize=7)
            if i == len(kinds) - 1:
                ax.set_xlabel("slices per voxel", fontsize=8)
        handles, labels = ax_bias.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))
        ax_bias.legend(uniq.values(), uniq.keys(), fontsize=6)
    fig.suptitle(f"sampling-rate invariance (one line per dataset and method, view "
                 f"{res['config']['rate_view']})", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _scaling_panel(ax, sizes, seconds, exponent, label, symbol, xlabel):
    """Log-log bake time against one size parameter with its fitted power law."""
    x, t = np.array(sizes, float), np.array(seconds, float)
    ax.loglog(x, t, "o-", label=label)
    ax.loglog(x, t[0] * (x / x[0]) ** exponent, "k:", label=f"fit {symbol}^{exponent:.2f}")
    ax.set_xticks(x, [f"{v:g}" for v in x], minor=False)
    ax.set_xticks([], minor=True)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel("bake time (s)", fontsize=8)
    ax.legend(fontsize=7)


def _table_scaling(plt, speed, path):
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.0))
    sc = (speed.get("tables") or {}).get("scaling")
    if sc:
        _scaling_panel(axes[0], sc["sizes"], sc["seconds"], sc["fitted_exponent"],
                       f"exact, L={sc.get('lengths')}", "n", "table size n")
    ls = speed.get("table_lengths")
    if ls:
        _scaling_panel(axes[1], ls["lengths"], ls["seconds"], ls["fitted_exponent"],
                       f"exact, n={ls['size']}", "L", "lengths L")
    for ax in axes:
        ax.tick_params(labelsize=7)
    fig.suptitle("pre-integration table build time", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def make_plots(res, out_dir):
    """Write the run's figures into ``out_dir``.

    Returns
    -------
    figures : dict
        ``{name: file name}`` of the PNGs written.
    note : str or None
        Why plots were skipped (matplotlib missing), else None.
    """
    try:
        plt = pyplot()
    except ImportError:
        return {}, "matplotlib is not installed (pip install 'preint-slicer[bench]'): plots skipped"
    out_dir = Path(out_dir)
    figures = {}
    for d in dict.fromkeys(r["dataset"] for r in res["quality"]):
        name = f"error_vs_slices_{d}.png"
        _error_vs_slices(plt, res, d, out_dir / name)
        figures[f"error vs slices: {d}"] = name
    if any(r.get("frame_ms") for r in res["quality"]):
        _error_vs_time(plt, res, out_dir / "error_vs_time.png")
        figures["error vs frame time"] = "error_vs_time.png"
    if res.get("rate_invariance"):
        _rate_invariance(plt, res, out_dir / "rate_invariance.png")
        figures["sampling-rate invariance"] = "rate_invariance.png"
    speed = res.get("speed") or {}
    if (speed.get("tables") or {}).get("scaling") or speed.get("table_lengths"):
        _table_scaling(plt, speed, out_dir / "table_scaling.png")
        figures["table build time vs n and L"] = "table_scaling.png"
    return figures, None


def heat_colors(values, vmax):
    """Map ``values / vmax`` (clipped to [0, 1]) to sRGB8 black → red → yellow → white."""
    t = np.clip(np.asarray(values, dtype=np.float64) / vmax, 0.0, 1.0)
    rgb = np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)], -1)
    return np.rint(255 * rgb).astype(np.uint8)


def image_grid(grid, path, *, background=(1.0, 1.0, 1.0), vmax=None, scale=None):
    """Save the reference, each method's render and their error heat maps as one PNG.

    Parameters
    ----------
    grid : dict
        ``reference`` (H, W, 4) and ``renders`` ``{method: (H, W, 4)}``
        premultiplied linear RGBA, plus ``slices`` for the captions (optional).
    path : str or Path
    background : 3 floats
        Linear RGB the renders are shown over.
    vmax : float, optional
        Error shown as white (max abs over RGBA); default the median over
        methods of each method's largest error (one outlier, e.g. the approx
        tables' colour overshoot, does not wash out the others; larger errors clip).
    scale : int, optional
        Pixel replication of each panel; default 2 below 100 pixels, else 1.

    Returns
    -------
    float
        The ``vmax`` used.
    """
    ref = np.asarray(grid["reference"], dtype=np.float64)
    errs = {m: np.abs(np.asarray(img, np.float64) - ref).max(axis=-1)
            for m, img in grid["renders"].items()}
    if vmax is None:
        vmax = float(np.median([e.max() for e in errs.values()])) or 1.0
    h, w = ref.shape[:2]
    if scale is None:
        scale = 2 if max(h, w) < 100 else 1
    label_h, gap = 14, 2
    cols = 1 + len(errs)
    W = cols * (w * scale + gap)
    H = 2 * (h * scale + label_h) + gap
    canvas = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)

    def panel(pixels, col, row, text):
        im = Image.fromarray(pixels, "RGB").resize((w * scale, h * scale), Image.NEAREST)
        x, y = col * (w * scale + gap), row * (h * scale + label_h + gap)
        canvas.paste(im, (x, y + label_h))
        draw.text((x + 2, y + 1), text, fill=(0, 0, 0))

    panel(to_display(ref.astype(np.float32), background=background)[..., :3], 0, 0, "reference")
    bar = heat_colors(np.linspace(vmax, 0, h)[:, None].repeat(w // 6, 1), vmax)
    legend = np.full((h, w, 3), 255, np.uint8)
    legend[:, :w // 6] = bar
    panel(legend, 0, 1, f"|error| 0..{vmax:.3g}")
    for k, (m, img) in enumerate(grid["renders"].items(), start=1):
        panel(to_display(np.asarray(img, np.float32), background=background)[..., :3], k, 0,
              f"{m} ({grid['slices']})" if "slices" in grid else m)
        panel(heat_colors(errs[m], vmax), k, 1, f"max {errs[m].max():.3g}")
    with atomic_path(path, force=True) as tmp:
        canvas.save(tmp, format="PNG", optimize=True)
    return vmax
