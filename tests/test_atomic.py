"""preint.atomic: outputs appear whole or not at all, with ordinary permissions."""
import os
import stat

import pytest

from preint.atomic import atomic_path
from preint.errors import InputError


def test_success_renames_into_place_with_umask_mode(tmp_path):
    target = tmp_path / "out.bin"
    old = os.umask(0o022)
    try:
        with atomic_path(target) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".bin" and tmp != target
            tmp.write_bytes(b"abc")
            assert not target.exists()
    finally:
        os.umask(old)
    assert target.read_bytes() == b"abc"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_failure_leaves_no_file_and_keeps_the_old_one(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target, force=True) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_refuses_existing_file_missing_directory_and_directories(tmp_path):
    (tmp_path / "x").write_bytes(b"1")
    with pytest.raises(InputError, match="already exists.*--force"):
        with atomic_path(tmp_path / "x"):
            pass
    with pytest.raises(InputError, match="does not exist"):
        with atomic_path(tmp_path / "nope" / "x"):
            pass
    with pytest.raises(InputError, match="directory"):
        with atomic_path(tmp_path, force=True):
            pass
