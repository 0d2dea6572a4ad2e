"""The `preint` command on real files: bake, show, info, presets, convert, and its error handling."""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from preint import get_preset, load_tf, save_tf
from preint.cli import draw_table, main
from preint.table import PreintTable, bake

N = 32  # small tables keep the suite fast


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_error(code, err, *words):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("preint: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in err


def test_bake_preset_matches_api(tmp_path, capsys):
    out = tmp_path / "spikes.npz"
    code, stdout, _ = run(capsys, "bake", "spikes", "-o", out, "--size", N)
    assert code == 0 and "wrote" in stdout
    t = PreintTable.load(out)
    assert t.rgba.shape == (1, N, N, 4) and t.domain == (0.0, 1.0)
    ref = bake(get_preset("spikes"), size=N, length=1.0)
    np.testing.assert_array_equal(t.rgba, ref.rgba)
    assert t.metadata["tf_source"] == "preset:spikes"
    assert t.metadata["tf_sha256"] == get_preset("spikes").digest()
    a = t.rgba[..., 3]
    assert a.min() >= 0 and a.max() < 1 and a.max() > 0.1


def test_bake_3d_file_tf_with_domain_and_unit_distance(tmp_path, capsys):
    tf_path = tmp_path / "t.1dt"
    tf_path.write_text("3\n0 0 0 0\n1 0.5 0 0.5\n0 0 1 0.75\n")
    out = tmp_path / "t3.npz"
    code, _, _ = run(capsys, "bake", tf_path, "-o", out, "--size", N, "--length-range", 1, 3,
                     "--num-lengths", 3, "--domain", 100, 300, "--unit-distance", 2, "--method", "approx")
    assert code == 0
    t = PreintTable.load(out)
    np.testing.assert_allclose(t.lengths, [1, 2, 3], rtol=0, atol=1e-12)
    assert t.domain == (100.0, 300.0) and t.method == "approx" and t.is_3d
    tf = load_tf(tf_path, domain=(100, 300), unit_distance=2)
    np.testing.assert_array_equal(t.rgba, bake(tf, size=N, length_range=(1, 3), num_lengths=3,
                                               method="approx").rgba)


def test_bake_png16(tmp_path, capsys):
    out = tmp_path / "r.png"
    assert run(capsys, "bake", "ramp", "-o", out, "--size", N, "--bit-depth", 16)[0] == 0
    t = PreintTable.load(out)
    ref = bake(get_preset("ramp"), size=N)
    np.testing.assert_allclose(t.rgba, ref.rgba, rtol=0, atol=1 / 65535)


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "x.npz"
    out.write_bytes(b"precious")
    code, _, err = run(capsys, "bake", "grey", "-o", out, "--size", N)
    assert_clean_error(code, err, "already exists", "--force")
    assert out.read_bytes() == b"precious"
    assert run(capsys, "bake", "grey", "-o", out, "--size", N, "--force")[0] == 0
    assert PreintTable.load(out).size == N


def test_existing_sidecar_refused_before_baking(tmp_path, capsys):
    side = tmp_path / "t.raw.json"
    side.write_text("{}")
    code, _, err = run(capsys, "bake", tmp_path / "missing-tf.json", "-o", tmp_path / "t.raw")
    assert_clean_error(code, err, "t.raw.json", "already exists")  # not the TF's error: nothing was read
    assert side.read_text() == "{}" and sorted(p.name for p in tmp_path.iterdir()) == ["t.raw.json"]


def test_bad_tf_exits_2_without_output(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "preint-tf", "version": 1, "points": [')
    out = tmp_path / "o.npz"
    code, _, err = run(capsys, "bake", bad, "-o", out)
    assert_clean_error(code, err, "bad.json", "not valid JSON")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("argv, words", [
    (["bake", "nope", "-o", "o.npz"], ["'nope' does not exist", "spikes"]),
    (["bake", "grey", "-o", "o.npz", "--num-lengths", "4"], ["--num-lengths needs --length-range"]),
    (["bake", "grey", "-o", "o.npz", "--size", "1"], ["size"]),
    (["bake", "grey", "-o", "o.png", "--length-range", "1", "2", "--num-lengths", "2", "--size", "8"], ["PNG holds only 2D"]),
    (["bake", "grey", "-o", "missing_dir/o.npz"], ["does not exist"]),
    (["bake", "grey", "-o", "o.npz", "--length-range", "1", "2"], ["--length-range needs --num-lengths"]),
    # The output is checked before the TF is read and the table baked.
    (["bake", "nope", "-o", "o.txt"], ["'o.txt'", "unknown table format"]),
    (["show", "missing.npz", "-o", "o.png"], ["missing.npz", "does not exist"]),
    (["info", "missing.npz"], ["missing.npz"]),
    (["convert", "grey", "o.txt"], ["suffix '.txt'"]),
])
def test_bad_input_is_one_line(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, *argv)
    assert_clean_error(code, err, *words)
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.png").exists()


def test_usage_errors_and_help(capsys):
    assert run(capsys, "bake", "spikes")[0] == 2  # -o missing: argparse
    assert run(capsys, "frobnicate")[0] == 2
    code, out, _ = run(capsys, "bake", "--help")
    assert code == 0 and "per world unit" in out and "-ln(1 - alpha)/u" in out


def test_show_2d_and_3d(tmp_path, capsys):
    t2, t3 = tmp_path / "a.npz", tmp_path / "b.npz"
    run(capsys, "bake", "spikes", "-o", t2, "--size", N)
    run(capsys, "bake", "ct-bone", "-o", t3, "--size", N, "--length-range", 1, 50, "--num-lengths", 4)
    for table, extra, size in ((t2, [], (800, 400)), (t3, [], (800, 1200)), (t3, ["--lengths", 3], (800, 400))):
        png = tmp_path / f"{table.stem}{len(extra)}.png"
        assert run(capsys, "show", table, "-o", png, *extra)[0] == 0
        im = np.asarray(Image.open(png).convert("RGB")).astype(float)
        assert Image.open(png).size == size
        assert im.std() > 20 and len(np.unique(im.reshape(-1, 3), axis=0)) > 100
    code, _, err = run(capsys, "show", t3, "-o", tmp_path / "z.png", "--lengths", 4)
    assert_clean_error(code, err, "--lengths index 4", "0..3")
    code, _, err = run(capsys, "show", t2, "-o", tmp_path / "a0.png")
    assert_clean_error(code, err, "already exists")


def test_show_pillow_fallback(tmp_path):
    t = bake(get_preset("spikes"), size=N, length_range=(1, 2), num_lengths=2)
    png = tmp_path / "p.png"
    draw_table(t, [0, 1], png, use_matplotlib=False)
    im = Image.open(png)
    assert im.size == (704, 660)
    a = np.asarray(im.convert("RGB")).astype(float)
    # The colour panel of length 0 (x 60..316, y 34..290) holds the checkerboard: two grey levels.
    panel = a[34:290, 60:316]
    assert panel.std() > 20


def test_info_prints_metadata(tmp_path, capsys):
    t = tmp_path / "a.npz"
    run(capsys, "bake", "mri", "-o", t, "--size", N, "--length", 2.5)
    code, out, _ = run(capsys, "info", t)
    assert code == 0
    for text in ("domain: [0, 255]", f"size n: {N}", "lengths: 1 in world units, 2.5", "method: exact",
                 "axis order: rgba[k, i, j]", "range a: 0 ..", get_preset("mri").digest(), "preset:mri",
                 "per world unit"):
        assert text in out, text


def test_presets_lists_all(capsys):
    code, out, _ = run(capsys, "presets")
    assert code == 0
    for name in ("ct-bone", "mri", "spikes", "ramp", "grey"):
        assert any(line.startswith(name) for line in out.splitlines())


def test_convert_round_trips(tmp_path, capsys):
    own = tmp_path / "s.json"
    assert run(capsys, "convert", "spikes", own)[0] == 0
    assert load_tf(own).digest() == get_preset("spikes").digest()
    pv = tmp_path / "pv.json"
    assert run(capsys, "convert", own, pv, "--to", "paraview")[0] == 0
    assert json.loads(pv.read_text())[0]["Name"] == "spikes"
    np.testing.assert_allclose(load_tf(pv).extinction, get_preset("spikes").extinction, rtol=1e-12, atol=1e-15)
    tf = load_tf("ramp")
    save_tf(tf, tmp_path / "r.csv")
    assert run(capsys, "convert", tmp_path / "r.csv", tmp_path / "r.1dt")[0] == 0
    assert load_tf(tmp_path / "r.1dt").scalars.shape == (3,)
    code, _, err = run(capsys, "convert", "spikes", own)
    assert_clean_error(code, err, "already exists")


def test_installed_entry_point(tmp_path):
    exe = shutil.which("preint")
    assert exe, "the `preint` console script is missing: run `pip install -e .`"
    ok = subprocess.run([exe, "presets"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "spikes" in ok.stdout
    bad = subprocess.run([exe, "bake", str(tmp_path / "none.json"), "-o", str(tmp_path / "o.npz")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    assert "none.json" in bad.stderr and not (tmp_path / "o.npz").exists()


def test_big_bakes_show_progress(tmp_path, capsys, monkeypatch):
    import preint.cli

    monkeypatch.setattr(preint.cli, "PROGRESS_ENTRIES", 2 * 8 * 8)  # a 3-length 8x8 bake counts as big
    code, _, err = run(capsys, "bake", "grey", "-o", tmp_path / "g.npz", "--size", 8,
                       "--length-range", 1, 2, "--num-lengths", 3)
    assert code == 0 and "baking" in err
    code, _, err = run(capsys, "bake", "grey", "-o", tmp_path / "h.npz", "--size", 8)
    assert code == 0 and "baking" not in err


def test_package_reexports():
    import preint

    assert preint.bake is bake and preint.PreintTable is PreintTable
    assert preint.load_tf is load_tf and preint.get_preset is get_preset
    from preint.table import bake_arrays, bake_lit_arrays

    assert preint.bake_arrays is bake_arrays and preint.bake_lit_arrays is bake_lit_arrays
    assert {"bake_arrays", "bake_lit_arrays"} <= set(preint.__all__)


def test_reading_a_tf_does_not_import_numba():
    import sys

    code = ("import sys, preint; preint.load_tf('preset:' + next(iter(preint.list_presets()))); "
            "assert 'numba' not in sys.modules; preint.bake_lit_arrays; assert 'numba' in sys.modules")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0, res.stderr


# ---------------------------------------------------------------- issue 10: options, outputs, Ctrl-C

@pytest.mark.parametrize("lo, hi", [("-1000", "2000"), ("-1e3", "2e3"), ("-.5", "1.5"), ("-1E+3", "-2.5e-1")])
def test_negative_numbers_parse_as_option_values(tmp_path, capsys, lo, hi):
    out = tmp_path / "t.npz"
    code, _, err = run(capsys, "bake", "ramp", "-o", out, "--size", 8, "--domain", lo, hi)
    assert code == 0, err
    assert PreintTable.load(out).domain == (float(lo), float(hi))


def test_negative_values_reach_the_validators(tmp_path, capsys):
    code, _, err = run(capsys, "bake", "ramp", "-o", tmp_path / "t.npz", "--size", 8, "--length", "-1e-2")
    assert_clean_error(code, err, "length")
    code, _, err = run(capsys, "bake", "ramp", "-o", tmp_path / "t.npz", "--unit-distance", "-inf")
    assert_clean_error(code, err, "unit_distance")
    assert list(tmp_path.iterdir()) == []


def test_show_writes_only_what_the_suffix_says(tmp_path, capsys):
    table = tmp_path / "t.npz"
    run(capsys, "bake", "ramp", "-o", table, "--size", 8)
    for name in ("s.npz", "s", "s.jpg"):
        code, _, err = run(capsys, "show", table, "-o", tmp_path / name)
        assert_clean_error(code, err, "PNG", ".png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]
    code, _, _ = run(capsys, "show", table, "-o", tmp_path / "S.PNG")
    assert code == 0 and (tmp_path / "S.PNG").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_force_hint_where_force_would_not_help(tmp_path, capsys):
    (tmp_path / "dir.npz").mkdir()
    for force in ([], ["--force"]):
        code, _, err = run(capsys, "bake", "ramp", "-o", tmp_path / "dir.npz", "--size", 8, *force)
        assert_clean_error(code, err, "directory")
        assert "--force" not in err
    code, _, err = run(capsys, "bake", "ramp", "-o", tmp_path / "nodir" / "t.npz")
    assert_clean_error(code, err, "does not exist")
    assert "--force" not in err


def test_dangling_symlink_output_needs_force(tmp_path, capsys):
    link = tmp_path / "t.npz"
    link.symlink_to(tmp_path / "elsewhere.npz")
    code, _, err = run(capsys, "bake", "ramp", "-o", link, "--size", 8)
    assert_clean_error(code, err, "dangling symlink", "--force")
    assert link.is_symlink() and not (tmp_path / "elsewhere.npz").exists()
    code, _, _ = run(capsys, "bake", "ramp", "-o", link, "--size", 8, "--force")
    assert code == 0 and not link.is_symlink() and PreintTable.load(link).size == 8


def test_no_empty_reasons_in_messages(tmp_path, capsys):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    for argv in (["bake", bad, "-o", tmp_path / "o.npz"], ["info", bad], ["show", bad, "-o", tmp_path / "o.png"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and "()" not in err and "Traceback" not in err, err


def test_ctrl_c_is_one_line_exit_130_and_no_debris(tmp_path):
    import os
    import signal
    import sys
    import time

    out = tmp_path / "out"
    out.mkdir()
    # A bake long enough to interrupt (progress is shown between blocks of lengths).
    cmd = [sys.executable, "-m", "preint", "bake", "ramp", "-o", str(out / "big.raw"), "--size", "160",
           "--length-range", "0.1", "4", "--num-lengths", "400"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env)
    try:
        seen = ""
        while "baking" not in seen:
            ch = proc.stderr.read(1)
            assert ch, "the bake ended before it could be interrupted"
            seen += ch
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=120)
        err = seen + proc.stderr.read()
    finally:
        proc.kill()
        proc.stderr.close()
    assert code == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "preint: interrupted; nothing was written"
    assert list(out.iterdir()) == []


def test_full_disk_is_one_sentence_naming_the_file_and_no_debris(tmp_path):
    # A real write failure: the file-size limit (EFBIG) stands in for a full disk.
    import os
    import sys

    out = tmp_path / "out"
    out.mkdir()
    script = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
              "resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 16, 1 << 16)); "
              "from preint.cli import main; sys.exit(main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    for name in ("t.npz", "t.raw"):
        res = subprocess.run([sys.executable, "-c", script, "bake", "ramp", "-o", str(out / name), "--size", "128"],
                             capture_output=True, text=True, env=env, timeout=120)
        assert_clean_error(res.returncode, res.stderr, "cannot write output file", name, "File too large")
        assert list(out.iterdir()) == []


def test_ctrl_c_turned_into_another_error_by_a_library_is_an_interrupt(capsys):
    # Numba's compiler, interrupted on a first run, raises RuntimeError instead of
    # KeyboardInterrupt (found by benchmarks/fuzz.py): still one line and exit 130.
    import signal

    from preint import cli

    def command(args):
        signal.raise_signal(signal.SIGINT)     # the handler main() installs raises here
        return 0

    def compile_like(args):
        try:
            command(args)
        except KeyboardInterrupt:
            raise RuntimeError("no compiled object yet for <Library '_segments'>") from None

    saved = cli.COMMANDS["presets"]
    cli.COMMANDS["presets"] = compile_like
    try:
        assert cli.main(["presets"]) == 130
    finally:
        cli.COMMANDS["presets"] = saved
        signal.signal(signal.SIGINT, signal.default_int_handler)
    err = capsys.readouterr().err
    assert err.strip() == "preint: interrupted; nothing was written"


def test_a_runtime_error_without_ctrl_c_is_not_an_interrupt():
    from preint import cli

    def broken(args):
        raise RuntimeError("a real bug")

    saved = cli.COMMANDS["presets"]
    cli.COMMANDS["presets"] = broken
    try:
        with pytest.raises(RuntimeError, match="a real bug"):
            cli.main(["presets"])
    finally:
        cli.COMMANDS["presets"] = saved


def test_bake_size_auto_follows_the_tf(tmp_path, capsys):
    """--size auto: preint.table_size's choice (1024 for the spikes preset, 256 for a ramp)."""
    for name, n in (("spikes", 1024), ("ramp", 256)):
        out = tmp_path / f"{name}.npz"
        code, stdout, _ = run(capsys, "bake", name, "-o", out, "--size", "auto", "--length", 0.5)
        assert code == 0 and f"size {n}: auto: narrowest TF feature" in stdout
        assert PreintTable.load(out).rgba.shape == (1, n, n, 4)
    code, _, err = run(capsys, "bake", "ramp", "-o", tmp_path / "x.npz", "--size", "big")
    assert code == 2 and "neither a whole number nor 'auto'" in err
    assert not (tmp_path / "x.npz").exists()
