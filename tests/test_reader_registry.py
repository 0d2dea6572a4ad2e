"""A format added with one registry entry (slicer.io.readers.register_reader) is read by
slicer.load_volume like the built-in ones and is listed where the formats are listed."""
import numpy as np
import pytest

import slicer
from preint.errors import InputError
from slicer.io.readers import BLOCK_FORMATS, FORMATS, READERS, Reader, register_reader, unregister_reader
from slicer.io.readers.common import Read, quote


def read_toyvol(path):
    """A toy text format: a line "nx ny nz", then the nx*ny*nz values, x fastest."""
    header, _, body = path.read_text().partition("\n")
    nx, ny, nz = (int(v) for v in header.split())
    values = np.array(body.split(), dtype=np.float32)
    if values.size != nx * ny * nz:
        raise InputError(f"toy volume {quote(path)} holds {values.size} values, not {nx * ny * nz}")
    return Read(values.reshape(nz, ny, nx))


@pytest.fixture
def toyvol():
    """The toy format registered for one test (removed after it, so other tests see only the
    built-in formats)."""
    reader = register_reader(Reader("toyvol", (".toyvol",), read_toyvol, "toy volume"))
    try:
        yield reader
    finally:
        unregister_reader("toyvol")


def write_toyvol(path, nx, ny, nz):
    values = np.arange(nx * ny * nz, dtype=np.float32) * 0.5 - 3.0
    path.write_text(f"{nx} {ny} {nz}\n" + " ".join(f"{v:g}" for v in values) + "\n")
    return values.reshape(nz, ny, nx)


def test_a_registered_format_is_read_by_load_volume(tmp_path, toyvol):
    expected = write_toyvol(tmp_path / "phantom.toyvol", 4, 3, 2)
    vol = slicer.load_volume(tmp_path / "phantom.toyvol")
    assert vol.data.shape == (2, 3, 4)
    assert vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, expected)
    assert vol.data[1, 2, 3] == 23 * 0.5 - 3.0                 # z=1, y=2, x=3: the last value
    assert vol.metadata["format"] == "toyvol" and vol.name == "phantom"
    assert tuple(vol.spacing) == (1.0, 1.0, 1.0) and not vol.oriented
    assert any("gives no spacing; 1 is used" in n for n in vol.notes)
    given = slicer.load_volume(tmp_path / "phantom.toyvol", spacing=(0.5, 1, 2), name="toy")
    assert tuple(given.spacing) == (0.5, 1.0, 2.0) and given.name == "toy"
    np.testing.assert_array_equal(given.data, expected)


def test_the_registry_derives_formats_and_their_lists(tmp_path, toyvol):
    assert READERS["toyvol"] is toyvol
    assert FORMATS["toyvol"] == (".toyvol",)
    assert "toyvol" not in BLOCK_FORMATS
    (tmp_path / "odd.qqq").write_bytes(b"\0" * 8)
    with pytest.raises(InputError, match="unknown suffix") as err:
        slicer.load_volume(tmp_path / "odd.qqq")
    known = [s for suffixes in FORMATS.values() for s in suffixes]
    assert f"use one of {', '.join(known)} (or give" in str(err.value)
    assert known[-1] == ".toyvol"                               # after the built-in ones
    write_toyvol(tmp_path / "a.toyvol", 2, 2, 2)
    with pytest.raises(InputError, match=r"option time is only for .*DICOM, but .*a\.toyvol. is "
                                         r"toyvol; leave time out"):
        slicer.load_volume(tmp_path / "a.toyvol", time=0)
    with pytest.raises(InputError, match="option shape is only for raw files, but .* is toyvol"):
        slicer.load_volume(tmp_path / "a.toyvol", shape=(2, 2, 2))


def test_a_removed_format_is_unknown_again(tmp_path):
    write_toyvol(tmp_path / "a.toyvol", 2, 2, 2)
    register_reader(Reader("toyvol", (".toyvol",), read_toyvol))
    try:
        assert slicer.load_volume(tmp_path / "a.toyvol").data.shape == (2, 2, 2)
    finally:
        unregister_reader("toyvol")
    assert "toyvol" not in FORMATS and "toyvol" not in READERS
    with pytest.raises(InputError, match="unknown suffix") as err:
        slicer.load_volume(tmp_path / "a.toyvol")
    assert str(err.value).endswith(", .vti, .pvti, .vtk (or give shape=/--shape to read it as raw)")


def test_register_reader_refuses_clashes():
    with pytest.raises(ValueError, match="suffix .npy of format 'toy' is npy's already"):
        register_reader(Reader("toy", (".toy", ".npy"), read_toyvol))
    with pytest.raises(ValueError, match="'nifti' is registered already"):
        register_reader(Reader("nifti", (".toy",), read_toyvol))
    with pytest.raises(ValueError, match="must be lower case"):
        register_reader(Reader("toy", (".TOY",), read_toyvol))
    with pytest.raises(ValueError, match="option.* colour, which load_volume does not have"):
        register_reader(Reader("toy", (".toy",), read_toyvol, options=("colour",)))
    with pytest.raises(ValueError, match="no format 'npy' was added by register_reader"):
        unregister_reader("npy")
    assert "toy" not in READERS and "npy" in READERS
