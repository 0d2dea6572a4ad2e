"""The ``slicer`` command line on real files: render, turntable, demo, info and bad input."""
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from slicer.io import image
from slicer.app.cli import build_parser, main

COLOR = (0.8, 0.4, 0.2)
TAU = 0.1           # extinction per world unit
BACKGROUND = (0.1, 0.2, 0.3)
N = 9               # nodes per axis, spacing 1: the box is 8 world units deep


def srgb8(x):
    x = min(max(x, 0.0), 1.0)
    return 255 * (12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055)


@pytest.fixture
def scene(tmp_path):
    """A constant volume (.npy, spacing 1) and a constant-TF file, written in tmp_path."""
    vol = tmp_path / "const.npy"
    np.save(vol, np.full((N, N, N), 0.5, dtype=np.float32))
    tf = tmp_path / "const.json"
    tf.write_text(json.dumps({
        "format": "preint-tf", "version": 1, "name": "const", "domain": [0, 1],
        "points": [{"s": 0.0, "color": list(COLOR), "extinction": TAU},
                   {"s": 1.0, "color": list(COLOR), "extinction": TAU}]}))
    return vol, tf


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("method,slicing", [("preint", "3d"), ("riemann", "3d"), ("preint", "2d"),
                                            ("riemann", "2d")])
def test_render_constant_volume_png(scene, tmp_path, capsys, method, slicing):
    vol, tf = scene
    out = tmp_path / "out.png"
    code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 40, 32, "--method", method,
                        "--slicing", slicing, "--background", *BACKGROUND], capsys)
    assert code == 0, err
    with Image.open(out) as im:
        assert im.size == (40, 32) and im.mode == "RGB"
        px = np.asarray(im).astype(float)
    # Centre rays cross the whole depth L = 8: alpha = 1 - exp(-tau L), colour c alpha.
    alpha = 1 - math.exp(-TAU * (N - 1))
    expect = [srgb8(c * alpha + (1 - alpha) * b) for c, b in zip(COLOR, BACKGROUND)]
    centre = px[14:18, 18:22].reshape(-1, 3)
    assert np.all(np.abs(centre - expect) <= 1.0), (centre[0], expect)
    # Corners lie outside the box (the view fits the bounding sphere): pure background.
    np.testing.assert_array_equal(px[0, 0], [round(srgb8(b)) for b in BACKGROUND])
    assert "range    [0, 1] from transfer-function domain" in err
    assert "wrote" in err and "time" in err


def test_render_npy_and_options(scene, tmp_path, capsys):
    vol, tf = scene
    out = tmp_path / "out.npy"
    code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 24, 24, "--slices", 20,
                        "--compositing", "under", "--range", 0, 2, "--table-size", 64,
                        "--azimuth", 90, "--projection", "perspective", "--fov", 40], capsys)
    assert code == 0, err
    rgba = np.load(out)
    assert rgba.shape == (24, 24, 4) and rgba.dtype == np.float32
    # Seen from +x the depth is still 8 (a cube); perspective centre ray too.
    alpha = 1 - math.exp(-TAU * (N - 1))
    np.testing.assert_allclose(rgba[11:13, 11:13, 3], alpha, atol=2e-3)
    np.testing.assert_allclose(rgba[11:13, 11:13, 0], COLOR[0] * alpha, atol=2e-3)
    assert rgba[0, 0, 3] == 0.0
    assert "from --range" in err
    assert "50% of voxels outside" not in err and "0% of voxels outside" in err


def test_render_transparent_background(scene, tmp_path, capsys):
    vol, tf = scene
    out = tmp_path / "a.png"
    # --zoom 0.8: the box framing fills 95 % of the image, so pull back to leave corners outside.
    code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 16, 16, "--background",
                        "none", "--bit-depth", 16, "--zoom", 0.8], capsys)
    assert code == 0, err
    with Image.open(out) as im:
        assert im.mode.startswith("RGBA") and im.size == (16, 16)
        px = np.asarray(im)
    alpha = 1 - math.exp(-TAU * (N - 1))
    assert abs(int(px[8, 8, 3]) - 255 * alpha) <= 1.5 and px[0, 0, 3] == 0


def test_turntable_gif_and_apng(scene, tmp_path, capsys):
    vol, tf = scene
    for name in ("spin.gif", "spin.png"):
        out = tmp_path / name
        code, _, err = run(["turntable", vol, "--tf", tf, "-o", out, "--frames", 5, "--fps", 10,
                            "--size", 20, 16, "--elevation", 30], capsys)
        assert code == 0, err
        with Image.open(out) as im:
            assert im.n_frames == 5 and im.size == (20, 16)
            assert im.info["duration"] == pytest.approx(100, abs=1)
            first = np.asarray(im.convert("RGB")).astype(int)
            im.seek(1)
            second = np.asarray(im.convert("RGB")).astype(int)
        # The tilted cube turns by 72 degrees between frames: its silhouette moves.
        assert np.abs(first - second).max() > 20
        assert "5 frames" in err


def test_demo_side_by_side(tmp_path, capsys):
    out = tmp_path / "demo.png"
    code, _, err = run(["demo", "-o", out, "--size", 96], capsys)
    assert code == 0, err
    with Image.open(out) as im:
        px = np.asarray(im.convert("RGB")).astype(float)
    from slicer.app.demo import GAP, LABEL_HEIGHT

    assert px.shape == (LABEL_HEIGHT + 96, 3 * 96 + 2 * GAP, 3)
    panels = [px[LABEL_HEIGHT:, k * (96 + GAP):k * (96 + GAP) + 96] for k in range(3)]
    riemann, preint, reference = panels
    assert all(p.std() > 5 for p in panels)  # each panel shows something
    # Labels are drawn: light text pixels in the strip above each panel.
    assert all((px[:LABEL_HEIGHT, k * (96 + GAP):k * (96 + GAP) + 96] > 150).sum() > 20
               for k in range(3))
    err_riemann = np.abs(riemann - reference).mean()
    err_preint = np.abs(preint - reference).mean()
    assert err_riemann > 1.0  # the two methods differ visibly at the same slice count
    assert err_preint < 0.5 * err_riemann, (err_preint, err_riemann)
    assert "Riemann sum" in err and "pre-integrated" in err


def test_info(capsys, scene):
    vol, tf = scene
    code, out, err = run(["info", vol, "--tf", tf], capsys)
    assert code == 0, err
    assert "9 x 9 x 9" in out and "float32" in out and "domain [0, 1]" in out
    code, out, err = run(["info"], capsys)
    assert code == 0 and "OpenGL" in out


BAD = [
    (["render", "missing.npy", "--tf", "grey", "-o", "{out}"], "missing.npy"),
    (["render", "{vol}", "--tf", "no-such-preset", "-o", "{out}"], "no-such-preset"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--range", "3", "1"], "--range"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--range", "lots"], "--range"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--background", "#12"], "background"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{dir}/nope/out.png"], "does not exist"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{dir}/out.jpg"], ".png or .npy"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--table", "{dir}/t.npz"], "table"),
    (["turntable", "{vol}", "--tf", "{tf}", "-o", "{dir}/s.gif", "--background", "none"], "GIF"),
    (["view", "--tf", "grey"], "VOLUME"),
    (["render", "synthetic:torus", "--tf", "grey", "-o", "{out}"], "synthetic"),
    # A crop bound or clip plane that cuts away the whole volume would give an empty image.
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--crop", "20", "30", "0", "8", "0", "8"],
     "--crop X0=20 (voxel units) leaves nothing of volume 'const' (voxel x runs 0 .. 8)"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--crop", "0", "8", "0", "8", "-5", "-4.5",
      "--crop-units", "world"], "--crop Z1=-4.5 (world units) leaves nothing"),
    (["turntable", "{vol}", "--tf", "{tf}", "-o", "{dir}/t.gif", "--clip", "0", "1", "0", "4.5"],
     "--clip (0, 1, 0, 4.5) keeps nothing of volume 'const' (world (-4, -4, -4) to (4, 4, 4))"),
    (["render", "synthetic:phantom", "--tf", "grey", "-o", "{out}", "--channel", "1"], "--channel"),
    (["render", "synthetic:ct_head", "--tf", "grey", "-o", "{out}", "--series", "1.2", "--time",
      "0"], "--series, --time select data inside"),
    # Over/under need a TF (mip, minip and xray do not): a missing --tf is one clear line.
    (["render", "{vol}", "-o", "{out}"], "needs --tf"),
    (["turntable", "{vol}", "-o", "{dir}/t.gif", "--compositing", "under"], "needs --tf"),
    (["render", "{vol}", "-o", "{out}", "--compositing", "mip", "--window", "10"], "--level"),
    (["render", "{vol}", "--tf", "{tf}", "-o", "{out}", "--window", "10", "--level", "0"],
     "mip, minip and xray"),
    (["render", "{vol}", "-o", "{out}", "--compositing", "xray", "--window", "10", "--level", "0",
      "--range", "0", "1"], "give one of them"),
]


def test_time_point_of_a_4d_nifti(scene, tmp_path, capsys):
    """--time picks one volume of a 4D NIfTI; the render equals that of the volume alone."""
    nib = pytest.importorskip("nibabel")
    _, tf = scene
    ramp = np.linspace(0.0, 1.0, N * N * N, dtype=np.float32).reshape(N, N, N)
    series = np.stack([ramp, 1.0 - ramp], -1)                  # [x, y, z, t]
    nib.save(nib.Nifti1Image(series, np.eye(4)), str(tmp_path / "s.nii"))
    nib.save(nib.Nifti1Image(series[..., 1], np.eye(4)), str(tmp_path / "one.nii"))
    fast = ["--size", "12", "12", "--slices", "6", "--tf", tf]
    code, _, err = run(["render", tmp_path / "s.nii", "-o", tmp_path / "a.npy", "--time", "1", *fast],
                       capsys)
    assert code == 0, err
    code, _, err = run(["render", tmp_path / "one.nii", "-o", tmp_path / "b.npy", *fast], capsys)
    assert code == 0, err
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))
    code, _, err = run(["render", tmp_path / "s.nii", "-o", tmp_path / "c.npy", *fast], capsys)
    assert code == 2 and err.strip().count("\n") == 0 and "--time / time= from 0..1" in err
    assert not (tmp_path / "c.npy").exists()
    code, out, err = run(["info", tmp_path / "s.nii", "--time", "1"], capsys)
    assert code == 0 and "block    time 1 of 2\n" in out, err


@pytest.mark.parametrize("argv", [["slicer", "info", "synthetic:marschner_lobb"],
                                  ["preint", "presets"]])
def test_closed_stdout_is_not_a_traceback(argv):
    """`slicer info x | head -1`: the reader goes away; exit 141 (as SIGPIPE), nothing on stderr."""
    proc = subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()             # before the interpreter has started: its first print fails
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""


@pytest.mark.parametrize("argv,needle", BAD)
def test_bad_input_exit_2_one_line_no_file(scene, tmp_path, capsys, argv, needle):
    vol, tf = scene
    fill = dict(vol=vol, tf=tf, out=tmp_path / "out.png", dir=tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run([a.format(**fill) for a in argv], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_existing_output_not_overwritten(scene, tmp_path, capsys):
    vol, tf = scene
    out = tmp_path / "out.png"
    out.write_bytes(b"keep")
    code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 8, 8], capsys)
    assert code == 2 and "--force" in err and out.read_bytes() == b"keep"
    code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 8, 8, "--force"], capsys)
    assert code == 0 and out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv", [["render"],
                                  ["render", "v", "--tf", "g", "-o", "x.png", "--method", "ray"],
                                  ["render", "v", "--tf", "g", "-o", "x.png", "--slices", "0"],
                                  ["render", "v", "--tf", "g", "-o", "x.png", "--slices", "4",
                                   "--rate", "2"],
                                  ["render", "v", "--tf", "g", "-o", "x.png", "--fov", "180"]])
def test_argparse_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_help_explains_units():
    text = build_parser().format_help()
    for phrase in ("world units", "per world unit", "degrees", "+z", "+y up"):
        assert phrase in text


def test_installed_entry_point(scene, tmp_path):
    exe = shutil.which("slicer")
    assert exe, "the `slicer` console script is missing; run `python3 -m pip install -e .`"
    vol, tf = scene
    out = tmp_path / "e.png"
    done = subprocess.run([exe, "render", str(vol), "--tf", str(tf), "-o", str(out), "--size", "8",
                           "8"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert out.is_file()
    bad = subprocess.run([exe, "render", str(vol), "--tf", str(tf), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "Traceback" not in bad.stderr
    module = subprocess.run([sys.executable, "-m", "slicer", "--help"], capture_output=True,
                            text=True, timeout=60)
    assert module.returncode == 0 and "turntable" in module.stdout


def test_render_with_baked_table(scene, tmp_path, capsys):
    from preint.table import bake
    from preint.tfio import load_tf

    vol, tf = scene
    table = tmp_path / "t.npz"
    bake(load_tf(str(tf)), size=32, length_range=(0.05, 1.5), num_lengths=8).save(table)
    out = tmp_path / "out.npy"
    code, _, err = run(["render", vol, "--tf", tf, "--table", table, "-o", out, "--size", 16, 16],
                       capsys)
    assert code == 0, err
    rgba = np.load(out)
    alpha = 1 - math.exp(-TAU * (N - 1))
    np.testing.assert_allclose(rgba[7:9, 7:9, 3], alpha, atol=2e-3)
    assert f"from {table}" in err and "32x32 x 8 lengths 0.05..1.5" in err


def test_split_option(scene, tmp_path, capsys):
    """--split nodes (default) and none both integrate the constant volume; the summary says which."""
    vol, tf = scene
    alpha = 1 - math.exp(-TAU * (N - 1))
    for split in ("nodes", "none"):
        out = tmp_path / f"{split}.npy"
        code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 24, 24, "--azimuth", 30,
                            "--elevation", 20, "--split", split], capsys)
        assert code == 0, err
        rgba = np.load(out)
        # Along the centre ray at this view the chord is longer than N - 1: alpha at least that.
        assert rgba[12, 12, 3] >= alpha - 1e-4
        assert ("slabs split at node planes" in err) == (split == "nodes")
    np.testing.assert_allclose(np.load(tmp_path / "nodes.npy"), np.load(tmp_path / "none.npy"),
                               atol=1e-4)     # constant scalar: the pieces change nothing
    with pytest.raises(SystemExit) as exc:
        main(["render", str(vol), "--tf", str(tf), "-o", str(tmp_path / "x.png"), "--split", "all"])
    assert exc.value.code == 2


def test_filter_option(scene, tmp_path, capsys):
    """--filter cubic/bspline: a constant volume renders as with linear (the B-spline's weights
    sum to 1, the prefilter keeps constants); the summary names the filter; 2D stacks refuse it."""
    vol, tf = scene
    for filt in ("linear", "cubic", "bspline"):
        out = tmp_path / f"{filt}.npy"
        code, _, err = run(["render", vol, "--tf", tf, "-o", out, "--size", 16, 16, "--azimuth", 30,
                            "--filter", filt], capsys)
        assert code == 0, err
        assert (f"{filt} B-spline reconstruction" in err) == (filt != "linear")
    for filt in ("cubic", "bspline"):
        np.testing.assert_allclose(np.load(tmp_path / f"{filt}.npy"), np.load(tmp_path / "linear.npy"),
                                   atol=1e-5)
    code, _, err = run(["render", vol, "--tf", tf, "-o", tmp_path / "x.png", "--filter", "cubic",
                        "--slicing", "2d"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "slicing='3d'" in err
    assert not (tmp_path / "x.png").exists()
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--filter {linear,cubic,bspline}" in text and "interpolating cubic B-spline" in text


def test_adaptive_option(scene, tmp_path, capsys):
    """--adaptive TOL --adaptive-max M with --bricks: a constant volume gives the uniform image
    (every brick a plateau: m = M), the report gives the bricks per m; without --bricks it is refused."""
    vol, tf = scene
    outs = {}
    for name, extra in (("uniform", []), ("adaptive", ["--adaptive", 0.01, "--adaptive-max", 4])):
        outs[name] = tmp_path / f"{name}.npy"
        code, _, err = run(["render", vol, "--tf", tf, "-o", outs[name], "--size", 16, 16, "--azimuth", 30,
                            "--bricks", 4, *extra], capsys)
        assert code == 0, err
        assert ("adaptive spacing, bricks per slab multiple m=4: 8" in err) == (name == "adaptive"), err
    np.testing.assert_allclose(np.load(outs["adaptive"]), np.load(outs["uniform"]), atol=1e-5)
    code, _, err = run(["render", vol, "--tf", tf, "-o", tmp_path / "x.npy", "--adaptive", 0.01], capsys)
    assert code == 2 and "adaptive=0.01 does not combine with bricks=None" in err, err
    code, _, err = run(["render", vol, "--tf", tf, "-o", tmp_path / "x.npy", "--bricks", 4,
                        "--adaptive", 0.01, "--adaptive-max", 3], capsys)
    assert code == 2 and "adaptive_max=3 must be a power of two" in err, err
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    assert "optical depth per segment" in " ".join(capsys.readouterr().out.split())


def test_slabs_per_fragment_option(scene, tmp_path, capsys):
    """--slabs-per-fragment N|auto: auto (default) reports 4 per fragment, 1 draws every plane,
    the images agree to float rounding; a bad value exits 2 and names the option."""
    vol, tf = scene
    outs, reports = {}, {}
    for name in ("auto", "1", "3"):
        outs[name] = tmp_path / f"{name}.npy"
        code, _, err = run(["render", vol, "--tf", tf, "-o", outs[name], "--size", 24, 24, "--azimuth", 30,
                            "--slabs-per-fragment", name], capsys)
        assert code == 0, err
        reports[name] = err
    assert "4 per fragment" in reports["auto"] and "3 per fragment" in reports["3"]
    assert "per fragment" not in reports["1"]
    for name in ("auto", "3"):
        np.testing.assert_allclose(np.load(outs[name]), np.load(outs["1"]), atol=1e-5)
    for bad, words in (("0", "must be >= 1"), ("four", "is not a whole number")):
        with pytest.raises(SystemExit) as e:
            main(["render", str(vol), "--tf", str(tf), "-o", str(tmp_path / "x.npy"), "--slabs-per-fragment", bad])
        err = capsys.readouterr().err
        assert e.value.code == 2 and "--slabs-per-fragment" in err and words in err, err
    code, _, err = run(["render", vol, "--tf", tf, "-o", tmp_path / "x.npy", "--slabs-per-fragment", 17], capsys)
    assert code == 2 and "slabs_per_fragment=17 is over the limit of 16" in err and not (tmp_path / "x.npy").exists()
