"""Residual table error: what the table's interpolation adds, by table size and length count.

``python3 -m benchmarks.bench_table_error [--quick] [--out DIR]`` writes
``DIR/table_error.json`` and ``DIR/table_error.png`` (default ``benchmarks/results``).

Two measurements, each for a smooth TF (``ramp`` x2), the ``spikes`` preset (peaks 3/255
wide, about 3 samples at the default 256) and a narrow peak (:func:`narrow_peak`, 1/255
wide: one sample at 256):

1. **Lookups** (no GL): random segments ``(s_front, s_back, ℓ)`` (front uniform in [0, 1],
   back within ±0.25 of it, ``ℓ`` uniform in (0, ℓmax], ℓmax = 1) looked up the way
   ``slab.glsl`` does (texels ``(C/α, -ln(1-α))`` of :func:`slicer.gl.gpu.depth_texels`,
   linear along front, back and length, optical depth scaled below the first length), against
   :func:`segment_integral`, a float64 Gauss–Legendre integral of the TF's own control points
   (never the sampled TF, so the TF's sampling is part of what is measured).  The index part
   alone (a 2D table at ``ℓ = ℓmax``: sizes 128..2048), the length part alone (front and back
   on samples, size 256: L = 8..128, against the integral of the *sampled* TF, so that only the
   length axis differs), and both at 8 and 32 lengths where the table fits (n² L ≤ 2²⁵).
2. **Renders** (GL): the field linear in world space of ``tests/test_table_error.py``
   (17x15x13, 32² px, four views, 2, 5, 16, 64 slices; pre-integration is exact in principle
   for it), max abs against :func:`slicer.reference.render_reference` with the TF sampled at
   511 points (every control point of the three TFs is k/510, a sample: the reference is of
   the TF itself), table sizes 128..1024 at 32 lengths, length counts 8..128 at 256, and
   512 at 8 lengths (the default's texel count).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from preint.presets import get_preset
from preint.quadrature import gauss_legendre01
from preint.table import bake_arrays
from preint.transfer import TransferFunction
from slicer.gl.gpu import depth_texels
from slicer.model.camera import Camera
from slicer.model.volume import Volume
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render

__all__ = ["transfer_functions", "narrow_peak", "segment_integral", "lookup", "lookup_errors",
           "render_errors", "main"]

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
REF_SAMPLES = 511           # every control point of the three TFs is k / 510: a sample of 511
SIZES = (128, 256, 512, 1024, 2048)
LENGTHS = (8, 16, 32, 64, 128)


def narrow_peak():
    """Extinction 0 except a triangle of height 30 and base 1/255 (one sample at 256) at 100/255."""
    c, h = 100.0 / 255.0, 0.5 / 255.0
    return TransferFunction([0.0, c - h, c, c + h, 1.0],
                            [[0.2, 0.4, 0.9], [0.2, 0.4, 0.9], [1.0, 0.9, 0.3], [0.9, 0.2, 0.1],
                             [0.9, 0.2, 0.1]], [0.0, 0.0, 30.0, 0.0, 0.0], name="narrow peak")


def transfer_functions():
    """``{label: TransferFunction}``: smooth (ramp x2), spikes (preset x1), narrow peak."""
    ramp, spikes = get_preset("ramp"), get_preset("spikes")
    return {"smooth": TransferFunction(ramp.scalars, ramp.colors, ramp.extinction * 2.0, name="ramp x2"),
            "spikes": TransferFunction(spikes.scalars, spikes.colors, spikes.extinction, name="spikes"),
            "narrow": narrow_peak()}


def segment_integral(tf, s_front, s_back, length, *, nodes=24, panels=4):
    """Premultiplied ``(C, α)`` of segments whose scalar runs linearly, float64 reference.

    The segment ``[0, ℓ]`` is cut where its scalar crosses a control point of ``tf``
    (colour and extinction are linear between control points, as the TF is defined), each
    piece integrated by ``panels`` × ``nodes``-point Gauss–Legendre with the optical depth in
    closed form (piecewise quadratic).  Vectorised over segments: arrays of shape (Q,).

    Returns
    -------
    (Q, 4) float64 ndarray
    """
    sf, sb, ell = (np.asarray(v, dtype=np.float64) for v in (s_front, s_back, length))
    pts = np.asarray(tf.scalars, dtype=np.float64)
    lo, hi = np.minimum(sf, sb), np.maximum(sf, sb)
    ds = sb - sf
    inner = np.where((pts[None] > lo[:, None]) & (pts[None] < hi[:, None]), pts[None], np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        u_cut = np.where(np.abs(ds)[:, None] > 0, (inner - sf[:, None]) / ds[:, None], np.nan)
    u = np.sort(np.concatenate([np.zeros((len(sf), 1)), np.nan_to_num(u_cut, nan=1.0),
                                np.ones((len(sf), 1))], axis=1), axis=1)
    x, w = gauss_legendre01(nodes)
    xs = (np.arange(panels)[:, None] + x[None]).ravel() / panels
    ws = np.tile(w, panels) / panels
    s_of = lambda uu: sf[:, None] + ds[:, None] * uu                # noqa: E731
    tau_of = lambda s: np.interp(s, pts, tf.extinction)             # noqa: E731
    acc = np.zeros((len(sf), 4))
    phi0 = np.zeros(len(sf))
    for k in range(u.shape[1] - 1):
        ua, ub = u[:, k], u[:, k + 1]
        width = ub - ua
        uu = ua[:, None] + width[:, None] * xs[None]
        s = s_of(uu)
        ta, tb = tau_of(s_of(ua[:, None]))[:, 0], tau_of(s_of(ub[:, None]))[:, 0]
        v = xs[None]
        phi = phi0[:, None] + ell[:, None] * width[:, None] * (ta[:, None] * v + 0.5 * (tb - ta)[:, None] * v * v)
        dens = ell[:, None] * width[:, None] * tau_of(s) * np.exp(-phi) * ws[None]
        for ch in range(3):
            acc[:, ch] += np.sum(dens * np.interp(s, pts, tf.colors[:, ch]), axis=1)
        phi0 = phi0 + ell * width * 0.5 * (ta + tb)
    acc[:, 3] = -np.expm1(-phi0)
    return acc


def _linear_index(coord, n):
    """Lower node, upper node and weight of GL linear filtering at node coordinate ``coord``."""
    c = np.clip(coord, 0.0, n - 1.0)
    i0 = np.floor(c).astype(np.int64)
    i1 = np.minimum(i0 + 1, n - 1)
    return i0, i1, c - i0


def lookup(texels, lengths, s_front, s_back, length):
    """The shader's lookup (``table_coord``, ``from_depth``) of (L, n, n, 4) ``texels``: (Q, 4)."""
    n_l, n = texels.shape[0], texels.shape[1]
    l0, l1 = lengths[0], lengths[-1]
    scale = np.where(length < l0, length / l0, 1.0)
    lc = np.clip(length, l0, l1)
    zc = (lc - l0) / (l1 - l0) * (n_l - 1) if n_l > 1 else np.zeros_like(lc)
    fy = _linear_index(s_front * (n - 1), n)
    bx = _linear_index(s_back * (n - 1), n)
    lz = _linear_index(zc, n_l)
    t = texels.astype(np.float64)
    out = np.zeros((len(s_front), 4))
    for zi, zw in ((lz[0], 1 - lz[2]), (lz[1], lz[2])):
        for yi, yw in ((fy[0], 1 - fy[2]), (fy[1], fy[2])):
            for xi, xw in ((bx[0], 1 - bx[2]), (bx[1], bx[2])):
                out += (zw * yw * xw)[:, None] * t[zi, yi, xi]
    alpha = -np.expm1(-out[:, 3] * scale)
    return np.concatenate([out[:, :3] * alpha[:, None], alpha[:, None]], axis=1)


def _queries(count, seed=0, lmax=1.0):
    rng = np.random.default_rng(seed)
    sf = rng.uniform(0.0, 1.0, count)
    sb = np.clip(sf + rng.uniform(-0.25, 0.25, count), 0.0, 1.0)
    return sf, sb, rng.uniform(1e-3 * lmax, lmax, count)


def _stats(err):
    a = np.abs(err)
    return {"max_abs": float(a.max()), "rms": float(np.sqrt(np.mean(a * a))),
            "p99": float(np.quantile(a.max(axis=1), 0.99))}


def lookup_errors(tf, *, sizes=SIZES, lengths=LENGTHS, count=20000, lmax=1.0, max_entries=2 ** 25,
                  both_lengths=(8, 32)):
    """Table-lookup error records (see the module docstring, part 1)."""
    sf, sb, ell = _queries(count, lmax=lmax)
    rows = []
    ref_full = segment_integral(tf, sf, sb, np.full(count, lmax))
    for n in sizes:                                     # index part: one length, no length axis
        colors, tau = tf.sample(n)
        tex = depth_texels(bake_arrays(colors, tau, lengths=[lmax]), colors)
        got = lookup(tex, np.array([lmax]), sf, sb, np.full(count, lmax))
        rows.append({"part": "index", "size": n, "lengths": 1, **_stats(got - ref_full)})
    n = 256
    colors, tau = tf.sample(n)
    pos = np.arange(n) / (n - 1)
    rng = np.random.default_rng(1)
    q = max(count // 10, 200)           # the sampled TF has n control points: slower reference
    fi = rng.integers(0, n, q)
    bi = np.clip(fi + rng.integers(-64, 65, q), 0, n - 1)
    # Against the sampled TF itself: only the length axis differs from the reference.
    sampled = TransferFunction(pos, colors, tau)
    ell_q = ell[:q]
    ref_len = segment_integral(sampled, pos[fi], pos[bi], ell_q)
    for n_l in lengths:                                 # length part: front and back on samples
        ls = np.linspace(lmax / n_l, lmax, n_l)
        tex = depth_texels(bake_arrays(colors, tau, lengths=ls), colors)
        got = lookup(tex, ls, pos[fi], pos[bi], ell_q)
        rows.append({"part": "length", "size": n, "lengths": n_l, **_stats(got - ref_len)})
    ref = segment_integral(tf, sf, sb, ell)
    for n in sizes:                                     # both, where the table fits
        for n_l in both_lengths:
            if n * n * n_l > max_entries:
                continue
            colors, tau = tf.sample(n)
            ls = np.linspace(lmax / n_l, lmax, n_l)
            tex = depth_texels(bake_arrays(colors, tau, lengths=ls), colors)
            rows.append({"part": "both", "size": n, "lengths": n_l,
                         **_stats(lookup(tex, ls, sf, sb, ell) - ref)})
    return rows


VIEWS = (("axis", {}), ("oblique-30-20", {"azimuth": 30, "elevation": 20}),
         ("diagonal", {"azimuth": 45, "elevation": 35.26}),
         ("perspective", {"azimuth": 30, "elevation": 20, "projection": "perspective"}))


def linear_volume(n=(17, 15, 13), spacing=(1.0, 1.2, 0.9), g=(0.3, -0.25, 0.31)):
    """The field linear in world space of tests/test_table_error.py (inside (0, 1))."""
    axes = [np.arange(k) * s - 0.5 * (k - 1) * s for k, s in zip(n, spacing)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    f = 0.5 + (g[0] * x + g[1] * y + g[2] * z) / max((k - 1) * s for k, s in zip(n, spacing))
    return Volume(f.transpose(2, 1, 0).astype(np.float32), spacing=spacing, name="linear")


def render_errors(tf, *, settings, slices=(2, 5, 16, 64), size=32, views=VIEWS, renderer=None):
    """Max abs render error of the linear field per (table size, lengths, view, slices)."""
    vol = linear_volume()
    rows = []
    scenes = []
    for view, angles in views:
        cam = Camera.fit(vol.extent, width=size, height=size, **angles)
        scenes.append((view, cam, render_reference(vol, cam, tf, table_size=REF_SAMPLES, tol=1e-6)[0]))
    for n, n_l in settings:             # settings outermost: each table is baked once
        for view, cam, ref in scenes:
            for count in slices:
                img = render(vol, cam, tf, slices=count, table_size=n, length_samples=n_l,
                             renderer=renderer).image
                rows.append({"size": n, "lengths": n_l, "view": view, "slices": count,
                             "max_abs": float(np.abs(img - ref).max()), "ref_alpha_max": float(ref[..., 3].max())})
    return rows


def plot(res, path):
    """Max abs lookup error against table size (index part) and length count (length part)."""
    try:
        import matplotlib  # deferred: matplotlib is an optional extra (bench)
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # deferred: matplotlib is an optional extra (bench)
    except ImportError:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for label, data in res["tfs"].items():
        idx = [r for r in data["lookups"] if r["part"] == "index"]
        ln = [r for r in data["lookups"] if r["part"] == "length"]
        axes[0].loglog([r["size"] for r in idx], [r["max_abs"] for r in idx], "o-", label=label)
        axes[1].loglog([r["lengths"] for r in ln], [r["max_abs"] for r in ln], "o-", label=label)
        per = {}
        for r in data.get("renders", []):
            if r["lengths"] == 32:
                per[r["size"]] = max(per.get(r["size"], 0.0), r["max_abs"])
        if per:
            axes[2].loglog(sorted(per), [per[k] for k in sorted(per)], "o-", label=label)
    for ax, title, xl in ((axes[0], "lookups: front/back index (ℓ = ℓmax)", "table size"),
                          (axes[1], "lookups: length axis (size 256)", "length count"),
                          (axes[2], "linear field renders (32 lengths, worst view/slices)", "table size")):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xl)
        ax.set_ylabel("max abs error")
        ax.axhline(1e-3, color="grey", lw=0.8, ls="--")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        # Plain labels at the measured sizes (log axes' minor labels overlap at 2..4 x 10^2).
        ticks = sorted({int(x) for line in ax.get_lines() if not line.get_label().startswith("_")
                        for x in line.get_xdata()})
        if ticks:
            ax.set_xticks(ticks, [str(t) for t in ticks])
            ax.minorticks_off()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_table_error", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer queries, sizes and settings")
    p.add_argument("--out", default=str(DEFAULT_OUT))
    p.add_argument("--no-render", action="store_true", help="lookups only (no GL)")
    args = p.parse_args(argv)
    t0 = time.time()
    sizes, lengths = ((128, 256, 512), (8, 32)) if args.quick else (SIZES, LENGTHS)
    settings = [(n, 32) for n in sizes if n <= 1024] + [(256, k) for k in lengths if k != 32] + [(512, 8)]
    res = {"command": "python3 -m benchmarks.bench_table_error" + (" --quick" if args.quick else ""),
           "queries": 2000 if args.quick else 20000, "tfs": {}}
    renderer = None
    if not args.no_render:
        renderer = Renderer()
    try:
        for label, tf in transfer_functions().items():
            data = {"tf": tf.name, "lookups": lookup_errors(tf, sizes=sizes, lengths=lengths,
                                                            count=res["queries"])}
            if renderer is not None:
                data["renders"] = render_errors(tf, settings=settings, renderer=renderer,
                                                views=VIEWS[:2] if args.quick else VIEWS)
            res["tfs"][label] = data
            print(label, json.dumps([(r["part"], r["size"], r["lengths"], round(r["max_abs"], 7))
                                     for r in data["lookups"]]), flush=True)
    finally:
        if renderer is not None:
            renderer.release()
    res["runtime_s"] = time.time() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table_error.json").write_text(json.dumps(res, indent=1) + "\n")
    plot(res, out / "table_error.png")
    return res


if __name__ == "__main__":
    main()
