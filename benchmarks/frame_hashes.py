"""Does a checkout draw the same bits as another?  Hashes of frames and of shader sources.

``python3 -m benchmarks.frame_hashes [--data DIR] > NEW.json`` renders a fixed set of frames
through the public API (every compositing mode, orthographic and perspective, lit, 2D
slicing, bricks, termination, node split, streamed, cubic, jitter, slabs per fragment,
adaptive, a clip plane, iso, density, a block render) on the CT phantom, and the real MRI
scans of ``--data`` (default ``../shared/data``) where present, and prints the sha256 of
each image and of every shader program compiled (``#line`` directives and comments left
out, so moved files and renamed paths in comments do not count).  Run it with each
checkout's ``PYTHONPATH`` (it imports only public paths that old checkouts have too), then
``python3 -m benchmarks.frame_hashes --compare OLD.json NEW.json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import re
import sys
from pathlib import Path

import numpy as np

import preint
import slicer
from slicer import Camera, Classification, Lighting, Sampling
from slicer.synthetic import ct_head

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SCANS = ("mri_t1_small.nii.gz", "mri_colin27_t1.nii.gz")


def digest(data):
    return hashlib.sha256(data).hexdigest()[:16]


def shader_text(source):
    """The source without ``#line`` lines, comments and blank lines."""
    text = "\n".join(ln for ln in source.splitlines() if not ln.lstrip().startswith("#line"))
    text = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(ln.rstrip() for ln in text.splitlines() if ln.strip())


def record_programs(shaders):
    """Wrap ``moderngl.Context.program`` so that every compiled source is hashed into ``shaders``."""
    import moderngl  # deferred: the GL stack, loaded only when frames are drawn

    program = moderngl.Context.program

    def recording(self, *args, **kwargs):
        for stage in ("vertex_shader", "fragment_shader", "geometry_shader"):
            if kwargs.get(stage):
                shaders.add(digest(shader_text(kwargs[stage]).encode()))
        return program(self, *args, **kwargs)

    moderngl.Context.program = recording


def cases(volume, scalar):
    """``{name: (classification, sampling)}``; ``scalar`` an iso value in data units."""
    bone, skin = preint.load_tf("ct-bone"), preint.load_tf("ct-skin")
    plane = slicer.Clipping(planes=[slicer.Clipping.plane(point=volume.center, normal=(-1, 0, 0))])
    c, s = Classification, Sampling
    return {
        "preint3d": (c(tf=bone), s(rate=1.0)), "riemann3d": (c(tf=bone), s(method="riemann", rate=1.0)),
        "preint2d": (c(tf=bone), s(slicing="2d", rate=1.0)),
        "lit": (c(tf=bone, lighting=Lighting()), s(rate=1.0)),
        "lit2d": (c(tf=skin, lighting=Lighting()), s(slicing="2d", rate=1.0)),
        "mip": (c(tf=bone), s(compositing="mip", rate=1.0)),
        "minip": (c(tf=bone), s(compositing="minip", rate=1.0)),
        "xray": (c(tf=bone), s(compositing="xray", rate=1.0)),
        "under": (c(tf=bone), s(compositing="under", rate=1.0)),
        "bricks": (c(tf=bone), s(bricks=16, rate=1.0)),
        "bricks_term": (c(tf=skin), s(bricks=16, termination=True, rate=1.0)),
        "term": (c(tf=skin), s(termination=True, rate=1.0)),
        "nodes": (c(tf=bone), s(split="nodes", rate=1.0)),
        "stream": (c(tf=bone), s(streaming=True, bricks=16, rate=1.0)),
        "stream_lit": (c(tf=bone, lighting=Lighting()), s(streaming=True, bricks=16, rate=1.0)),
        "cubic": (c(tf=bone), s(filter="cubic", rate=1.0)),
        "jitter": (c(tf=bone), s(jitter=True, seed=3, rate=1.0)),
        "spf1": (c(tf=bone), s(slabs_per_fragment=1, rate=1.0)),
        "spf8": (c(tf=bone), s(slabs_per_fragment=8, rate=1.0)),
        "mip_bricks": (c(tf=bone), s(compositing="mip", bricks=16, rate=1.0)),
        "adaptive": (c(tf=bone), s(bricks=16, adaptive=0.01, rate=1.0)),
        "clip": (c(tf=bone), s(rate=1.0, clipping=plane)),
        "iso": (c(tf=bone, iso=scalar, lighting=Lighting()), s(compositing="iso", rate=1.0)),
        "density": (c(tf=bone, density=True), s(rate=1.0)),
        "defaults": (c(tf=bone), s()),
    }


def volumes(data):
    """``{name: (volume, iso value)}``: the phantom, and the scans found in ``data``."""
    out = {"ct_head": (ct_head(), 300.0)}
    for name in SCANS:
        if (data / name).exists():
            volume = slicer.load_volume(data / name)
            out[name] = (volume, float(np.percentile(np.asarray(volume.data), 90)))
    return out


def frame_hashes(data, size=96):
    """``{"frames": {case: hash or error}, "shaders": [hashes]}`` of this checkout."""
    shaders, frames = set(), {}
    record_programs(shaders)
    with slicer.Renderer() as renderer:
        for vname, (volume, iso) in volumes(data).items():
            camera = Camera.fit(volume, view="left", width=size, height=size, azimuth=30, elevation=20)
            views = {"o": camera, "p": dataclasses.replace(camera, projection="perspective")}
            for name, (classification, sampling) in cases(volume, iso).items():
                for vkey, cam in views.items():
                    key = f"{vname}/{name}/{vkey}"
                    try:
                        image = renderer.render(volume, cam, classification, sampling).image
                        frames[key] = digest(np.ascontiguousarray(image).tobytes())
                    except Exception as exc:           # recorded: both checkouts must agree
                        frames[key] = f"error {type(exc).__name__}: {str(exc)[:80]}"
            block = renderer.render(volume, camera, Classification(tf=preint.load_tf("ct-bone")),
                                    Sampling(bricks=16, rate=1.0), block=((0, 0, 0), (2, 2, 2)))
            frames[f"{vname}/block"] = digest(np.ascontiguousarray(block.image).tobytes())
    return {"frames": frames, "shaders": sorted(shaders)}


def compare(old, new):
    """Lines saying which frames differ and whether the shader sets agree; True if all equal."""
    a, b = json.loads(Path(old).read_text()), json.loads(Path(new).read_text())
    differ = [k for k in a["frames"] if a["frames"][k] != b["frames"].get(k)]
    missing = sorted(set(a["frames"]) ^ set(b["frames"]))
    same_shaders = a["shaders"] == b["shaders"]
    print(f"frames: {len(a['frames'])} compared, {len(differ)} differ {differ[:10]}; "
          f"only in one: {missing[:10]}")
    print(f"shader sources: {len(a['shaders'])} vs {len(b['shaders'])}, identical: {same_shaders}")
    return not differ and not missing and same_shaders


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA,
                        help="folder with the MRI scans (default ../shared/data; skipped if absent)")
    parser.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"),
                        help="compare two outputs instead of rendering; exit 1 if they differ")
    args = parser.parse_args(argv)
    if args.compare:
        return 0 if compare(*args.compare) else 1
    json.dump(frame_hashes(args.data), sys.stdout, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
