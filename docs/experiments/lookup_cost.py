"""What a cheaper pre-integrated lookup would cost: Riemann's slab with one more fetch or the
integral-function arithmetic, against plain pre-integration (round 8).

``python3 docs/experiments/lookup_cost.py [--rounds 7]`` (needs ``../shared/data``):
mri_t1_small oblique-30, smooth TF, 512², 60 slices, 4 slabs per fragment, 3D slicing;
medians of interleaved rounds, wall ms per frame with the read-back.  The variants patch
Riemann's ``riemann_segment`` in ``slab.glsl`` (their images are not meant to be right):

* ``riemann``: as shipped, one (n, 1) RGBA32F fetch per slab;
* ``riemann-2fetch``: two such fetches per slab (a lookup from two 1D textures, e.g. the
  TF's integral function and the TF itself for the short-ramp fallback);
* ``riemann-alu``: one fetch plus the arithmetic of an integral-function lookup (a difference
  quotient, its fallback selected, a colour ratio clamped);
* ``preint``: plain pre-integration, one 3D table fetch per slab.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import quality, suite  # noqa: E402
from slicer.gl import glsl  # noqa: E402
from slicer.engine.renderer import Renderer, render  # noqa: E402

_FETCH = """    vec4 s = texture(u_tf, vec2((t_front * (u_table_n - 1.0) + 0.5) / u_table_n, 0.5));
    float alpha = 1.0 - exp(-s.a * len);"""
VARIANTS = {
    "riemann": _FETCH,
    "riemann-2fetch": """    vec4 s = texture(u_tf, vec2((t_front * (u_table_n - 1.0) + 0.5) / u_table_n, 0.5));
    vec4 s2 = texture(u_tf, vec2((t_front * (u_table_n - 1.0) + 0.9) / u_table_n, 0.5));
    s = 0.5 * (s + s2);
    float alpha = 1.0 - exp(-s.a * len);""",
    "riemann-alu": """    vec4 s = texture(u_tf, vec2((t_front * (u_table_n - 1.0) + 0.5) / u_table_n, 0.5));
    float ds = s.a - len * 0.37;
    float dt = t_front - 0.51 * len;
    bool small = abs(dt) < 1e-3;
    float tau = small ? s.a : ds / dt;
    vec3 c = s.rgb / max(abs(ds), 1e-12);
    c = small ? s.rgb : clamp(c, 0.0, 1.0);
    float alpha = 1.0 - exp(-tau * len);
    s.rgb = c;""",
}


def _renderers(frame):
    original = glsl.shader_source("slab")
    if _FETCH not in original:
        raise SystemExit("slab.glsl's riemann_segment changed; update _FETCH")
    out = {}
    try:
        for name, body in VARIANTS.items():
            source = original.replace(_FETCH, body)
            glsl.shader_source = lambda _name, _s=source: _s
            glsl.program_sources.cache_clear()
            out[name] = (Renderer(), "riemann-3d")
            frame(*out[name])                       # compiled now, with this source
    finally:
        glsl.shader_source = lambda _name: original
        glsl.program_sources.cache_clear()
    out["preint"] = (Renderer(), "preint-3d-plain")
    frame(*out["preint"])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)
    vols, _ = suite.datasets(suite.config(False))
    vol, family = next(v for v in vols if v[0].name == "mri_t1_small")
    tf = suite.transfer_functions(vol, family)["smooth"]
    camera = suite.make_camera(vol, "oblique-30", 512)
    lo_hi = (float(vol.data.min()), float(vol.data.max()))

    def frame(renderer, method):
        opts = quality.render_options(method, table_size=256, scalar_range=lo_hi)
        render(vol, camera, tf, **opts, slices=60, slabs_per_fragment=4, renderer=renderer)

    renderers = _renderers(frame)
    times = {name: [] for name in renderers}
    for _ in range(args.rounds):
        for name, (renderer, method) in renderers.items():
            start = time.perf_counter()
            frame(renderer, method)
            times[name].append((time.perf_counter() - start) * 1e3)
    base = statistics.median(times["riemann"])
    for name, t in times.items():
        m = statistics.median(t)
        print(f"{name:16s} {m:7.1f} ms  ({m / base:.2f} x riemann; min {min(t):.1f})")


if __name__ == "__main__":
    main()
