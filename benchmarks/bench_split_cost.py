"""Where the node split's frame cost goes: the split with parts of its piece loop replaced.

``python3 -m benchmarks.bench_split_cost [--out DIR]`` writes ``DIR/split_cost.json``.

Scenes (:data:`SCENES`, the suite's): ``mri_t1_small`` oblique-30 96² smooth TF, and the CT
phantom oblique-30-15 80² ``ct-bone``; 3D slicing, at 8 slices (about where the split reaches
40 dB) and at 64.  Needs the MRI file (``../shared/data``).
Variants (``Renderer(fragment_main=...)`` replaces ``main()`` of ``slab.glsl``; the images
of the instrumented variants are wrong on purpose, only their time counts):

* ``split``: ``split="nodes"`` as shipped (pieces in zero extinction skip the table);
* ``split-no-skip``: the same without that skip (every piece fetches the table);
* ``split-no-table``: the same pieces, the table fetch replaced by ``1 - exp(-len (tf + tb))``;
* ``split-no-value``: the same pieces, each piece's scalar fetch replaced by arithmetic;
* ``split-count``: only the piece loop's cut walk (no fetch at all), counting pieces;
* ``plain``: ``split="none"``; ``riemann``.

Timings are medians of interleaved rounds (every variant once per round), wall ms per frame
including the read-back.  The mean pieces per plane fragment come from ``split-count``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

DEFAULT_OUT = Path(__file__).resolve().parent / "results"

# Pieces loop copies with one part swapped out (the cut walk is the shader's own).
_LOOP = """
vec4 pieces_variant(vec3 p, vec3 r, float len, float t_front) {
    Cuts cuts = cuts_start(p, r);
    vec4 acc = vec4(0.0);
    float t = 0.0;
    float tf = t_front;
    for (int i = 0; i < MAX_PIECES; ++i) {
        float t1 = i == MAX_PIECES - 1 ? len : min(len, t + u_len1);
        float m = cut_peek(cuts);
        if (m < t1 - 1e-6 * len) {
            t1 = m;
            cut_advance(cuts, m);
        }
        @VALUE@
        @PIECE@
        t = t1;
        tf = tb;
        if (t >= len) break;
    }
    return acc;
}

void main() {
    vec3 p = v_world;
#if defined PERSPECTIVE
    vec3 r = normalize(p - u_eye);
#else
    vec3 r = u_view_dir;
#endif
#if !defined CAP
    float k = floor((dot(p, u_normal) - u_d0) / u_delta + 0.5);
    f_index = vec4(vec3(u_index_sign * k), 1.0);
    p = plane_point(k, r);
#endif
    Segment seg = segment_cut(p, r);
    f_color = pieces_variant(seg.p, r, seg.len, value_at(seg.p));
}
"""
_FETCH_VALUE = "float tb = value_at(p + t1 * r);"
_ALU_VALUE = "float tb = fract(dot(p + t1 * r, vec3(0.013, 0.017, 0.019)));"
_TABLE = "acc += (1.0 - acc.a) * preint_segment(p + t * r, r, tf, tb, t1 - t);"
_NO_TABLE = ("float a_ = 1.0 - exp(-(t1 - t) * (tf + tb));"
             " acc += (1.0 - acc.a) * vec4(vec3(a_ * tf), a_);")
_COUNT = "acc += vec4(1.0 / 64.0, 0.0, 0.0, 0.0);"

_SKIP_TABLE = "if (!piece_empty(tf, tb)) " + _TABLE

VARIANTS = {
    "split": (dict(split="nodes"), None),
    "split-no-skip": (dict(split="nodes"), _LOOP.replace("@VALUE@", _FETCH_VALUE).replace("@PIECE@", _TABLE)),
    "split-no-table": (dict(split="nodes"), _LOOP.replace("@VALUE@", _FETCH_VALUE).replace("@PIECE@", _NO_TABLE)),
    "split-no-value": (dict(split="nodes"), _LOOP.replace("@VALUE@", _ALU_VALUE).replace("@PIECE@", _TABLE)),
    "split-count": (dict(split="nodes"), _LOOP.replace("@VALUE@", _ALU_VALUE).replace("@PIECE@", _COUNT)),
    "plain": (dict(split="none"), None),
    "riemann": (dict(method="riemann"), None),
}


SCENES = {"mri": ("mri_t1_small", "smooth", "oblique-30", 96),
          "ct": ("ct_head_ds2", "ct-bone", "oblique-30-15", 80)}


def scene(name):
    """``(volume, camera, tf)`` of a :data:`SCENES` entry (the suite's datasets and TFs)."""
    from . import suite  # deferred: Numba (benchmarks.suite's CPU reference)
    dataset, label, view, size = SCENES[name]
    vols = [(v, f) for v, f in suite.datasets(suite.config(False))[0] if v.name == dataset]
    vol, family = vols[0]
    tf = suite.transfer_functions(vol, family)[label]
    return vol, suite.make_camera(vol, view, size), tf


def measure(name, *, slices=(8, 64), rounds=7):
    from slicer.engine.renderer import Renderer, render  # deferred: moderngl, only when measuring frames

    vol, cam, tf = scene(name)
    renderers = {v: Renderer(fragment_main=main) for v, (_, main) in VARIANTS.items()}
    times = {(v, n): [] for v in VARIANTS for n in slices}
    pieces = {}
    try:
        for (v, n) in times:                                     # warm-up (programs, tables)
            img = render(vol, cam, tf, slices=n, renderer=renderers[v], **VARIANTS[v][0]).image
            if v == "split-count":
                # Pieces summed over a pixel's plane fragments and its cap (the colour adds up).
                covered = img[..., 0] > 0
                pieces[n] = float(img[..., 0][covered].mean() * 64.0) if covered.any() else None
        for _ in range(rounds):
            for (v, n) in times:
                t0 = time.perf_counter()
                render(vol, cam, tf, slices=n, renderer=renderers[v], **VARIANTS[v][0]).image
                renderers[v].ctx.finish()
                times[(v, n)].append(1e3 * (time.perf_counter() - t0))
    finally:
        for r in renderers.values():
            r.release()
    rows = [{"variant": v, "slices": n, "ms": statistics.median(t), "all_ms": t}
            for (v, n), t in times.items()]
    return {"dataset": vol.name, "view": SCENES[name][2], "size": SCENES[name][3], "tf": tf.name,
            "rounds": rounds, "rows": rows, "pieces_per_pixel_sum": pieces}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m benchmarks.bench_split_cost")
    p.add_argument("--out", default=str(DEFAULT_OUT))
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args(argv)
    res = {"command": "python3 -m benchmarks.bench_split_cost", "scenes": {}}
    for name in SCENES:
        res["scenes"][name] = data = measure(name, rounds=args.rounds)
        for row in data["rows"]:
            print(f"{name:4s} {row['variant']:16s} {row['slices']:4d} slices {row['ms']:8.1f} ms", flush=True)
        print(name, "pieces (sum over a pixel's fragments, mean over covered pixels):",
              data["pieces_per_pixel_sum"], flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "split_cost.json").write_text(json.dumps(res, indent=1) + "\n")
    return res


if __name__ == "__main__":
    main()
