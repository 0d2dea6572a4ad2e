"""Issue 10, slicer side: GL limits and errors, size caps, given tables, CLI output rules,
API argument errors, renderer leaks and threads.  Real GL context, real files, real threads."""
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from preint.errors import InputError
from preint.table import bake
from preint.tfio import load_tf
from slicer import Camera, Classification, Renderer, Sampling, Volume, render
from slicer.app.cli import main
from slicer.gl.gllimits import GlLimits, LLVMPIPE_MAX_TEXTURE_BYTES, check_image, check_texture, checked
from slicer.gl.gpu import GpuResources
from slicer.io.image import check_animation_timing, save_png, to_display
from slicer.model.lighting import Lighting
from slicer.io.synthetic import marschner_lobb, phantom

ROOT = Path(__file__).resolve().parent.parent
SMALL = GlLimits(max_texture_size=64, max_3d_texture_size=16, max_array_texture_layers=10,
                 max_renderbuffer_size=48, max_viewport=(40, 40), max_texture_bytes=2 ** 20)


def _cam(n=8):
    return Camera.fit((2.0, 2.0, 2.0), width=n, height=n)


# -- limits, checked before allocating ----------------------------------------------------------
def test_check_texture_names_size_limit_and_fix():
    with pytest.raises(InputError, match=r"needs a 17x4x4 texture .*17 texels along an axis, more "
                                         r"than this GPU's GL_MAX_3D_TEXTURE_SIZE of 16; FIX$"):
        check_texture("t", (17, 4, 4), 4, kind="3d", limits=SMALL, budget_bytes=2 ** 30, fix="FIX")
    with pytest.raises(InputError, match="11 layers, more than this GPU's GL_MAX_ARRAY_TEXTURE_LAYERS of 10"):
        check_texture("t", (8, 8, 11), 2, kind="array", limits=SMALL, budget_bytes=2 ** 30, fix="f")
    with pytest.raises(InputError, match=r"1\.0 MiB this driver allows for one texture"):
        check_texture("t", (16, 16, 16), 257, kind="3d", limits=SMALL, budget_bytes=2 ** 30, fix="f")
    with pytest.raises(InputError, match=r"renderer's memory budget of 0\.0 MiB"):
        check_texture("t", (4, 4), 16, kind="2d", limits=SMALL, budget_bytes=100, fix="f")
    assert check_texture("t", (16, 16, 16), 16, kind="3d", limits=SMALL, budget_bytes=2 ** 30,
                         fix="f") == 16 ** 3 * 16
    # The image: the smallest of the texture, renderbuffer and viewport limits.
    assert check_image(40, 40, limits=SMALL, budget_bytes=2 ** 30) == 40 * 40 * 16
    with pytest.raises(InputError, match="image size 41x8 is too large: .*40 pixels a side"):
        check_image(41, 8, limits=SMALL, budget_bytes=2 ** 30)
    with pytest.raises(InputError, match=r"image size 40x40 .* 0\.0 MiB one texture may take"):
        check_image(40, 40, limits=SMALL, budget_bytes=1000)


def test_llvmpipe_limits_read_from_the_context(ctx):
    limits = GlLimits.of(ctx)
    assert limits.max_3d_texture_size == int(ctx.info["GL_MAX_3D_TEXTURE_SIZE"])
    assert limits.max_viewport == tuple(ctx.info["GL_MAX_VIEWPORT_DIMS"])
    if "llvmpipe" in ctx.info["GL_RENDERER"]:
        assert limits.max_texture_bytes == LLVMPIPE_MAX_TEXTURE_BYTES == 1792 * 2 ** 20


def test_oversize_texture_is_caught_from_the_gl_error_state(ctx):
    """llvmpipe refuses a 1808 MiB texture without allocating it; only ctx.error says so."""
    if "llvmpipe" not in ctx.info["GL_RENDERER"]:
        pytest.skip("llvmpipe's per-texture limit")
    with pytest.raises(InputError, match=r"the GPU refused the big table \(GL_OUT_OF_MEMORY\)"):
        checked(ctx, "the big table", lambda: ctx.texture3d((1024, 1024, 113), 4, dtype="f4"))
    assert ctx.error == "GL_NO_ERROR"
    tex = checked(ctx, "a small one", lambda: ctx.texture((4, 4), 4, dtype="f4"))
    assert tex.size == (4, 4)
    tex.release()


@pytest.mark.parametrize("what", ["volume", "stack", "gradient", "table", "tf", "image"])
def test_every_texture_is_checked_against_small_limits(ctx, what):
    volume = marschner_lobb(17)                      # 17 nodes > the 3D limit of 16
    small = marschner_lobb(9)
    tf = load_tf("ramp")
    with Renderer(ctx=ctx) as r:
        r.resources.limits = replace(SMALL, max_texture_bytes=None)
        cls, sampling, cam, vol = Classification(tf=tf, table_size=8, length_samples=4), Sampling(), \
            _cam(), small
        expect = None
        if what == "volume":     # streaming=False: refused (by default it streams, tests/test_streaming.py)
            vol, sampling, expect = volume, Sampling(streaming=False), "GL_MAX_3D_TEXTURE_SIZE of 16"
        elif what == "stack":
            vol, sampling, expect = volume, Sampling(slicing="2d"), "GL_MAX_ARRAY_TEXTURE_LAYERS of 10"
        elif what == "gradient":
            r.resources.memory_budget_bytes = 9 ** 3 * 12 - 1
            cls, expect = replace(cls, lighting=Lighting()), "gradient texture .*RGB32F.*memory budget"
            sampling = Sampling(streaming=False)
        elif what == "table":
            cls, expect = replace(cls, table_size=17), r"17x17 TF samples x 4 lengths.*--table-size"
        elif what == "tf":
            sampling = Sampling(method="riemann")
            cls, expect = replace(cls, table_size=65), "Riemann TF texture .*GL_MAX_TEXTURE_SIZE of 64"
        else:
            cam, expect = _cam(41), "image size 41x41 is too large"
        with pytest.raises(InputError, match=expect):
            r.render(vol, cam, cls, sampling)
        if what == "gradient":
            r.resources.memory_budget_bytes = 2 ** 31
        frame = r.render(small, _cam(), Classification(tf=tf, table_size=8, length_samples=4), Sampling())
        assert frame.image.shape == (8, 8, 4) and frame.image[..., 3].max() > 0


def test_the_table_limit_is_checked_before_baking(ctx):
    """A 4096^2 table would take 8 GiB to bake: refused in microseconds, nothing allocated."""
    with Renderer(ctx=ctx) as r:
        t0 = time.perf_counter()
        with pytest.raises(InputError, match=r"4096x4096 TF samples x 32 lengths.*GL_MAX_3D_TEXTURE_SIZE"):
            r.render(marschner_lobb(9), _cam(), Classification(tf=load_tf("ramp"), table_size=4096))
        assert time.perf_counter() - t0 < 1.0


def test_a_given_table_over_the_limits_is_refused(ctx):
    table = bake(load_tf("ramp"), size=17, length_range=(0.05, 0.5), num_lengths=4)
    with Renderer(ctx=ctx) as r:
        r.resources.limits = replace(SMALL, max_texture_bytes=None)
        with pytest.raises(InputError, match="17x17 TF samples x 4 lengths"):
            r.render(marschner_lobb(9), _cam(), Classification(table=table), Sampling(slices=8))


# -- size caps --------------------------------------------------------------------------------
@pytest.mark.parametrize("make, match", [
    (lambda: Sampling(slices=10_000_000), "slices=10000000 is over the limit of 100000"),
    (lambda: Sampling(rate=1e9), "rate=1000000000.0 is over the limit of 1000"),
    (lambda: Classification(table_size=100_000), "table_size=100000 is over the limit of 65536"),
    (lambda: Classification(length_samples=1e9), "length_samples=1000000000.0 is over the limit of 4096"),
    (lambda: Volume(np.zeros((2, 2, 2), np.uint8), spacing=(1e-300, 1, 1)),
     r"spacing 1e-300 .* outside \[1e-09, 1e\+09\] .*--spacing"),
    (lambda: Volume(np.zeros((2, 2, 2), np.uint8), spacing=(1e300, 1, 1)), r"spacing 1e\+300 .*--spacing"),
])
def test_size_caps(make, match):
    with pytest.raises(InputError, match=match):
        make()


def test_slab_count_from_rate_and_spacing_is_capped(ctx):
    volume = Volume(np.zeros((2, 2, 200), np.uint8), spacing=(1e-6, 1, 1))
    with pytest.raises(InputError, match=r"rate=1000 .*smallest spacing 1e-06 \(--spacing\) gives more "
                                         r"than 100000 slabs"):
        render(volume, Camera.fit(volume.extent, width=8, height=8), "ramp", rate=1000, ctx=ctx)


# -- given tables -----------------------------------------------------------------------------
def _table(tf="ramp"):
    return bake(load_tf(tf), size=8, length_range=(0.1, 1.0), num_lengths=4)


@pytest.mark.parametrize("change, match", [
    (lambda t: t.rgba.__setitem__((0, 1, 2, 3), np.nan), "not finite"),
    (lambda t: t.rgba.__setitem__((1, 1, 2, 3), -0.5), "alpha"),
    (lambda t: t.rgba.__setitem__((1, 1, 2, 3), 1.5), "alpha"),
    (lambda t: t.rgba.__setitem__((1, 1, 2, 0), -2.0), "negative"),
    (lambda t: t.rgba.__setitem__(slice(None), t.rgba * 255), "255"),
])
def test_given_table_values_are_validated(change, match):
    table = _table()
    change(table)            # PreintTable validates on construction; the renderer again on use
    with pytest.raises(InputError, match=match):
        Classification(table=table)


def test_tf_with_a_table_must_be_the_one_it_was_baked_from(ctx):
    table = _table("ramp")
    assert Classification(tf="ramp", table=table).table is table
    with pytest.raises(InputError, match="was baked from TF 'ramp', not from tf 'spikes'"):
        Classification(tf="spikes", table=table)
    table.metadata.pop("tf_sha256")
    with pytest.raises(InputError, match="does not record the TF it was baked from"):
        Classification(tf="ramp", table=table)
    # Without a TF the table alone classifies.
    frame = render(marschner_lobb(9), _cam(), None, table=table, slices=8, ctx=ctx)
    assert frame.info.table.source == "given" and frame.image[..., 3].max() > 0


def test_cli_table_and_tf(tmp_path, capsys):
    path = tmp_path / "t.npz"
    _table("ramp").save(path)
    out = tmp_path / "o.png"
    base = ["render", "synthetic:marschner_lobb", "--table", str(path), "--slices", "16",
            "--size", "8", "8", "-o", str(out)]
    assert main(base) == 0
    err = capsys.readouterr().err
    assert "TF ramp (baked into the table)" in err
    assert main(base + ["--tf", "spikes", "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"table file {str(path)!r} was baked from TF 'ramp'" in err


# -- CLI output and argument rules ----------------------------------------------------------------
def test_negative_numbers_are_numbers(tmp_path, capsys):
    out = tmp_path / "r.npy"
    assert main(["render", "synthetic:marschner_lobb", "--tf", "ramp", "--range", "-1e3", "2e3",
                 "--azimuth", "-1.5E1", "--size", "8", "8", "--slices", "8", "-o", str(out)]) == 0
    assert "range    [-1000, 2000]" in capsys.readouterr().err


@pytest.mark.parametrize("option, value, match", [
    ("--fps", "1e-9", r"--fps 1e-09 must be a number of frames per second in \[0.02, 100\]"),
    ("--fps", "1000", "--fps 1000.0 must be"),
    ("--loop", "10000000000", r"--loop 10000000000 must be a whole number of repeats in \[0, 65535\]"),
    ("--loop", "-1", "--loop -1 must be"),
])
def test_turntable_timing_refused_before_rendering(tmp_path, capsys, option, value, match):
    out = tmp_path / "t.gif"
    t0 = time.perf_counter()
    assert main(["turntable", "synthetic:phantom", "--tf", "ramp", "-o", str(out), option, value]) == 2
    assert time.perf_counter() - t0 < 5 and not out.exists()
    assert len(capsys.readouterr().err.splitlines()) == 1
    with pytest.raises(InputError, match=match.replace("--", "")):
        check_animation_timing(float(value) if option == "--fps" else 12.0,
                               int(value) if option == "--loop" else 0)


@pytest.mark.parametrize("command", [
    ["render", "synthetic:phantom", "--tf", "ramp"],
    ["turntable", "synthetic:phantom", "--tf", "ramp", "--frames", "2"],
    ["demo"],
])
def test_unwritable_directory_fails_before_the_render(tmp_path, capsys, command):
    """/proc takes no new files, even for root (a real file is tried, not permission bits)."""
    out = Path("/proc") / ("o.gif" if command[0] == "turntable" else "o.png")
    t0 = time.perf_counter()
    assert main(command + ["-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "its directory '/proc' takes no new files" in err, err
    assert time.perf_counter() - t0 < 5


FULL_DISK = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
             "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096)); from slicer.app.cli import main; "
             "sys.exit(main(sys.argv[1:]))")


@pytest.mark.parametrize("suffix", [".npy", ".gif"])
def test_late_write_errors_are_one_sentence(tmp_path, suffix):
    """A file-size limit fails the write after the render, like a full disk: one sentence, no file."""
    out = tmp_path / f"big{suffix}"
    command = ["render"] if suffix == ".npy" else ["turntable", "--frames", "3"]
    done = subprocess.run([sys.executable, "-c", FULL_DISK, *command, "synthetic:marschner_lobb", "--tf",
                           "spikes", "--size", "64", "64", "--slices", "8", "-o", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr      # (a turntable's progress bar comes first)
    assert done.stderr.strip().splitlines()[-1].startswith(
        f"slicer {command[0]}: cannot write output file {str(out)!r} (")
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_exits_130_without_traceback_or_debris(tmp_path):
    out = tmp_path / "slow.gif"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # Many short frames: a SIGINT is seen between GL calls, not after one minute-long draw.
    proc = subprocess.Popen([sys.executable, "-m", "slicer", "turntable", "synthetic:marschner_lobb", "--tf",
                             "spikes", "--size", "96", "96", "--frames", "1000", "-o", str(out)],
                            cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    assert proc.poll() is None, "the render ended before the interrupt"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().endswith("interrupted; nothing was written")
    assert list(tmp_path.iterdir()) == []


def test_png_in_strips_equals_one_piece(tmp_path, monkeypatch):
    import slicer.io.image as image

    rng = np.random.default_rng(1)
    rgba = rng.random((37, 5, 4)).astype(np.float32)
    rgba[..., :3] *= rgba[..., 3:]
    monkeypatch.setattr(image, "ROWS_PER_STRIP", 4)
    for background in ((0.2, 0.3, 0.4), None):
        path = save_png(tmp_path / f"s{background is None}.png", rgba, background=background, bit_depth=16)
        from preint.png import decode

        got, _ = decode(path.read_bytes())
        assert np.array_equal(got, to_display(rgba, background=background, bit_depth=16))


# -- API arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize("call, match", [
    (lambda: Camera.fit((1, 1, 1), width=0), "width must be a positive whole number"),
    (lambda: Camera.fit((1, 1, 1), fov=0, projection="perspective"), "fov must be in"),
    (lambda: Camera(width="a"), "width must be a number"),
    (lambda: Camera.fit("abc"), "extent must be 3"),
    (lambda: Camera.fit((1, 1, 1), zoom="x"), "zoom must be a finite number"),
    (lambda: render(np.zeros((4, 4, 4)), _cam(), "ramp"), "volume must be a slicer.Volume"),
    (lambda: render(phantom(8), "camera", "ramp"), "camera must be a slicer.Camera"),
    (lambda: render(phantom(8), _cam(), "ramp", table=np.zeros((2, 4, 4, 4))), "table must be a preint"),
    (lambda: render(phantom(8), _cam(), 3.0), "tf must be a preint TransferFunction"),
    (lambda: render(phantom(8), _cam(), "no-such-preset"), "no-such-preset"),
    (lambda: load_tf(None), "load_tf needs a file path"),
    (lambda: __import__("slicer").load_volume(None), "load_volume needs a file or folder path"),
])
def test_public_functions_raise_input_error(call, match):
    with pytest.raises(InputError, match=match):
        call()


def test_tf_preset_name_is_accepted(ctx):
    by_name = render(marschner_lobb(9), _cam(), "ramp", slices=8, ctx=ctx)
    by_object = render(marschner_lobb(9), _cam(), load_tf("ramp"), slices=8, ctx=ctx)
    assert np.array_equal(by_name.image, by_object.image)


# -- leaks and threads ------------------------------------------------------------------------
def _rss_mib():
    """Resident MiB, after handing freed heap pages back (glibc): freed textures can stay
    resident in malloc's arenas (its mmap threshold grows with every large free), which read
    as a leak that is not one, depending on what ran before."""
    import ctypes
    import ctypes.util

    libc = ctypes.util.find_library("c")
    if libc:
        try:
            ctypes.CDLL(libc).malloc_trim(0)
        except (OSError, AttributeError):      # not glibc
            pass
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def test_dropped_renderers_do_not_leak_gl_objects(ctx):
    """20 renderers dropped without release(): their objects are freed at the next frame.

    Each holds an 8 MiB table texture (128^2 x 32 RGBA32F, in process memory on llvmpipe):
    leaked, 20 of them would add 160 MiB.
    """
    if not os.path.exists("/proc/self/statm"):
        pytest.skip("needs /proc for the resident size")
    volume, cam = marschner_lobb(9), _cam()
    cls = Classification(tf=load_tf("ramp"), table_size=128, length_samples=32)

    def frame():
        r = Renderer(ctx=ctx)
        r.render(volume, cam, cls, Sampling(slices=8))
        return r

    keep = frame()
    frame()
    before = _rss_mib()
    for _ in range(20):
        frame()                           # dropped with its table, volume, programs, targets
    keep.render(volume, cam, cls, Sampling(slices=8))     # collects at frame start
    grown = _rss_mib() - before
    assert grown < 40, f"{grown:.0f} MiB more after 20 dropped renderers"
    assert len(ctx.objects) <= 4          # only what this frame itself dropped
    keep.release()


def test_dropped_renderer_with_its_own_context_releases_it():
    import gc

    r = Renderer()
    r.render(marschner_lobb(9), _cam(), "ramp", Sampling(slices=8))
    ctx = r.ctx
    del r
    gc.collect()
    assert type(ctx.mglo).__name__ == "InvalidObject"       # released on this thread


def test_renderer_used_from_another_thread_says_one_per_thread(ctx):
    r = Renderer(ctx=ctx)
    errors = []

    def work():
        try:
            r.render(marschner_lobb(9), _cam(), "ramp", Sampling(slices=8))
        except InputError as exc:
            errors.append(str(exc))

    worker = threading.Thread(target=work)
    worker.start()
    worker.join()
    assert len(errors) == 1 and "create one Renderer per thread" in errors[0]
    frame = r.render(marschner_lobb(9), _cam(), "ramp", Sampling(slices=8))   # still fine here
    assert frame.image[..., 3].max() > 0
    r.release()
