"""Is a checkout slower than another?  Frame times, interleaved frame by frame.

``python3 -m benchmarks.compare_frames BASE_ROOT NEW_ROOT [--rounds N] [--scene quick|layout]``

Each root (a checkout of this repository, e.g. a ``git archive`` of the base commit) runs
in its own worker process, with its own ``slicer`` on ``PYTHONPATH``, rendering the
``bench_render --quick`` scene (128^3 uint8 at 256^2; 3d/2d x preint/riemann x 64/128
slices; ``--scene layout``: the same volume at 512^2, 128 slices, every compositing mode, lit,
2D, bricks and streamed bricks, the check of a behaviour-preserving refactor).  The coordinator asks the two workers for one frame each in turn (random order
per pair), so a shared machine's load falls on both alike; it prints the median wall time
per setting and the median ratio of the paired frames.  Workers speak either renderer API
(``render(volume, camera, tf, **options) -> ndarray`` before the option objects,
``render(volume, camera, classification, sampling) -> Frame`` after).
"""
from __future__ import annotations

import argparse
import math
import os
import random
import statistics
import subprocess
import sys
import time

# The worker runs this file against either checkout (PYTHONPATH), so only names that old
# checkouts have too: the package's Camera (slicer.camera in the oldest), slicer.options.
try:
    from slicer import Camera
except ImportError:
    from slicer.camera import Camera
try:
    from slicer import Lighting
except ImportError:                             # before lighting
    Lighting = None
try:
    from slicer.options import split_options
except ImportError:                             # the keyword API before the option objects
    split_options = None

CASES = [f"{s}/{m}/{n}" for s in ("3d", "2d") for m in ("preint", "riemann") for n in (64, 128)]
#: ``--scene layout``: case name -> keyword options of ``render`` (512^2, 128 slices).
LAYOUT = {
    "over": {}, "under": {"compositing": "under"}, "mip": {"compositing": "mip"},
    "minip": {"compositing": "minip"}, "xray": {"compositing": "xray"},
    "iso": {"compositing": "iso", "iso": 128.0}, "riemann": {"method": "riemann"},
    "lit": {"lighting": "default"}, "2d": {"slicing": "2d"}, "bricks": {"bricks": 16},
    "streamed": {"bricks": 16, "streaming": True},
}
SCENES = {"quick": (CASES, 256), "layout": (list(LAYOUT), 512)}


def case_options(case):
    """``render`` keywords of a case name (either scene's)."""
    if case in LAYOUT:
        opts = dict(LAYOUT[case], slices=128)
        if opts.get("lighting") == "default":
            opts["lighting"] = Lighting()
        return opts
    slicing, method, slices = case.split("/")
    return dict(slicing=slicing, method=method, slices=int(slices))


def worker():
    """Render the case named on each stdin line; print its wall time in ms."""
    # deferred: moderngl (the checkout's renderer), in the workers only
    from benchmarks.bench_render import make_tf, make_volume
    # deferred: moderngl; slicer.renderer is the public path, which old checkouts have too
    import slicer.renderer as renderer_module

    size = int(sys.argv[sys.argv.index("--size") + 1])
    vol, tf = make_volume(128), make_tf()
    cam = Camera.fit(vol.extent, width=size, height=size, azimuth=30.0, elevation=20.0)
    renderer = renderer_module.Renderer()
    prepared = {}
    print("ready", flush=True)
    for line in sys.stdin:
        opts = case_options(line.strip())
        t0 = time.perf_counter()
        if split_options is None:
            renderer.render(vol, cam, tf, **opts)
        else:
            key = line.strip()
            if key not in prepared:
                prepared[key] = split_options(tf, **opts)
            renderer.render(vol, cam, *prepared[key])
        print(1e3 * (time.perf_counter() - t0), flush=True)
    renderer.release()


def _spawn(root, size):
    env = dict(os.environ, PYTHONPATH=str(root))
    # This file runs as the worker in both roots (the base may predate it); imports come from root.
    proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker", "--size", str(size)],
                            cwd=root,
                            env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"the worker in {root} did not start")
    return proc


def _ask(proc, case):
    proc.stdin.write(case + "\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def compare(base, new, rounds=12, seed=0, scene="quick"):
    """``{case: {"base": [ms...], "new": [ms...]}}`` from interleaved frames (one warm-up each)."""
    cases, size = SCENES[scene]
    procs = {"base": _spawn(base, size), "new": _spawn(new, size)}
    try:
        for case in cases:
            for proc in procs.values():
                _ask(proc, case)
        res = {case: {"base": [], "new": []} for case in cases}
        rng = random.Random(seed)
        for _ in range(rounds):
            for case in cases:
                for kind in rng.sample(["base", "new"], 2):
                    res[case][kind].append(_ask(procs[kind], case))
    finally:
        for proc in procs.values():
            proc.stdin.close()
            proc.wait()
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", nargs="?")
    parser.add_argument("new", nargs="?")
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--scene", choices=sorted(SCENES), default="quick",
                        help="quick: 256^2, 3d/2d x preint/riemann x 64/128 slices; layout: 512^2, "
                             "each compositing mode, lit, 2D, bricks, streamed")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--size", type=int, default=256, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker()
        return 0
    if not (args.base and args.new):
        parser.error("give BASE_ROOT and NEW_ROOT")
    res = compare(args.base, args.new, args.rounds, scene=args.scene)
    ratios = []
    for case in res:
        b, n = (statistics.median(res[case][k]) for k in ("base", "new"))
        ratios.append(n / b)
        print(f"{case:16s} median base {b:7.1f} ms  new {n:7.1f} ms  ratio {n / b:.3f}")
    paired = [n / b for case in res for b, n in zip(res[case]["base"], res[case]["new"])]
    print(f"geomean of the median ratios {math.prod(ratios) ** (1 / len(ratios)):.3f}; "
          f"median ratio of paired frames {statistics.median(paired):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
