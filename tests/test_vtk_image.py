"""VTK image data readers (slicer.io.readers.vtk_image) on files VTK 9.7 wrote (tests/data/vtk)."""
import base64
import zlib
from pathlib import Path

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers import load_volume
from tests.data.vtk.make_fixtures import values

DATA = Path(__file__).resolve().parent / "data" / "vtk"
XML_FILES = ["ascii.vti", "binary.vti", "binary_zlib.vti", "appended.vti", "appended_base64.vti",
             "appended_zlib64.vti", "appended_lzma_big.vti", "appended_lz4.vti"]


@pytest.mark.parametrize("name", XML_FILES)
def test_every_vti_encoding_reads_both_arrays(name):
    """ascii, inline base64, appended raw / base64; none, zlib, LZMA; UInt32 / UInt64 block
    headers; little and big endian: the active Scalars by default, the other by name or index."""
    vol = load_volume(DATA / name)
    assert vol.data.dtype == np.int16 and vol.spacing == (0.5, 0.75, 2.0) and not vol.oriented
    np.testing.assert_array_equal(vol.data, values())
    assert vol.metadata["vtk_arrays"] == ["density", "negated"] and vol.metadata["channel"] == 0
    for choice in ("negated", 1):
        other = load_volume(DATA / name, channel=choice)
        assert other.data.dtype == np.float32 and other.metadata["vtk_array"] == "negated"
        np.testing.assert_array_equal(other.data, -values())


def test_slicer_info_names_the_array_read(capsys):
    from slicer.app.cli import main

    assert main(["info", str(DATA / "appended.vti"), "--channel", "negated"]) == 0
    assert "\nblock    channel 1 of 2 (array 'negated')\n" in capsys.readouterr().out


def test_raw_arrays_are_mapped_not_read_and_every_array_is_writable():
    """Appended raw little-endian data (ParaView's default for large files) are a view of a
    copy-on-write map, so a file larger than memory opens; decoded, inflated and byte-swapped
    ones (legacy binary is big-endian by the format) are copies."""
    import mmap

    def backing(a):
        while isinstance(a, np.ndarray) and a.base is not None:
            a = a.base
        return a.obj if isinstance(a, memoryview) else a

    assert isinstance(backing(load_volume(DATA / "appended.vti").data), mmap.mmap)
    assert not isinstance(backing(load_volume(DATA / "binary.vti").data), mmap.mmap)
    for name in XML_FILES + ["legacy_ascii.vtk"]:
        assert load_volume(DATA / name).data.flags.writeable, name


@pytest.mark.parametrize("name", ["legacy_binary.vtk", "legacy_ascii.vtk"])
def test_legacy_structured_points(name):
    vol = load_volume(DATA / name)
    np.testing.assert_array_equal(vol.data, values())
    assert vol.spacing == (0.5, 0.75, 2.0) and vol.metadata["vtk_array"] == "density"


def test_a_rotating_direction_orients_the_volume():
    vol = load_volume(DATA / "rotated.vti")
    # VTK's Direction columns are the axes: i along +y, j along -x; world = VTK's, as RAS+.
    np.testing.assert_allclose(vol.affine, [[0, -0.75, 0, 10], [0.5, 0, 0, 20], [0, 0, 2, 30],
                                            [0, 0, 0, 1]])
    assert vol.oriented and any("VTK's world frame is taken as RAS+" in n for n in vol.notes)
    np.testing.assert_array_equal(vol.data, values())


def test_vti_refusals_name_the_file_and_the_fix(tmp_path):
    text = (DATA / "binary.vti").read_text()
    with pytest.raises(InputError, match=r"no channel labelled 'red'; choose one of 'density', 'negated'"):
        load_volume(DATA / "binary.vti", channel="red")
    with pytest.raises(InputError, match=r"holds one time step; leave --time"):
        load_volume(DATA / "binary.vti", time=0)
    cases = {
        "short_piece.vti": (text.replace('<Piece Extent="0 5 0 4 0 3">', '<Piece Extent="0 5 0 4 0 1">'),
                            r"array 'density' holds 240 bytes but its 60 points of int16 need 120; "
                            r"the file is truncated or its extent is wrong"),
        "moved_piece.vti": (text.replace('<Piece Extent="0 5 0 4 0 3">', '<Piece Extent="0 5 0 4 1 4">'),
                            r"its pieces leave nodes of the WholeExtent uncovered \(node \(0, 0, 0\) first\)"),
        "parallel.vti": (text.replace('type="ImageData"', 'type="PImageData"'),
                         r"holds VTK 'PImageData', not ImageData; a parallel file: give it the .pvti suffix"),
        "vector.vti": (text.replace('Name="negated" format', 'Name="negated" NumberOfComponents="3" format'),
                       r"array 'negated' has 3 components"),
        "cells.vti": (text.replace("PointData", "CellData"), r"has no point-data array \(it has cell data only"),
        "broken.vti": (text[:len(text) // 2], r"is not valid VTK XML"),
        "ncomp.vti": (text.replace('Name="density" format', 'Name="density" NumberOfComponents="x" format'),
                      r"cannot be read \(invalid literal for int\(\).*a header value is damaged"),
        "b64.vti": (text.replace("8AAAAOgD", "8AA@AOgD", 1), r"array 'density' is not valid base64"),
    }
    for name, (body, message) in cases.items():
        (tmp_path / name).write_text(body)
        with pytest.raises(InputError, match=message):
            load_volume(tmp_path / name, channel="negated" if name == "vector.vti" else None)


def test_a_short_or_lying_block_header_is_refused(tmp_path):
    text = (DATA / "binary.vti").read_text()
    start = text.index('Name="density"')
    start = text.index(">", start) + 1
    end = text.index("</DataArray>", start)
    raw = base64.b64decode(text[start:end].strip())
    short = raw[:4 + 100]                             # header says 240 bytes, 100 follow
    (tmp_path / "short.vti").write_text(text[:start] + base64.b64encode(short).decode() + text[end:])
    with pytest.raises(InputError, match=r"array 'density' holds 100 bytes but its 120 points of int16 need 240"):
        load_volume(tmp_path / "short.vti")
    # A zlib header claiming more than the grid needs is refused before inflating anything.
    zl = (DATA / "binary_zlib.vti").read_text()
    start = zl.index(">", zl.index('Name="density"')) + 1
    header = np.array([1, 1 << 30, 1 << 30, 10], "<u4").tobytes()
    bomb = base64.b64encode(header).decode() + base64.b64encode(zlib.compress(bytes(1000))).decode()
    (tmp_path / "bomb.vti").write_text(zl[:start] + bomb + zl[zl.index("</DataArray>", start):])
    with pytest.raises(InputError, match=r"inflates to 1073741824 bytes but its 120 points of int16 need 240"):
        load_volume(tmp_path / "bomb.vti")


def test_legacy_refusals(tmp_path):
    good = (DATA / "legacy_binary.vtk").read_bytes()
    (tmp_path / "cut.vtk").write_bytes(good[:-20])
    with pytest.raises(InputError, match=r"has 221 data bytes but DIMENSIONS 6 5 4 of density need 240"):
        load_volume(tmp_path / "cut.vtk")
    (tmp_path / "poly.vtk").write_bytes(good.replace(b"STRUCTURED_POINTS", b"POLYDATA"))
    with pytest.raises(InputError, match=r"holds DATASET POLYDATA; only STRUCTURED_POINTS"):
        load_volume(tmp_path / "poly.vtk")
    (tmp_path / "vec.vtk").write_bytes(good.replace(b"SCALARS density short", b"SCALARS density short 3"))
    with pytest.raises(InputError, match=r"has SCALARS density short 3; one component"):
        load_volume(tmp_path / "vec.vtk")
    (tmp_path / "text.vtk").write_text("hello\n")
    with pytest.raises(InputError, match=r"no SCALARS ... / LOOKUP_TABLE header lines"):
        load_volume(tmp_path / "text.vtk")
    with pytest.raises(InputError, match=r"option channel is only for .* but .*legacy_binary.vtk' is vtk"):
        load_volume(DATA / "legacy_binary.vtk", channel=0)


@pytest.mark.parametrize("name", ["wavelet_two_pieces.vti", "wavelet.pvti", "wavelet_ghosts.pvti"])
def test_pieces_are_assembled(name):
    """Pieces (several in one .vti, or a .pvti's files, with or without VTK's ghost layer, on an
    extent from (-2, 0, 1)) make the image VTK wrote as one piece (which VTK's own readers give,
    checked when the files were made); the ghost marks are no channel."""
    whole = load_volume(DATA / "wavelet.vti")
    vol = load_volume(DATA / name)
    assert vol.data.shape == (4, 5, 6) and vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, whole.data)
    assert vol.spacing == (0.5, 0.75, 2.0) and vol.metadata["vtk_arrays"] == ["RTData"]
    assert len(np.unique(vol.data)) > 20                       # the wavelet, not a constant


def test_pvti_refusals_name_the_piece(tmp_path):
    text = (DATA / "wavelet.pvti").read_text()
    (tmp_path / "alone.pvti").write_text(text)
    with pytest.raises(InputError, match=r"lists piece 'wavelet_0.vti', which is not there"):
        load_volume(tmp_path / "alone.pvti")
    for k in range(3):
        (tmp_path / f"wavelet_{k}.vti").write_bytes((DATA / f"wavelet_{k}.vti").read_bytes())
    first = text.index("<Piece ")
    (tmp_path / "gap.pvti").write_text(text[:first] + text[text.index("/>", first) + 2:])
    with pytest.raises(InputError, match=r"gap.pvti': its pieces leave nodes of the WholeExtent "
                                         r"uncovered \(node \(-2, 0, 1\) first\)"):
        load_volume(tmp_path / "gap.pvti")
    (tmp_path / "spaced.pvti").write_text(text.replace('Spacing="0.5 0.75 2"', 'Spacing="1 1 1"'))
    with pytest.raises(InputError, match=r"piece '.*wavelet_0.vti' has Spacing \[0.5, 0.75, 2.0\], not "
                                         r"the file's \[1.0, 1.0, 1.0\]"):
        load_volume(tmp_path / "spaced.pvti")
    with pytest.raises(InputError, match=r"no channel labelled 'red'; choose one of 'RTData'"):
        load_volume(DATA / "wavelet.pvti", channel="red")


def test_an_extent_not_from_zero_moves_the_origin(tmp_path):
    """Origin is the position of index (0, 0, 0): an extent from -2 puts node 0 two steps back."""
    blob = (DATA / "rotated.vti").read_bytes().replace(b'"0 5 0 4 0 3"', b'"-2 3 0 4 0 3"')
    (tmp_path / "moved.vti").write_bytes(blob)
    vol = load_volume(tmp_path / "moved.vti")
    # i runs along +y at 0.5: node 0 at y = 20 - 2 * 0.5.
    np.testing.assert_allclose(vol.affine[:3, 3], [10, 19, 30])
    np.testing.assert_array_equal(vol.data, values())
