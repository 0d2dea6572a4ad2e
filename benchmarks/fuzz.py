"""Fuzz the project as a demanding user would, and judge every case against the promise.

``python3 -m benchmarks.fuzz [--jobs N] [--seed S] [--light] [--only KIND,...] [--out FILE]``

Not part of the test suite (it takes minutes and, without ``--light``, allocates over 1 GiB
for the GL-limit cases).  Kinds of cases: readers (damaged volume files), tfs (damaged TF
files), tables (hostile ``--table`` files), options (out-of-range and malformed command-line
values), outputs (existing, unwritable, full disk, bad suffixes), kills (SIGINT / SIGTERM /
SIGKILL during a write), races (two writers, one new file), limits (GL and memory limits),
api (public functions with bad arguments) and leaks (dropped renderers, threads).

The promise, per case: either correct success (exit 0, a readable output) or exit 2 with one
sentence on stderr (non-empty reason, no traceback) and nothing half-written in the output
folder; an interrupted run exits 130 (SIGINT) and a killed one leaves no debris.  CLI cases run
``python3 -m slicer`` / ``python3 -m preint`` as real subprocesses; api and leak cases call
the public API in this process.  Prints the counts (tried / as promised) and every case that
broke the promise with its reason; writes JSON to ``benchmarks/results/fuzz.json``.
"""
from __future__ import annotations

import argparse
import gzip
import io
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

import slicer
import slicer.io.image
from preint.errors import InputError
from preint.png import encode
from preint.tfio import load_tf, save_tf
from preint.transfer import TransferFunction
from slicer import Camera, Classification, Lighting, Renderer, Sampling, Volume, render
from slicer.io.synthetic import marschner_lobb

from .minc_files import minc1_bytes

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "fuzz.json"
#: Quick render settings shared by cases that are about something else.
FAST = ["--size", "16", "16", "--slices", "8", "--table-size", "32", "--length-samples", "4"]
#: An empty reason in a message, "cannot be read ()" (an empty shape "()" is a value, not a reason).
EMPTY_REASON = re.compile(r"(?<!shape )\(\s*\)")
PROGRESS = re.compile(r"^\s*(turntable|bake|baking)\b.*(\d+/\d+|%)|^\s*$")
FULL_DISK = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
             "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096)); "
             "import runpy; sys.argv = ['slicer'] + sys.argv[1:]; runpy.run_module('slicer', run_name='__main__')")


@dataclass
class Case:
    """One case: a command line (``argv`` after ``python3 -m``) or a callable, and what to expect.

    ``expect``: "refused" (exit 2, one line), "ok" (exit 0 and ``outputs`` readable),
    "either" (one of the two), or a judge function ``(case, result) -> reason or None``.
    """

    kind: str
    name: str
    argv: list = None
    expect: object = "either"
    outputs: tuple = ()
    call: object = None
    files: dict = field(default_factory=dict)     # name -> bytes, written into the case folder
    prefix: list = None                           # python3 arguments instead of ["-m"]
    timeout: float = 240.0
    run: object = None                            # custom runner (kills, races)
    note: str = ""                                # what the judge measured (peak memory...)


# -- judging -----------------------------------------------------------------------------------------
def _lines(stderr):
    return [line for line in stderr.replace("\r", "\n").splitlines() if not PROGRESS.search(line)]


def _readable(path):
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        return f"output {path.name} missing or empty"
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
            if not np.isfinite(arr).all():
                return f"output {path.name} holds non-finite values"
        elif suffix in (".png", ".gif", ".apng"):
            with Image.open(path) as im:
                im.load()
        elif suffix == ".npz":
            np.load(path, allow_pickle=False).files
    except Exception as exc:
        return f"output {path.name} does not read back ({type(exc).__name__}: {exc})"
    return None


def judge_cli(case, rc, stderr, folder, before):
    """None when the run kept the promise, else the reason."""
    if "Traceback" in stderr:
        return "traceback: " + (stderr.strip().splitlines() or ["?"])[-1][:200]
    new = sorted(set(os.listdir(folder)) - before)
    lines = _lines(stderr)
    expect = case.expect
    if callable(expect):
        return expect(case, rc, stderr, folder, new)
    if rc == 2 and expect in ("refused", "either"):
        if len(lines) != 1:
            return f"exit 2 with {len(lines)} lines on stderr: {stderr.strip()[:300]!r}"
        line = lines[0]
        if not line.strip() or EMPTY_REASON.search(line) or line.rstrip().endswith(":"):
            return f"empty reason: {line!r}"
        if "--force" in line and "--force" in (case.argv or []):
            return f"suggests --force although it was given: {line!r}"
        if new:
            return f"refused but left {new}"
        return None
    if rc == 0 and expect in ("ok", "either"):
        for out in case.outputs:
            reason = _readable(folder / out)
            if reason:
                return reason
        debris = [n for n in new if n not in case.outputs]
        if debris:
            return f"success left extra files {debris}"
        return None
    return f"exit {rc} (expected {expect}); stderr: {stderr.strip()[-300:]!r}"


def run_cli(case, folder):
    before = set(os.listdir(folder))
    cmd = [sys.executable] + (case.prefix or ["-m"]) + case.argv
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="ignore")
    try:
        proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True,
                              timeout=case.timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {case.timeout:.0f} s"
    return judge_cli(case, proc.returncode, proc.stderr, folder, before)


def run_case(case, folder):
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in case.files.items():
        (folder / name).write_bytes(data)
    try:
        if case.run is not None:
            return case.run(case, folder)
        if case.call is not None:
            return case.call(folder)
        return run_cli(case, folder)
    except Exception as exc:     # the driver's own failure counts against the case
        return f"driver error {type(exc).__name__}: {exc}"


# -- volumes and files ---------------------------------------------------------------------------
NX, NY, NZ = 6, 5, 4


def coded(dtype="int16"):
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (100 * z + 10 * y + x).astype(dtype)


def npy_bytes(arr):
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def npz_bytes(compressed=False, **arrays):
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **(arrays or {"data": coded()}))
    return buf.getvalue()


def mha_bytes(extra=(), dims=f"{NX} {NY} {NZ}", payload=None, compressed=False):
    raw = coded().astype("<i2").tobytes() if payload is None else payload
    head = ["ObjectType = Image", "NDims = 3", "BinaryData = True", "BinaryDataByteOrderMSB = False",
            f"CompressedData = {compressed}", "ElementSpacing = 0.5 1 2", *extra, f"DimSize = {dims}",
            "ElementType = MET_SHORT", "ElementDataFile = LOCAL"]
    return ("\n".join(head) + "\n").encode() + (zlib.compress(raw) if compressed and payload is None else raw)


def nrrd_bytes(directions="(0.5,0,0) (0,1,0) (0,0,2)", sizes=f"{NX} {NY} {NZ}", encoding="raw"):
    raw = coded().astype("<i2").tobytes()
    head = (f"NRRD0004\ntype: int16\ndimension: 3\nspace: left-posterior-superior\nsizes: {sizes}\n"
            f"space directions: {directions}\nspace origin: (1,2,3)\nendian: little\n"
            f"encoding: {encoding}\n\n").encode()
    return head + (gzip.compress(raw) if encoding == "gzip" else raw)


def nifti_bytes(pixdim=(1.0, 1.0, 1.0), gz=False, kind="Nifti1Image"):
    """A NIfTI file's bytes (``kind="MGHImage"``: FreeSurfer MGH, whose pixdim stays 1)."""
    import nibabel as nib  # deferred: nibabel is an optional extra (io)

    img = getattr(nib, kind)(np.ascontiguousarray(coded().transpose(2, 1, 0)), np.eye(4))
    if kind == "Nifti1Image":
        img.header["pixdim"][1:4] = pixdim
    blob = img.to_bytes()
    return gzip.compress(blob) if gz else blob


def minc_bytes():
    """A MINC 1 file's bytes (benchmarks/minc_files.py writes it with nibabel's netCDF writer)."""
    return minc1_bytes(coded())


def vtk_fixture(name):
    """A VTK image file VTK itself wrote (tests/data/vtk, made by its make_fixtures.py)."""
    return (Path(__file__).resolve().parents[1] / "tests" / "data" / "vtk" / name).read_bytes()


def npy_header(descr, shape):
    """An .npy v1.0 header (no data) claiming ``descr`` and ``shape``."""
    head = f"{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}".encode()
    head = head.ljust(127 - 9) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(head).to_bytes(2, "little") + head


def damaged(blob, rng, count):
    """``count`` damaged copies of ``blob``: cuts, byte flips (mostly early), appended junk."""
    out = []
    for k in range(count):
        data = bytearray(blob)
        what = ("cut", "flip", "flip", "junk")[k % 4]
        if what == "cut":
            data = data[: int(rng.integers(0, len(data)))]
        elif what == "junk":
            data += rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
        else:
            for _ in range(int(rng.integers(1, 6))):
                at = int(rng.integers(0, min(len(data), 300) if rng.random() < 0.7 else len(data)))
                data[at] = int(rng.choice([0, 0xFF, ord("9"), ord("-"), ord(" "), ord("\n"),
                                           int(rng.integers(0, 256))]))
        out.append((what, bytes(data)))
    return out


def _have(module):
    try:
        __import__(module)
        return True
    except ImportError:
        return False


def reader_cases(rng, per_format):
    """Damaged and hostile volume files, read by ``slicer info`` (exit 0 or one sentence)."""
    formats = [("v.npy", npy_bytes(coded())), ("v.npz", npz_bytes()), ("c.npz", npz_bytes(True)),
               ("v.mha", mha_bytes()), ("z.mha", mha_bytes(compressed=True))]
    if _have("nrrd"):
        formats += [("v.nrrd", nrrd_bytes()), ("g.nrrd", nrrd_bytes(encoding="gzip"))]
    if _have("nibabel"):
        formats += [("v.nii", nifti_bytes()), ("v.nii.gz", nifti_bytes(gz=True)), ("v.mgz", nifti_bytes(gz=True, kind="MGHImage")),
                    ("v.mnc", minc_bytes())]
    formats += [(f"v{k}.{name.rsplit('.', 1)[1]}", vtk_fixture(name)) for k, name in
                enumerate(("binary_zlib.vti", "appended.vti", "appended_base64.vti", "legacy_binary.vtk"))]
    # A parallel .pvti with its three piece files (two pieces each; the .pvti damaged).
    pieces = {f"wavelet_{k}.vti": vtk_fixture(f"wavelet_{k}.vti") for k in range(3)}
    formats += [("wavelet.pvti", vtk_fixture("wavelet.pvti")), ("pieces.vti", vtk_fixture("wavelet_two_pieces.vti"))]
    cases = []
    for name, blob in formats:
        beside = pieces if name.endswith(".pvti") else {}
        cases.append(Case("readers", f"{name} valid", ["slicer", "info", name], "ok", files={name: blob, **beside}))
        for k, (what, data) in enumerate(damaged(blob, rng, per_format)):
            cases.append(Case("readers", f"{name} {what} #{k}", ["slicer", "info", name],
                              files={name: data, **beside}))
    hostile = {
        "empty.npy": b"", "empty.npz": b"", "npy-named.npz": npy_bytes(coded()),
        "bomb.npy": npy_header("'<i2'", "(100000, 100000, 100000)"),
        "obj.npy": npy_header("'|O'", "(2, 2, 2)") + b"\0" * 64,
        "fortran-bomb.npy": npy_header("'<f8'", "(10**6, 10**6, 10**6)"),
        "neg-header.mha": mha_bytes(extra=["HeaderSize = -5"]), "neg-dims.mha": mha_bytes(dims="-6 5 4"),
        "huge.mha": mha_bytes(dims="100000 100000 100000"),
        # A gantry tilt (k slanted 20 degrees along j) is resampled; k along i is no grid.
        "tilt.mha": mha_bytes(extra=["TransformMatrix = 1 0 0 0 1 0 0 0.364 1", "Offset = 0 0 0"]),
        "parallel.mha": mha_bytes(extra=["TransformMatrix = 1 0 0 0 1 0 1 0 0", "Offset = 0 0 0"]),
        "bomb.mha": mha_bytes(compressed=True, payload=zlib.compress(b"\0" * (64 << 20), 9)),
        "two.npz": npz_bytes(a=coded(), b=coded()), "2d.npz": npz_bytes(data=np.zeros((4, 4))),
        "nan.npy": npy_bytes(np.full((3, 3, 3), np.nan, np.float32)),
        "bool.npy": npy_bytes(np.zeros((3, 3, 3), bool)), "c16.npy": npy_bytes(np.zeros((3, 3, 3), complex)),
        "tiny.npy": npy_bytes(np.zeros((1, 3, 3), np.uint8)),
    }
    if _have("nrrd"):
        hostile.update({"nan-dirs.nrrd": nrrd_bytes(directions="(nan,0,0) (0,1,0) (0,0,2)"),
                        "huge.nrrd": nrrd_bytes(sizes="100000 100000 100000")})
    if _have("nibabel"):
        hostile.update({"pix0.nii": nifti_bytes(pixdim=(0, 1, 1)),
                        "pixnan.nii": nifti_bytes(pixdim=(float("nan"), 1, 1))})
    zero_crc = bytearray(npz_bytes())
    zero_crc[60] ^= 0xFF
    hostile["crc.npz"] = bytes(zero_crc)
    expect = {"tilt.mha": "ok", "parallel.mha": "refused"}
    for name, data in hostile.items():
        cases.append(Case("readers", f"hostile {name}", ["slicer", "info", name], expect.get(name, "either"),
                          files={name: data}))
    raw = coded("uint16").tobytes()
    for label, side in [("dtype int", {"shape": [NX, NY, NZ], "dtype": 7}),
                        ("dtype list", {"shape": [NX, NY, NZ], "dtype": ["uint16"]}),
                        ("shape big", {"shape": [NX * 9, NY, NZ], "dtype": "uint16"}),
                        ("shape str", {"shape": "6 5 4", "dtype": "uint16"}),
                        ("deep", None), ("valid", {"shape": [NX, NY, NZ], "dtype": "uint16"})]:
        text = ("[" * 100000 + "]" * 100000) if side is None else json.dumps(side)
        cases.append(Case("readers", f"raw sidecar {label}", ["slicer", "info", "v.raw"],
                          "ok" if label == "valid" else "refused",
                          files={"v.raw": raw, "v.raw.json": text.encode()}))
    for suffix in (".npy", ".npz", ".mha", ".nrrd", ".nii", ".nii.gz", ".raw", ".mgz", ".mnc", ".vti", ".pvti",
                   ".vtk"):
        for k in range(2):
            data = rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8).tobytes()
            cases.append(Case("readers", f"random bytes{suffix} #{k}", ["slicer", "info", f"r{suffix}"],
                              files={f"r{suffix}": data}))
    return cases


# -- transfer functions and tables -----------------------------------------------------------------
def render_argv(*extra, volume="synthetic:marschner_lobb", out="out.png", fast=True):
    return ["slicer", "render", volume, *extra, "-o", out] + (FAST if fast else [])


def tf_files():
    """Valid TF files of every format (bytes by name)."""
    files = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, fmt in [("tf.json", "own"), ("pv.json", "paraview"), ("tf.1dt", "1dt"),
                          ("tf.csv", "csv")]:
            path = Path(folder) / name
            save_tf(load_tf("spikes"), path, format=fmt)
            files[name] = path.read_bytes()

    ramp = np.linspace(0, 255, 64).astype(np.uint8)
    files["tf.png"] = encode(np.stack([ramp, ramp[::-1], ramp, ramp // 2], axis=-1)[None])   # opacity < 1
    return files


def tf_cases(rng, per_format):
    cases = []
    for name, blob in tf_files().items():
        cases.append(Case("tfs", f"{name} valid", render_argv("--tf", name), "ok", ("out.png",),
                          files={name: blob}))
        for k, (what, data) in enumerate(damaged(blob, rng, per_format)):
            cases.append(Case("tfs", f"{name} {what} #{k}", render_argv("--tf", name), "either",
                              ("out.png",), files={name: data}))
    own = json.loads(tf_files()["tf.json"])
    pts = own.get("points") or own.get("control_points")
    hostile = {}
    if isinstance(pts, list) and pts:
        for label, value in [("nan", float("nan")), ("neg", -1.0), ("huge", 1e308), ("str", "x"),
                             ("null", None), ("list", [1, 2])]:
            doc = json.loads(json.dumps(own))
            first = doc.get("points") or doc.get("control_points")
            if isinstance(first[0], dict):
                key = next(iter(first[0]))
                first[0][key] = value
            else:
                first[0][0] = value
            hostile[f"{label}.json"] = json.dumps(doc).encode()
    hostile.update({"deep.json": ("[" * 100000 + "]" * 100000).encode(), "empty.json": b"",
                    "empty.csv": b"", "text.1dt": b"hello\n", "big.1dt": b"100000000\n1 1 1 1\n",
                    "nul.json": b"\0" * 100, "bom.json": b"\xef\xbb\xbf" + tf_files()["tf.json"]})
    for name, data in hostile.items():
        cases.append(Case("tfs", f"hostile {name}", render_argv("--tf", name), "either", ("out.png",),
                          files={name: data}))
    for spec in ["no-such-preset", "preset:", "", "preset:../etc/passwd", "missing.json", "."]:
        cases.append(Case("tfs", f"tf spec {spec!r}", render_argv("--tf", spec), "refused"))
    return cases


def table_files():
    from preint.table import bake  # deferred: Numba (the table kernels)

    base = bake(load_tf("ramp"), size=16, length_range=(0.05, 0.5), num_lengths=4)
    with tempfile.TemporaryDirectory() as folder:
        base.save(Path(folder) / "t.npz")
        base.save(Path(folder) / "t.npy")
        other = bake(load_tf("spikes"), size=16, length_range=(0.05, 0.5), num_lengths=4)
        other.save(Path(folder) / "o.npy")
        flat = bake(load_tf("ramp"), size=16, length=0.1)
        flat.save(Path(folder) / "flat.npz")
        files = {p.name: p.read_bytes() for p in Path(folder).iterdir()}
    return base, files


def table_cases(rng, count):
    base, files = table_files()
    meta = json.dumps(base.metadata)

    def raw_npz(rgba, metadata=meta):
        return npz_bytes(rgba=rgba.astype(np.float32), lengths=base.lengths, metadata=np.array(metadata))

    rgba = base.rgba
    variants = {"nan": rgba.copy(), "neg": rgba.copy(), "over1": rgba.copy(), "255": rgba * 255,
                "colour-over-alpha": rgba.copy()}
    variants["nan"][1, 2, 3, 0] = np.nan
    variants["neg"][1, 2, 3, 3] = -0.5
    variants["over1"][1, 2, 3, 3] = 1.5
    variants["colour-over-alpha"][1, 2, 3, :3] = 0.9
    variants["colour-over-alpha"][1, 2, 3, 3] = 0.1
    argv = lambda name, *extra: render_argv("--table", name, *extra)      # noqa: E731
    cases = [Case("tables", "valid npz", argv("t.npz"), "ok", ("out.png",), files={"t.npz": files["t.npz"]}),
             Case("tables", "valid npy+json", argv("t.npy"), "ok", ("out.png",),
                  files={"t.npy": files["t.npy"], "t.npy.json": files["t.npy.json"]}),
             Case("tables", "--tf of the table", argv("t.npz", "--tf", "ramp"), "ok", ("out.png",),
                  files={"t.npz": files["t.npz"]}),
             Case("tables", "--tf of another TF", argv("t.npz", "--tf", "spikes"), "refused",
                  files={"t.npz": files["t.npz"]}),
             Case("tables", "mismatched sidecar", argv("t.npy"), "refused",
                  files={"t.npy": files["t.npy"], "t.npy.json": files["o.npy.json"]}),
             Case("tables", "missing sidecar", argv("t.npy"), "refused", files={"t.npy": files["t.npy"]}),
             Case("tables", "2D table, perspective", argv("flat.npz", "--projection", "perspective"),
                  "refused", files={"flat.npz": files["flat.npz"]}),
             Case("tables", "with riemann", argv("t.npz", "--method", "riemann"), "refused",
                  files={"t.npz": files["t.npz"]}),
             Case("tables", "with shading", argv("t.npz", "--shading"), "refused",
                  files={"t.npz": files["t.npz"]}),
             Case("tables", "short lengths, few slices",
                  render_argv("--table", "t.npz", "--size", "16", "16", "--slices", "2", fast=False),
                  "refused", files={"t.npz": files["t.npz"]}),
             Case("tables", "missing file", argv("none.npz"), "refused"),
             Case("tables", "no digest, with --tf", argv("nd.npz", "--tf", "ramp"), "refused",
                  files={"nd.npz": raw_npz(rgba, json.dumps({k: v for k, v in base.metadata.items()
                                                             if k != "tf_sha256"}))})]
    for label, values in variants.items():
        cases.append(Case("tables", f"values {label}", argv(f"{label}.npz"), "refused",
                          files={f"{label}.npz": raw_npz(values)}))
    for k, (what, data) in enumerate(damaged(files["t.npz"], rng, count)):
        cases.append(Case("tables", f"damaged npz {what} #{k}", argv("t.npz"), "either", ("out.png",),
                          files={"t.npz": data}))
    for k, (what, data) in enumerate(damaged(files["t.npy.json"], rng, count // 2)):
        cases.append(Case("tables", f"damaged sidecar {what} #{k}", argv("t.npy"), "either", ("out.png",),
                          files={"t.npy": files["t.npy"], "t.npy.json": data}))
    return cases


# -- options and outputs ----------------------------------------------------------------------------
BAD_VALUES = {
    "--slices": ["0", "-1", "10000000", "1.5", "abc", "1e3", ""],
    "--rate": ["0", "-1", "1e9", "nan", "inf", "abc"],
    "--table-size": ["1", "0", "100000", "4096x", "-5"],
    "--length-samples": ["1", "0", "1000000000", "2.5"],
    "--size": [("0", "16"), ("16", "-1"), ("16384", "16384"), ("abc", "1"), ("1e3", "1")],
    "--spacing": [("1e-300", "1", "1"), ("1e300", "1", "1"), ("0", "1", "1"), ("nan", "1", "1"),
                  ("-1", "1", "1"), ("inf", "1", "1")],
    "--range": [("1", "0"), ("nan", "1"), ("0",), ("a", "b"), ("0", "1", "2"), ("-inf", "1"), ("5", "5")],
    "--fov": ["0", "180", "-5", "nan", "1e9"],
    "--zoom": ["0", "-1", "inf", "nan"],
    "--azimuth": ["nan", "inf", "1e400"],
    "--background": [("2", "0", "0"), ("#12345",), ("red",), ("nan", "0", "0"), ("0", "0")],
    "--light": ["view:0,0,0", "world:nan,1,1", "sideways", "view:1,2"],
    "--shininess": ["0", "-1", "nan"],
    "--ambient": ["-1", "inf"],
    "--window": ["0", "-1", "nan"],
    "--seed": ["-1", "1.5", "abc"],
    "--bit-depth": ["7", "32"],
    "--method": ["mc"], "--slicing": ["1d"], "--compositing": ["add"], "--projection": ["fisheye"],
    "--slabs-per-fragment": ["0", "-2", "x", "100", "1.5"],
    "--adaptive": ["0", "-1", "nan"], "--bricks": ["0", "1", "-8", "1e9"],
    "--crop": [("5", "1", "0", "16", "0", "16"), ("50", "60", "0", "16", "0", "16"),
               ("0", "40", "0", "40", "-9", "-1"), ("nan", "1", "0", "1", "0", "1")],
    "--clip": [("0", "0", "1", "500"), ("nan", "0", "0", "0"), ("0", "0", "0", "1")],
    "--time": ["0", "-1"], "--channel": ["1", "red"], "--series": ["1.2.3"],
    "--pyramid-level": ["5", "-1"], "--workers": ["0", "-1"], "--split": ["all"],
    "--filter": ["quadratic"],
}
GOOD_VALUES = {
    "--range": [("-1e3", "2e3"), ("data",), ("-0.5", "1.5")], "--azimuth": ["-45", "-1e3", "720"],
    "--elevation": ["-90", "89.5"], "--roll": ["-30"], "--fov": ["1", "179"], "--zoom": ["0.1", "20"],
    "--background": [("none",), ("#336699",), ("0.1", "0.2", "0.3")], "--light": ["view:-1,1,1",
                                                                                  "world:0,-1,0"],
    "--rate": ["0.5", "2", "1e-300"], "--bit-depth": ["16"], "--projection": ["perspective"],
    "--slicing": ["2d"], "--method": ["riemann"],
    "--slabs-per-fragment": ["1", "3", "auto"], "--bricks": ["8"], "--split": ["nodes"],
    "--filter": ["cubic"], "--crop": [("0", "100", "0", "16", "-5", "16")],
    "--clip": [("0", "0", "1", "0.5")], "--adaptive": [("0.05", "--bricks", "16")],
}


def option_cases():
    cases = []
    for option, values in BAD_VALUES.items():
        for value in values:
            value = (value,) if isinstance(value, str) else value
            drop = {"--slices": 2, "--size": 3, "--table-size": 2, "--length-samples": 2}.get(option)
            base = list(FAST)
            if drop:
                at = base.index(option)
                del base[at:at + drop]
            extra = [option, *value]
            if option == "--window":
                extra += ["--level", "0", "--compositing", "mip"]
            if option in ("--shininess", "--ambient"):
                extra += ["--shading"]
            if option == "--rate":
                del base[base.index("--slices"):base.index("--slices") + 2]
            argv = ["slicer", "render", "synthetic:marschner_lobb", "--tf", "spikes", "-o", "out.png",
                    *base, *extra]
            # argparse's own usage errors are two lines (usage + error): judged by the same rule
            # only for values our types see; choices and nargs are argparse's.
            cases.append(Case("options", f"{option} {' '.join(value)}", argv, refused_or_usage))
    for option, values in GOOD_VALUES.items():
        for value in values:
            value = (value,) if isinstance(value, str) else value
            argv = render_argv("--tf", "spikes", option, *value)
            if option == "--rate":        # one slab for the whole depth (1e-300) is still exact
                del argv[argv.index("--slices"):argv.index("--slices") + 2]
            cases.append(Case("options", f"ok {option} {' '.join(value)}", argv, "ok", ("out.png",)))
    combos = [
        (["--compositing", "mip"], "ok"), (["--compositing", "xray", "--window", "1", "--level", "0.5"], "ok"),
        (["--window", "1"], "refused"), (["--shading", "--slicing", "2d"], "ok"),
        (["--shading", "--compositing", "mip"], "refused"), (["--density", "--shading"], "ok"),
        (["--jitter", "--seed", "3"], "ok"), (["--compositing", "under", "--shading"], "ok"),
        (["--window", "1", "--level", "0", "--range", "0", "1", "--compositing", "mip"], "refused"),
    ]
    for extra, expect in combos:
        tf = [] if "mip" in extra or "xray" in extra else ["--tf", "spikes"]
        cases.append(Case("options", f"combo {' '.join(extra)}", render_argv(*tf, *extra), expect,
                          ("out.png",) if expect == "ok" else ()))
    for volume in ["synthetic:nothing", "synthetic:", "missing.npy", "/", "synthetic:phantom"]:
        expect = "ok" if volume == "synthetic:phantom" else "refused"
        cases.append(Case("options", f"volume {volume}", render_argv("--tf", "spikes", volume=volume),
                          expect, ("out.png",) if expect == "ok" else ()))
    cases.append(Case("options", "over without --tf", render_argv(), "refused"))
    cases.append(Case("options", "raw options on synthetic", render_argv("--tf", "spikes", "--dtype", "uint8"),
                      "refused"))
    cases.append(Case("options", "raw file without --shape", ["slicer", "info", "v.raw"], "refused",
                      files={"v.raw": b"\0" * 64}))
    return cases


def refused_or_usage(case, rc, stderr, folder, new):
    """Our own checks: one sentence; argparse's choices/nargs/type errors: its usage + one error line."""
    lines = _lines(stderr)
    if rc != 2:
        return f"exit {rc}, expected 2: {stderr.strip()[-300:]!r}"
    if new:
        return f"refused but left {new}"
    if len(lines) == 1 and lines[0].strip() and not EMPTY_REASON.search(lines[0]):
        return None
    if lines and lines[-1].startswith("slicer") and ": error: argument" in lines[-1] and \
            all(line.startswith(("usage:", " ")) for line in lines[:-1]):
        return None
    return f"not one sentence: {stderr.strip()[:300]!r}"


def output_cases():
    png = render_argv("--tf", "spikes")
    exists = {"out.png": b"old"}
    cases = [
        Case("outputs", "exists without --force", png, "refused", files=exists),
        Case("outputs", "exists with --force", png + ["--force"], "ok", ("out.png",), files=exists),
        Case("outputs", "missing directory", render_argv("--tf", "spikes", out="no/such/out.png"), "refused"),
        Case("outputs", "is a directory", render_argv("--tf", "spikes", out="."), "refused"),
        Case("outputs", "directory named .png", render_argv("--tf", "spikes", out="d.png"), "refused",
             run=lambda case, folder: (folder.joinpath("d.png").mkdir(), run_cli(case, folder))[1]),
        Case("outputs", "/proc takes no files", render_argv("--tf", "spikes", out="/proc/out.png"), "refused"),
        Case("outputs", "/sys takes no files", render_argv("--tf", "spikes", out="/sys/out.png"), "refused"),
        Case("outputs", "bad suffix", render_argv("--tf", "spikes", out="out.jpg"), "refused"),
        Case("outputs", "no suffix", render_argv("--tf", "spikes", out="out"), "refused"),
        Case("outputs", "npy output", render_argv("--tf", "spikes", out="out.npy"), "ok", ("out.npy",)),
        Case("outputs", "dangling symlink", png, "refused",
             run=lambda case, folder: (os.symlink("nowhere", folder / "out.png"), run_cli(case, folder))[1]),
        Case("outputs", "turntable exists", ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes",
                                             "-o", "t.gif", "--frames", "2"] + FAST, "refused",
             files={"t.gif": b"x"}),
        Case("outputs", "turntable --background none gif",
             ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes", "-o", "t.gif",
              "--background", "none", "--frames", "2"] + FAST, "refused"),
        Case("outputs", "turntable apng", ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes",
                                           "-o", "t.png", "--frames", "3"] + FAST, "ok", ("t.png",)),
        Case("outputs", "turntable gif", ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes",
                                          "-o", "t.gif", "--frames", "3"] + FAST, "ok", ("t.gif",)),
        Case("outputs", "demo exists", ["slicer", "demo", "-o", "d.png", "--size", "16"], "refused",
             files={"d.png": b"x"}),
        Case("outputs", "demo /proc", ["slicer", "demo", "-o", "/proc/d.png", "--size", "16"], "refused"),
        Case("outputs", "demo bad suffix", ["slicer", "demo", "-o", "d.gif", "--size", "16"], "refused"),
        Case("outputs", "demo ok", ["slicer", "demo", "-o", "d.png", "--size", "24", "--slices", "8"], "ok",
             ("d.png",)),
        Case("outputs", "preint bake exists", ["preint", "bake", "ramp", "-o", "t.npz", "--size", "8",
                                               "--length", "1"], "refused", files={"t.npz": b"x"}),
        Case("outputs", "preint bake /proc", ["preint", "bake", "ramp", "-o", "/proc/t.npz", "--size", "8",
                                              "--length", "1"], "refused"),
    ]
    for option, value in [("--fps", "1e-9"), ("--fps", "0"), ("--fps", "1e9"), ("--loop", "1e10"),
                          ("--loop", "10000000000"), ("--loop", "-1"), ("--frames", "0")]:
        cases.append(Case("outputs", f"turntable {option} {value}",
                          ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes", "-o", "t.gif",
                           option, value] + FAST, refused_or_usage))
    for command, out in [(render_argv("--tf", "spikes", out="big.npy", fast=False) +
                          ["--size", "64", "64", "--slices", "8"], "big.npy"),
                         (render_argv("--tf", "spikes", out="big.png", fast=False) +
                          ["--size", "128", "128", "--slices", "8"], "big.png"),
                         (["slicer", "turntable", "synthetic:marschner_lobb", "--tf", "spikes", "-o",
                           "t.gif", "--frames", "6", "--size", "160", "160", "--slices", "8"], "t.gif"),
                         (["slicer", "demo", "-o", "d.png", "--size", "64", "--slices", "8"], "d.png")]:
        cases.append(Case("outputs", f"full disk {command[1]} {out}", command[1:], late_write_error,
                          prefix=["-c", FULL_DISK], outputs=(out,)))
    return cases


def late_write_error(case, rc, stderr, folder, new):
    """A write that fails after the work (file-size limit): one sentence naming the file, no file."""
    lines = _lines(stderr)
    if rc != 2 or not lines or "cannot write output file" not in lines[-1]:
        return f"exit {rc}: {stderr.strip()[-300:]!r}"
    if new:
        return f"left {new}"
    return None


# -- kills and races --------------------------------------------------------------------------------
SLOW_RENDER = ["slicer", "render", "synthetic:marschner_lobb", "--tf", "spikes", "--size", "768", "768",
               "--slices", "3000", "-o", "out.png"]
SLOW_TURNTABLE = ["slicer", "turntable", "synthetic:phantom", "--tf", "spikes", "--size", "256", "256",
                  "--frames", "120", "-o", "t.gif"]
SLOW_BAKE = ["preint", "bake", "spikes", "-o", "t.npy", "--size", "512", "--length-range", "0.01", "1",
             "--num-lengths", "64"]


def kill_case(argv, sig, delay):
    def run(case, folder):
        before = set(os.listdir(folder))
        env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="ignore")
        proc = subprocess.Popen([sys.executable, "-m"] + argv, cwd=folder, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        finished = proc.poll() is not None
        if not finished:
            proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            return "did not stop within 120 s of the signal"
        new = sorted(set(os.listdir(folder)) - before)
        if "Traceback" in err:
            return "traceback: " + err.strip().splitlines()[-1][:200]
        if finished or proc.returncode == 0:
            case.note = "finished before the signal"
            # It finished first: then the output must be complete.
            return None if proc.returncode == 0 and all(_readable(folder / n) is None for n in new
                                                         if not n.endswith(".json")) \
                else f"finished with exit {proc.returncode} before the signal"
        if sig == signal.SIGINT and proc.returncode != 130:
            return f"SIGINT gave exit {proc.returncode}, not 130: {err.strip()[-200:]!r}"
        if sig == signal.SIGINT and not _lines(err)[-1:] or \
                sig == signal.SIGINT and "interrupted" not in _lines(err)[-1]:
            return f"SIGINT message: {err.strip()[-200:]!r}"
        if new and _complete(folder, new):
            # The signal came after the last output was in place (a table's data file and its
            # sidecar), while the process was winding down: outputs, not debris.
            case.note = "killed after its outputs were complete"
            return None
        if new:
            return f"debris after {signal.Signals(sig).name}: {new}"
        return None
    return run


def _complete(folder, names):
    """True when ``names`` are whole outputs: each reads back, a table's sidecar beside its data
    file and the pair loads (preint.table.PreintTable.load checks the data file's digest)."""
    data = [n for n in names if not n.endswith(".json")]
    if not data or any(_readable(folder / n) is not None for n in data):
        return False
    if any(n.endswith(".json") and n[:-5] not in data for n in names):
        return False                        # a sidecar whose data file never came
    from preint.table import PreintTable  # deferred: Numba (the table kernels)
    for n in data:
        if n + ".json" in names:
            try:
                PreintTable.load(folder / n)
            except Exception:               # digest or shape mismatch: a half-written pair
                return False
    return True


def kill_cases(rng, count):
    cases = []
    for k in range(count):
        argv = (SLOW_RENDER, SLOW_TURNTABLE, SLOW_BAKE)[k % 3]
        sig = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)[(k // 3) % 3]
        # Signals while the work runs: the bake takes about 2 s here (render 26 s, turntable 9 s).
        delay = float(rng.uniform(0.5, 2.0) if argv is SLOW_BAKE else rng.uniform(1.0, 6.0))
        cases.append(Case("kills", f"{argv[1]} {signal.Signals(sig).name} after {delay:.1f} s", argv,
                          run=kill_case(argv, sig, delay)))
    return cases


def race_case(argv, out, force):
    def run(case, folder):
        env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="ignore")
        cmd = [sys.executable, "-m"] + argv + (["--force"] if force else [])
        procs = [subprocess.Popen(cmd, cwd=folder, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True) for _ in range(2)]
        results = [(p.wait(timeout=240), p.stderr.read()) for p in procs]
        codes = sorted(rc for rc, _ in results)
        if any("Traceback" in err for _, err in results):
            return "traceback in a racing writer"
        if force and codes != [0, 0]:
            return f"with --force both should succeed, got {codes}"
        if not force and codes != [0, 2]:
            return f"exactly one writer must create the new file, got exit codes {codes}"
        loser = [err for rc, err in results if rc == 2]
        # "already exists" (the winner's file was there first) or "was created by someone
        # else while this one was being written" (both started before either file existed).
        if loser and "already exists" not in loser[0] and "created by someone else" not in loser[0]:
            return f"the loser's message: {loser[0].strip()[-200:]!r}"
        if sorted(os.listdir(folder)) != sorted([out] + ([out + ".json"] if out.endswith(".npy") else [])):
            return f"folder holds {sorted(os.listdir(folder))}"
        return _readable(folder / out)
    return run


def race_cases(count):
    cases = []
    for k in range(count):
        force = k % 4 == 3
        argv, out = ((render_argv("--tf", "spikes"), "out.png") if k % 2 == 0 else
                     (["preint", "bake", "ramp", "-o", "t.npz", "--size", "64", "--length", "1"], "t.npz"))
        cases.append(Case("races", f"two writers {argv[1]} #{k}{' --force' if force else ''}", argv,
                          run=race_case(argv, out, force)))
    return cases


# -- GL and memory limits ---------------------------------------------------------------------------
def big_volume(shape_zyx, dtype="uint8"):
    def make(folder):
        path = folder / "big.npy"
        arr = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape_zyx)
        arr[::64, ::64, ::64] = 1
        arr.flush()
        del arr
    return make


def limit_case(name, argv, expect, setup=None, outputs=()):
    def run(case, folder):
        if setup is not None:
            setup(folder)
        try:
            return run_cli(case, folder)
        finally:
            for big in ("big.npy", "big.npz"):     # GiB-sized inputs: gone before the next case
                (folder / big).unlink(missing_ok=True)
    return Case("limits", name, argv, expect=expect, outputs=outputs, run=run, timeout=600)


def limit_cases(light):
    t = ["--tf", "spikes", "--size", "16", "16", "--slices", "8"]
    cases = [
        limit_case("table 1024^2 x 113", render_argv(*t, "--table-size", "1024", "--length-samples", "113",
                                                     fast=False), "refused"),
        limit_case("table 2048^2 x 32", render_argv(*t, "--table-size", "2048", fast=False), "refused"),
        limit_case("--table-size 4096", render_argv(*t, "--table-size", "4096", fast=False), "refused"),
        limit_case("--length-samples 2049", render_argv(*t, "--length-samples", "2049", fast=False), "refused"),
        limit_case("riemann --table-size 16385", render_argv(*t, "--method", "riemann", "--table-size",
                                                             "16385", fast=False), "refused"),
        limit_case("image 16384^2", render_argv("--tf", "spikes", "--size", "16384", "16384", "--slices",
                                                "4", fast=False), "refused"),
        limit_case("image 100000 x 8", render_argv("--tf", "spikes", "--size", "100000", "8", fast=False),
                   "refused"),
        limit_case("--table-size 100000", render_argv(*t, "--table-size", "100000", fast=False), "refused"),
        limit_case("--slices 10000000", render_argv("--tf", "spikes", "--slices", "10000000", fast=False),
                   "refused"),
        limit_case("--rate 1e9", render_argv("--tf", "spikes", "--rate", "1e9", fast=False), "refused"),
    ]
    if light:
        return cases
    from preint.table import bake  # deferred: Numba (the table kernels)

    def baked_4096(folder):
        bake(load_tf("ramp"), size=4096, length=0.05).save(folder / "big.npz")

    cases += [
        limit_case("baked 4096^2 table via --table", render_argv("--table", "big.npz", "--size", "16", "16",
                                                                 "--slices", "40", fast=False),
                   "refused", baked_4096),
        limit_case("volume 1024^2 x 920 uint8", ["slicer", "render", "big.npy", *t, "-o", "out.png"],
                   "refused", big_volume((920, 1024, 1024))),
        limit_case("volume 1024^3 uint8", ["slicer", "render", "big.npy", *t, "-o", "out.png"], "refused",
                   big_volume((1024, 1024, 1024))),
        limit_case("gradient 620x620x420 (shading)", ["slicer", "render", "big.npy", *t, "--shading", "-o",
                                                      "out.png"], "refused", big_volume((420, 620, 620))),
        limit_case("image 8192^2 PNG", ["render", "synthetic:marschner_lobb", "--tf", "spikes", "--size",
                                        "8192", "8192", "--slices", "4", "--table-size", "32", "-o", "out.png"],
                   rss_bounded(3.6 * 2 ** 30), outputs=("out.png",)),
    ]
    cases[-1].prefix = ["-c", PEAK_RSS]
    return cases


PEAK_RSS = ("import atexit, resource, runpy, sys; atexit.register(lambda: print('peak-rss-kib', "
            "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)); "
            "sys.argv = ['slicer'] + sys.argv[1:]; runpy.run_module('slicer', run_name='__main__')")


def rss_bounded(limit):
    """Exit 0 with a readable output and the peak resident size under ``limit`` bytes."""
    def judge(case, rc, stderr, folder, new):
        if rc != 0:
            return f"exit {rc}: {stderr.strip()[-300:]!r}"
        found = re.search(r"peak-rss-kib (\d+)", stderr)
        if not found:
            return "no peak resident size reported"
        peak = int(found.group(1)) * 1024
        case.note = f"peak RSS {peak / 2 ** 30:.2f} GiB"
        if peak > limit:
            return f"peak RSS {peak / 2 ** 30:.2f} GiB over {limit / 2 ** 30:.1f} GiB"
        return _readable(folder / case.outputs[0])
    return judge


# -- API calls ----------------------------------------------------------------------------------------
def api_calls():
    """(name, call) pairs of public functions with bad arguments: each must raise InputError."""
    from preint.table import PreintTable, bake  # deferred: Numba (the table kernels)

    vol, cam = marschner_lobb(9), Camera.fit((2, 2, 2), width=8, height=8)
    table = bake(load_tf("ramp"), size=8, length_range=(0.1, 1), num_lengths=4)
    r = lambda **kw: render(vol, cam, "ramp", **kw)      # noqa: E731
    calls = [
        ("Camera.fit width=0", lambda: Camera.fit((1, 1, 1), width=0)),
        ("Camera.fit fov=0", lambda: Camera.fit((1, 1, 1), fov=0, projection="perspective")),
        ("Camera.fit fov=180", lambda: Camera.fit((1, 1, 1), fov=180, projection="perspective")),
        ("Camera.fit zoom=0", lambda: Camera.fit((1, 1, 1), zoom=0)),
        ("Camera.fit zoom='x'", lambda: Camera.fit((1, 1, 1), zoom="x")),
        ("Camera.fit extent str", lambda: Camera.fit("abc")),
        ("Camera.fit extent nan", lambda: Camera.fit((np.nan, 1, 1))),
        ("Camera.fit unknown", lambda: Camera.fit((1, 1, 1), wdth=3)),
        ("Camera width str", lambda: Camera(width="a")),
        ("Camera width 1.5", lambda: Camera(width=1.5)),
        ("Camera azimuth None", lambda: Camera(azimuth=None)),
        ("Camera distance 0", lambda: Camera(distance=0)),
        ("Camera projection", lambda: Camera(projection="fisheye")),
        ("Camera target 2", lambda: Camera(target=(1, 2))),
        ("render volume=ndarray", lambda: render(np.zeros((4, 4, 4)), cam, "ramp")),
        ("render camera str", lambda: render(vol, "camera", "ramp")),
        ("render tf int", lambda: render(vol, cam, 3)),
        ("render tf unknown preset", lambda: render(vol, cam, "no-such-preset")),
        ("render table=ndarray", lambda: render(vol, cam, None, table=np.zeros((2, 4, 4, 4)))),
        ("render table + other tf", lambda: render(vol, cam, "spikes", table=table)),
        ("render slices 0", lambda: r(slices=0)), ("render slices 1e7", lambda: r(slices=10 ** 7)),
        ("render slices str", lambda: r(slices="8")), ("render rate 1e9", lambda: r(rate=1e9)),
        ("render rate nan", lambda: r(rate=float("nan"))), ("render table_size 1", lambda: r(table_size=1)),
        ("render table_size 1e5", lambda: r(table_size=100000)),
        ("render length_samples 1e9", lambda: r(length_samples=10 ** 9)),
        ("render method", lambda: r(method="mc")), ("render slicing", lambda: r(slicing="1d")),
        ("render compositing", lambda: r(compositing="add")), ("render unknown", lambda: r(slyces=3)),
        ("render jitter str", lambda: r(jitter="yes")), ("render seed -1", lambda: r(seed=-1)),
        ("render lighting str", lambda: r(lighting="on")),
        ("render lighting + mip", lambda: r(lighting=Lighting(), compositing="mip")),
        ("render scalar_range bad", lambda: r(scalar_range=(1, 0))),
        ("render scalar_range str", lambda: r(scalar_range="all")),
        ("render target_format", lambda: render(vol, cam, "ramp", target_format="f8")),
        ("Renderer keywords", lambda: Renderer().render(vol, cam, "ramp", slices=3)),
        ("Renderer sampling dict", lambda: Renderer().render(vol, cam, "ramp", {"slices": 3})),
        ("Volume data None", lambda: Volume(None)), ("Volume 2D", lambda: Volume(np.zeros((4, 4)))),
        ("Volume spacing 0", lambda: Volume(np.zeros((4, 4, 4)), spacing=(0, 1, 1))),
        ("Volume spacing 1e300", lambda: Volume(np.zeros((4, 4, 4)), spacing=(1e300, 1, 1))),
        ("Volume spacing str", lambda: Volume(np.zeros((4, 4, 4)), spacing="1 1 1")),
        ("Volume complex", lambda: Volume(np.zeros((4, 4, 4), complex))),
        ("Volume nan", lambda: Volume(np.full((4, 4, 4), np.nan))),
        ("Volume.downsample 0", lambda: vol.downsample(0)),
        ("load_volume None", lambda: slicer.load_volume(None)),
        ("load_volume missing", lambda: slicer.load_volume("/nonexistent.npy")),
        ("load_volume folder", lambda: slicer.load_volume("/proc/self")),
        ("load_tf None", lambda: load_tf(None)), ("load_tf 3", lambda: load_tf(3)),
        ("load_tf missing", lambda: load_tf("/nonexistent.json")),
        ("TransferFunction nan", lambda: TransferFunction([0, 1], [[0, 0, 0], [1, 1, 1]], [np.nan, 1])),
        ("TransferFunction negative", lambda: TransferFunction([0, 1], [[0, 0, 0], [1, 1, 1]], [-1, 1])),
        ("TransferFunction unsorted", lambda: TransferFunction([1, 0], [[0, 0, 0], [1, 1, 1]], [1, 1])),
        ("PreintTable nan", lambda: PreintTable(np.full((1, 4, 4, 4), np.nan), [1.0], (0, 1))),
        ("PreintTable negative", lambda: PreintTable(-np.ones((1, 4, 4, 4)), [1.0], (0, 1))),
        ("PreintTable 255", lambda: PreintTable(np.full((1, 4, 4, 4), 200.0), [1.0], (0, 1))),
        ("Lighting negative", lambda: Lighting(ambient=-1)),
        ("Lighting light", lambda: Lighting(light="sideways")),
        ("Sampling bool slices", lambda: Sampling(slices=True)),
        ("Classification tf list", lambda: Classification(tf=[1, 2])),
        ("save_image suffix", lambda: slicer.io.image.save_image("/tmp/x.jpg", np.zeros((2, 2, 4)))),
        ("save_animation fps", lambda: slicer.io.image.save_animation("/tmp/x.gif", [np.zeros((2, 2, 4))],
                                                                  fps=1e-9)),
        ("save_animation loop", lambda: slicer.io.image.save_animation("/tmp/x.gif", [np.zeros((2, 2, 4))],
                                                                   loop=10 ** 10)),
        ("save_png nan", lambda: slicer.io.image.save_png("/tmp/x.png", np.full((2, 2, 4), np.nan))),
    ]
    return calls


def api_case(name, call):
    def run(folder):
        try:
            call()
        except InputError as exc:
            text = str(exc)
            if not text.strip() or EMPTY_REASON.search(text) or "\n" in text.strip():
                return f"InputError without one clear sentence: {text!r}"
            return None
        except Exception as exc:
            return f"{type(exc).__name__}: {str(exc)[:200]}"
        return "accepted a bad argument"
    return Case("api", name, call=run)


# -- leaks and threads ------------------------------------------------------------------------------------
def _rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def leak_cases():
    def dropped(count, own_context):
        def run(folder):
            # deferred: moderngl, for this case's own context
            from slicer.gl.context import create_context

            vol, cam = marschner_lobb(17), Camera.fit((2, 2, 2), width=32, height=32)
            # A 256^2 x 32 table: 32 MiB each (table_size="auto" would bake spikes at 1024^2 x 8,
            # 128 MiB, and one such table kept by the allocator would pass the 100 MiB bound).
            cls = Classification(tf="spikes", table_size=256)
            ctx = None if own_context else create_context()
            try:
                keep = Renderer(ctx=ctx)
                keep.render(vol, cam, cls, Sampling(slices=8))
                start = _rss()
                for _ in range(count):
                    Renderer(ctx=ctx).render(vol, cam, cls, Sampling(slices=8))
                keep.render(vol, cam, cls, Sampling(slices=8))
                grown = (_rss() - start) / 2 ** 20
                keep.release()
            finally:
                if ctx is not None:
                    ctx.release()
            return None if grown < 100 else f"{grown:.0f} MiB more after {count} dropped renderers"
        return run

    def other_thread(folder):
        r, errors = Renderer(), []

        def work():
            try:
                r.render(marschner_lobb(9), Camera.fit((2, 2, 2), width=8, height=8), "ramp", Sampling(slices=4))
                errors.append("rendered on another thread")
            except InputError as exc:
                errors.append(None if "one Renderer per thread" in str(exc) else str(exc))
            except Exception as exc:
                errors.append(f"{type(exc).__name__}: {exc}")
        worker = threading.Thread(target=work)
        worker.start()
        worker.join()
        r.release()
        return errors[0]

    def per_thread(folder):
        results = []

        def work():
            with Renderer() as r:
                img = r.render(marschner_lobb(9), Camera.fit((2, 2, 2), width=8, height=8), "ramp",
                               Sampling(slices=4)).image
                results.append(float(img[..., 3].max()))
        workers = [threading.Thread(target=work) for _ in range(3)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        return None if len(results) == 3 and min(results) > 0 and len(set(results)) == 1 else \
            f"per-thread renderers gave {results}"

    return [Case("leaks", "100 dropped renderers, shared context", call=dropped(100, False)),
            Case("leaks", "30 dropped renderers, own contexts", call=dropped(30, True)),
            Case("leaks", "renderer used from another thread", call=other_thread),
            Case("leaks", "one renderer per thread", call=per_thread)]


# -- main ----------------------------------------------------------------------------------------------------
KINDS = ("readers", "tfs", "tables", "options", "outputs", "kills", "races", "limits", "api", "leaks")


def all_cases(args):
    rng = np.random.default_rng(args.seed)
    n = 4 if args.quick else 1
    make = {
        "readers": lambda: reader_cases(rng, 16 // n), "tfs": lambda: tf_cases(rng, 12 // n),
        "tables": lambda: table_cases(rng, 12 // n), "options": option_cases, "outputs": output_cases,
        "kills": lambda: kill_cases(rng, 18 // n), "races": lambda: race_cases(12 // n),
        "limits": lambda: limit_cases(args.light or args.quick),
        "api": lambda: [api_case(name, call) for name, call in api_calls()], "leaks": leak_cases,
    }
    return [case for kind in args.only for case in make[kind]()]


def build_parser():
    p = argparse.ArgumentParser(prog="python3 -m benchmarks.fuzz", description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=2, help="CLI cases run at once (default: 2)")
    p.add_argument("--seed", type=int, default=10, help="seed of the damage (default: 10)")
    p.add_argument("--quick", action="store_true", help="a quarter of the random cases, no >1 GiB cases")
    p.add_argument("--light", action="store_true", help="skip the cases that allocate over 1 GiB")
    p.add_argument("--only", type=lambda t: t.split(","), default=list(KINDS),
                   help=f"comma-separated kinds (default: all of {','.join(KINDS)})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON results (default: %(default)s)")
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    bad = set(args.only) - set(KINDS)
    if bad:
        print(f"fuzz: unknown kind(s) {', '.join(sorted(bad))}; choose from {', '.join(KINDS)}", file=sys.stderr)
        return 2
    cases = all_cases(args)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="slicer-fuzz-") as tmp:
        folders = [Path(tmp) / f"case{k:04d}" for k in range(len(cases))]
        inline = [k for k, c in enumerate(cases) if c.call is not None]       # api/leaks: this process
        serial = [k for k, c in enumerate(cases) if c.kind in ("kills", "races", "limits")]
        parallel = [k for k in range(len(cases)) if k not in inline and k not in serial]
        reasons = [None] * len(cases)
        done = [0]

        def one(k):
            reasons[k] = run_case(cases[k], folders[k])
            done[0] += 1
            if done[0] % 25 == 0:
                print(f"fuzz: {done[0]}/{len(cases)} cases", file=sys.stderr, flush=True)
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            list(pool.map(one, parallel))
        for k in serial + inline:
            one(k)
    seconds = time.perf_counter() - t0
    return report(cases, reasons, seconds, args)


def report(cases, reasons, seconds, args):
    kinds = {}
    for case, reason in zip(cases, reasons):
        tried, kept = kinds.get(case.kind, (0, 0))
        kinds[case.kind] = (tried + 1, kept + (reason is None))
    broken = [(c, r) for c, r in zip(cases, reasons) if r is not None]
    cli = [(c, r) for c, r in zip(cases, reasons) if c.call is None]
    api = [(c, r) for c, r in zip(cases, reasons) if c.call is not None]
    print(f"fuzz: {len(cases)} cases in {seconds:.0f} s, {len(cases) - len(broken)} as promised "
          f"(CLI {sum(r is None for _, r in cli)}/{len(cli)}, API {sum(r is None for _, r in api)}/{len(api)})")
    for kind, (tried, kept) in kinds.items():
        print(f"  {kind:8s} {kept:4d}/{tried:<4d} as promised")
    for case, reason in broken:
        print(f"  BROKEN {case.kind}: {case.name}: {reason}")
    for case in cases:
        if case.note:
            print(f"  note {case.kind}: {case.name}: {case.note}")
    doc = {"command": "python3 -m benchmarks.fuzz " + " ".join(sys.argv[1:]), "seed": args.seed,
           "seconds": round(seconds, 1), "tried": len(cases), "as_promised": len(cases) - len(broken),
           "cli": [len(cli), sum(r is None for _, r in cli)], "api": [len(api), sum(r is None for _, r in api)],
           "kinds": {k: {"tried": t, "as_promised": p} for k, (t, p) in kinds.items()},
           "broken": [{"kind": c.kind, "case": c.name, "reason": r} for c, r in broken],
           "notes": {c.name: c.note for c in cases if c.note}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0 if not broken else 1


if __name__ == "__main__":
    sys.exit(main())
