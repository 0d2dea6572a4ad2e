"""preint.atomic: outputs appear whole or not at all, with ordinary permissions, and a
killed or racing writer leaves no debris and never silently replaces a file."""
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from preint import atomic
from preint.atomic import atomic_path
from preint.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(params=["unnamed", "named"])
def named(request):
    return request.param == "named"


def test_success_puts_file_in_place_with_umask_mode(tmp_path, named):
    target = tmp_path / "out.bin"
    old = os.umask(0o022)
    try:
        with atomic_path(target, named=named) as tmp:
            if named or not atomic.HAVE_TMPFILE:
                # A real name beside the target with its suffix (for suffix-driven writers).
                assert tmp.parent == tmp_path and tmp.suffix == ".bin" and tmp != target
            else:
                # An unnamed file: nothing in the directory that a kill could leave behind.
                assert [p.name for p in tmp_path.iterdir()] == []
            tmp.write_bytes(b"abc")
            assert not target.exists()
    finally:
        os.umask(old)
    assert target.read_bytes() == b"abc"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_force_replaces_and_failure_keeps_the_old_file(tmp_path, named):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target, force=True, named=named) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
    with atomic_path(target, force=True, named=named) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_keyboard_interrupt_leaves_nothing(tmp_path, named):
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "x.npz", named=named) as tmp:
            tmp.write_bytes(b"part")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_refuses_existing_file_missing_directory_and_directories(tmp_path):
    (tmp_path / "x").write_bytes(b"1")
    with pytest.raises(InputError, match="already exists.*--force"):
        with atomic_path(tmp_path / "x"):
            pass
    with pytest.raises(InputError, match="does not exist"):
        with atomic_path(tmp_path / "nope" / "x"):
            pass
    with pytest.raises(InputError, match="directory") as err:
        with atomic_path(tmp_path, force=True):
            pass
    assert "--force" not in str(err.value)          # forcing would not help
    with pytest.raises(InputError, match="directory") as err:
        with atomic_path(tmp_path):
            pass
    assert "--force" not in str(err.value)


def test_dangling_symlink_is_not_replaced_without_force(tmp_path, named):
    link = tmp_path / "out.png"
    link.symlink_to(tmp_path / "missing-target.png")
    with pytest.raises(InputError, match="dangling symlink.*--force"):
        with atomic_path(link, named=named) as tmp:
            tmp.write_bytes(b"x")
    assert link.is_symlink() and not (tmp_path / "missing-target.png").exists()
    # A link that appears while writing is refused atomically, too (no check-then-rename).
    with pytest.raises(InputError, match="created by someone else"):
        with atomic_path(tmp_path / "late.png", named=named) as tmp:
            tmp.write_bytes(b"x")
            (tmp_path / "late.png").symlink_to(tmp_path / "nowhere")
    assert (tmp_path / "late.png").is_symlink()
    with atomic_path(link, force=True, named=named) as tmp:
        tmp.write_bytes(b"x")
    assert not link.is_symlink() and link.read_bytes() == b"x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.png", "out.png"]


def test_unwritable_directory_is_refused_before_work(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            atomic.check_writable(locked / "x.npz")
    finally:
        locked.chmod(0o700)


# ------------------------------------------------------------------ real processes

WRITER = textwrap.dedent("""
    import sys, time
    from preint.atomic import atomic_path
    from preint.errors import InputError
    target, named, start, pause = sys.argv[1], sys.argv[2] == "1", sys.argv[3], float(sys.argv[4])
    while start != "-" and not __import__("os").path.exists(start):
        time.sleep(0.005)
    try:
        with atomic_path(target, named=named) as tmp, open(tmp, "wb") as f:
            f.write(b"x" * (1 << 20)); f.flush()
            print("writing", flush=True)
            time.sleep(pause)
            f.write(sys.argv[5].encode())
    except InputError as e:
        print("refused:", e, flush=True)
        sys.exit(2)
""")


def _writer(tmp_path, target, named, start="-", pause=30.0, tag="a"):
    script = tmp_path.parent / f"{tmp_path.name}-writer.py"
    script.write_text(WRITER)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, str(script), str(target), "1" if named else "0", start,
                             str(pause), tag], stdout=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_writer_leaves_no_debris(tmp_path, named, sig):
    if named and sig == signal.SIGKILL:
        pytest.skip("a named temporary cannot survive SIGKILL cleanly: that is what O_TMPFILE is for")
    out = tmp_path / "out"
    out.mkdir()
    proc = _writer(tmp_path, out / "table.npz", named)
    try:
        assert proc.stdout.readline().strip() == "writing"
        if named:
            assert len(list(out.iterdir())) == 1         # the named temporary exists meanwhile
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == -sig
    finally:
        proc.kill()
        proc.stdout.close()
    assert list(out.iterdir()) == []


def test_killed_unnamed_fallback_writer_leaves_no_debris_on_sigterm(tmp_path):
    # The unnamed file is the default on Linux; the named path is the fallback elsewhere.
    if not atomic.HAVE_TMPFILE:
        pytest.skip("no O_TMPFILE here: the named test above covers the fallback")
    out = tmp_path / "out"
    out.mkdir()
    proc = _writer(tmp_path, out / "t.raw", False)
    try:
        assert proc.stdout.readline().strip() == "writing"
        assert list(out.iterdir()) == []                 # nothing named while writing
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.stdout.close()
    assert list(out.iterdir()) == []


def test_racing_writers_exactly_one_creates_the_new_file(tmp_path, named):
    out = tmp_path / "out"
    out.mkdir()
    start = tmp_path / "go"
    procs = [_writer(tmp_path, out / "t.npz", named, start=str(start), pause=0.5, tag=tag) for tag in "ab"]
    try:
        time.sleep(0.3)
        start.write_bytes(b"")
        codes = [p.wait(timeout=60) for p in procs]
        texts = [p.stdout.read() for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.stdout.close()
    assert sorted(codes) == [0, 2], texts
    loser = texts[codes.index(2)]
    assert "created by someone else" in loser or "already exists" in loser
    winner_tag = "ab"[codes.index(0)]
    data = (out / "t.npz").read_bytes()
    assert len(data) == (1 << 20) + 1 and data.endswith(winner_tag.encode())
    assert [p.name for p in out.iterdir()] == ["t.npz"]
