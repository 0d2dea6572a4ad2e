"""slicer CLI: --window/--level for mip/minip/xray (no TF needed) and the out-of-domain report."""
import numpy as np
import pytest

from slicer.app.cli import main

N = 8


def run(argv, capsys):
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


@pytest.fixture
def const(tmp_path):
    def make(value, dtype="int16"):
        path = tmp_path / f"c{value}.npy"
        np.save(path, np.full((N, N, N), value, dtype=dtype))
        return path
    return make


@pytest.mark.parametrize("mode", ["mip", "minip", "xray"])
def test_window_level_sets_the_grey_scale_without_a_tf(const, tmp_path, capsys, mode):
    out = tmp_path / "o.npy"
    # Level 40, window 80: the range is [0, 80] and 40 HU is mid-grey.
    code, err = run(["render", const(40), "-o", out, "--size", 16, 16, "--compositing", mode,
                     "--window", 80, "--level", 40], capsys)
    assert code == 0, err
    img = np.load(out)
    np.testing.assert_allclose(img[6:10, 6:10, :3], 0.5, atol=1e-4)
    np.testing.assert_array_equal(img[6:10, 6:10, 3], 1.0)
    assert "range    [0, 80] from --window/--level; 0% of voxels outside" in err
    assert "no TF" in err


def test_window_clamps_to_white_and_black(const, tmp_path, capsys):
    out = tmp_path / "o.npy"
    for value, grey in [(1000, 1.0), (-1000, 0.0)]:
        code, err = run(["render", const(value), "-o", out, "--size", 16, 16, "--compositing", "mip",
                         "--window", 400, "--level", 0, "--force"], capsys)
        assert code == 0, err
        np.testing.assert_allclose(np.load(out)[6:10, 6:10, 0], grey, atol=1e-5)
        assert "100% of voxels outside (clamped to the ends)" in err


def test_mip_without_tf_or_window_uses_the_data_range(const, tmp_path, capsys):
    code, err = run(["render", const(7, "uint8"), "-o", tmp_path / "m.png", "--size", 8, 8,
                     "--compositing", "mip", "--range", 0, 14], capsys)
    assert code == 0, err and "from --range" in err


def test_report_ignores_air_below_a_transparent_end(const, tmp_path, capsys):
    # Air at -1024 lies below ct-bone's domain (-1000..2000), whose low end is clear: no warning.
    code, err = run(["render", const(-1024), "--tf", "ct-bone", "-o", tmp_path / "a.png", "--size", 8, 8],
                    capsys)
    assert code == 0, err
    assert "range    [-1000, 2000] from transfer-function domain; 0% of voxels outside at a " \
           "non-transparent end" in err
    assert "warning" not in err
    # Metal at 2500 HU lies above the opaque high end (extinction 0.5): named, with a fix.
    code, err = run(["render", const(2500), "--tf", "ct-bone", "-o", tmp_path / "b.png", "--size", 8, 8],
                    capsys)
    assert code == 0, err
    assert "100% of voxels outside at a non-transparent end" in err
    assert "warning  100% above 2000 (drawn with extinction 0.5 per world unit)" in err
    assert "--range LO HI" in err


def test_info_reports_the_same_way(const, capsys):
    assert main(["info", str(const(-1024)), "--tf", "ct-bone"]) == 0
    out = capsys.readouterr().out
    assert "0% of voxels outside at a non-transparent end" in out and "warning" not in out
    assert main(["info", str(const(2500)), "--tf", "ct-bone"]) == 0
    assert "warning  100% above 2000" in capsys.readouterr().out


def test_info_resolves_a_percentile_domain(tmp_path, capsys):
    path = tmp_path / "r.npy"
    np.save(path, np.arange(1000, dtype=np.float32).reshape(10, 10, 10))
    assert main(["info", str(path), "--tf", "mri-t1"]) == 0
    out = capsys.readouterr().out
    # Background: values at or below 0 + 5 % of 999; the 1st..99.5th percentiles of the rest.
    fg = np.arange(1000.0)[np.arange(1000.0) > 49.95]
    lo, hi = np.percentile(fg, [1, 99.5])
    assert f"domain [1, 99.5] percentiles = [{lo:.6g}, {hi:.6g}] of this volume" in out
    assert main(["info", str(path), "--tf", "ct-bone"]) == 0
    assert "0% of voxels outside at a non-transparent end" in capsys.readouterr().out


def test_synthetic_ct_head_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "h.npy"
    # Bone window on the phantom: MIP through the skull is white-ish, the corners black.
    code, err = run(["render", "synthetic:ct_head", "-o", out, "--size", 24, 24, "--compositing", "mip",
                     "--window", 2000, "--level", 500, "--spacing", 1.8, 1.8, 3.0], capsys)
    assert code == 0, err
    assert "ct_head: 256x256x110 int16, spacing (1.8, 1.8, 3)" in err
    img = np.load(out)
    assert img[12, 12, 0] > 0.9 and img[0, 0, 3] == 0.0


def test_preint_presets_marks_percentile_domains(capsys):
    from preint.cli import main as preint_main
    assert preint_main(["presets"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "[1, 99.5] percentile" in lines["mri-t1"] and "[-1000, 200]  CT" in lines["ct-lung"]
