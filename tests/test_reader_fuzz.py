"""Property-based reader robustness: corrupted files give a Volume or an InputError, nothing else.

Each reader starts from a valid small file, which hypothesis damages (byte flips,
biased towards the header; truncation; appended junk) or replaces with random
bytes.  Kept small and quick: max_examples per reader below.
"""
import gzip
import io
import json
import os
import re
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from preint.errors import InputError
from slicer.model.volume import Volume
from slicer.io.readers import load_volume

NX, NY, NZ = 5, 4, 3
# READER_FUZZ_EXAMPLES=2000 runs a long, randomised fuzz on demand (default: 60, fixed seed).
EXAMPLES = int(os.environ.get("READER_FUZZ_EXAMPLES", "60"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 60,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def coded(dtype="int16"):
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (100 * z + 10 * y + x).astype(dtype)


@st.composite
def damage(draw, blob, header=400):
    """A damaged copy of ``blob``: flips (mostly in the first ``header`` bytes), cuts, junk."""
    kind = draw(st.sampled_from(["flip", "flip", "flip", "cut", "junk", "random"]))
    data = bytearray(blob)
    if kind == "random":
        return draw(st.binary(max_size=600))
    if kind == "cut":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    if kind == "junk":
        return bytes(data) + draw(st.binary(min_size=1, max_size=64))
    for _ in range(draw(st.integers(1, 8))):
        hi = min(len(data), header) if draw(st.booleans()) else len(data)
        at = draw(st.integers(0, hi - 1))
        data[at] = draw(st.sampled_from([0, 0xFF, ord("9"), ord("-"), ord(" "), ord("\n"),
                                         draw(st.integers(0, 255))]))
    return bytes(data)


def outcome(path, **kw):
    """load_volume(path): a Volume, or an InputError naming the file; anything else fails."""
    try:
        vol = load_volume(path, **kw)
    except InputError as exc:
        message = str(exc)
        assert not re.search(r"(^|\s)\(\s*\)", message) and "\n" not in message, message
        return exc
    assert isinstance(vol, Volume)
    assert vol.data.ndim == 3 and min(vol.data.shape) >= 2
    return vol


def run(name, blob, extra=None):
    """Write ``blob`` as ``name`` (plus ``extra`` files) in a fresh folder and load it."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(blob)
        for other, content in (extra or {}).items():
            (Path(folder) / other).write_bytes(content)
        return outcome(path)


def npy_blob():
    buf = io.BytesIO()
    np.save(buf, coded())
    return buf.getvalue()


def npz_blob(compressed):
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, data=coded(), spacing=[1.0, 2.0, 3.0])
    return buf.getvalue()


def nibabel_blob(gz, kind="Nifti1Image"):
    """A NIfTI (or, ``kind="MGHImage"``, FreeSurfer MGH) file's bytes, written by nibabel."""
    nib = pytest.importorskip("nibabel")
    img = getattr(nib, kind)(np.ascontiguousarray(coded().transpose(2, 1, 0)), np.diag([0.5, 1, 2, 1]))
    blob = img.to_bytes()
    return gzip.compress(blob) if gz else blob


def nrrd_blob(encoding):
    pytest.importorskip("nrrd")
    raw = coded().astype("<i2").tobytes()
    head = ("NRRD0004\ntype: int16\ndimension: 3\nspace: left-posterior-superior\n"
            f"sizes: {NX} {NY} {NZ}\nspace directions: (0.5,0,0) (0,1,0) (0,0,2)\n"
            f"space origin: (1,2,3)\nendian: little\nencoding: {encoding}\n\n").encode()
    return head + (gzip.compress(raw) if encoding == "gzip" else raw)


def mha_blob(compressed):
    raw = coded().astype("<i2").tobytes()
    data = zlib.compress(raw) if compressed else raw
    head = ["ObjectType = Image", "NDims = 3", "BinaryData = True", "BinaryDataByteOrderMSB = False",
            f"CompressedData = {compressed}", "TransformMatrix = 0 1 0 1 0 0 0 0 1",
            "Offset = 1 2 3", "ElementSpacing = 0.5 1 2", f"DimSize = {NX} {NY} {NZ}",
            "ElementType = MET_SHORT", "ElementDataFile = LOCAL"]
    return ("\n".join(head) + "\n").encode() + data


def minc_blob():
    pytest.importorskip("nibabel")
    from benchmarks.minc_files import minc1_bytes

    return minc1_bytes(coded())


def vtk_blob(name):
    """A file VTK wrote (tests/data/vtk)."""
    return (Path(__file__).resolve().parent / "data" / "vtk" / name).read_bytes()


def tiff_blob():
    tifffile = pytest.importorskip("tifffile")
    buf = io.BytesIO()
    tifffile.imwrite(buf, coded("uint16"), photometric="minisblack")
    return buf.getvalue()


@pytest.mark.parametrize("name, make", [
    ("v.npy", npy_blob), ("v.npz", lambda: npz_blob(False)), ("c.npz", lambda: npz_blob(True)),
    ("v.nii", lambda: nibabel_blob(False)), ("v.nii.gz", lambda: nibabel_blob(True)),
    ("v.nrrd", lambda: nrrd_blob("raw")), ("g.nrrd", lambda: nrrd_blob("gzip")),
    ("v.mha", lambda: mha_blob(False)), ("z.mha", lambda: mha_blob(True)), ("v.tif", tiff_blob),
    ("v.mgh", lambda: nibabel_blob(False, "MGHImage")), ("v.mgz", lambda: nibabel_blob(True, "MGHImage")),
    ("v.mnc", minc_blob),
    ("z.vti", lambda: vtk_blob("binary_zlib.vti")), ("a.vti", lambda: vtk_blob("appended.vti")),
    ("b.vti", lambda: vtk_blob("appended_base64.vti")), ("l.vti", lambda: vtk_blob("appended_lzma_big.vti")),
    ("4.vti", lambda: vtk_blob("appended_lz4.vti")), ("p.vti", lambda: vtk_blob("wavelet_two_pieces.vti")),
    ("v.vtk", lambda: vtk_blob("legacy_binary.vtk")), ("t.vtk", lambda: vtk_blob("legacy_ascii.vtk"))])
def test_damaged_files(name, make):
    blob = make()
    assert isinstance(run(name, blob), Volume)                 # the undamaged file reads

    @SETTINGS
    @given(damage(blob))
    def check(bad):
        run(name, bad)

    check()


def test_damaged_parallel_vti():
    """A damaged .pvti, or one damaged piece of it: a Volume or an InputError."""
    pieces = {f"wavelet_{k}.vti": vtk_blob(f"wavelet_{k}.vti") for k in range(3)}
    text = vtk_blob("wavelet.pvti")
    assert isinstance(run("wavelet.pvti", text, pieces), Volume)

    @SETTINGS
    @given(damage(text, header=len(text)), st.integers(0, 2), damage(pieces["wavelet_1.vti"], header=700))
    def check(bad_text, which, bad_piece):
        damaged = dict(pieces, **{"wavelet_1.vti": bad_piece}) if which == 1 else pieces
        run("wavelet.pvti", bad_text if which != 1 else text, damaged)

    check()


def test_damaged_raw_and_sidecar():
    raw = coded().astype("<i2").tobytes()
    side = json.dumps({"shape": [NX, NY, NZ], "dtype": "int16", "spacing": [1, 2, 3],
                       "endian": "little", "offset": 0}).encode()
    assert isinstance(run("v.raw", raw, {"v.raw.json": side}), Volume)

    @SETTINGS
    @given(damage(side, header=len(side)), damage(raw))
    def check(bad_side, bad_raw):
        run("v.raw", bad_raw, {"v.raw.json": bad_side})

    check()


def test_damaged_dicom_slice():
    pytest.importorskip("pydicom")
    from tests.dicom_series import ct_series

    with tempfile.TemporaryDirectory() as folder:
        ct_series(Path(folder), coded()[:2])
        good = {p.name: p.read_bytes() for p in Path(folder).iterdir()}
    assert isinstance(run("s000.dcm", good["s000.dcm"], {"s001.dcm": good["s001.dcm"]}), Volume)

    @SETTINGS
    @given(damage(good["s000.dcm"], header=800))
    def check(bad):
        run("s000.dcm", bad, {"s001.dcm": good["s001.dcm"]})

    check()


def test_dicom_slice_positions():
    """Any slice positions (repeated, irregular, tilted, bent, far apart) give a volume on a
    uniform grid or an InputError; a volume's values stay within the acquired ones."""
    pytest.importorskip("pydicom")
    from tests.dicom_series import ct_series

    coord = st.floats(-50, 50, allow_nan=False).map(lambda v: round(v, 3))

    @SETTINGS
    @given(st.lists(st.tuples(coord, coord, coord), min_size=2, max_size=5))
    def check(points):
        data = coded()[:1].repeat(len(points), 0) + 7 * np.arange(len(points))[:, None, None]
        with tempfile.TemporaryDirectory() as folder:
            ct_series(Path(folder), data.astype(np.int16), positions=[np.array(p) for p in points])
            try:
                vol = load_volume(Path(folder))
            except InputError:
                return
        assert isinstance(vol, Volume) and vol.data.shape[0] >= 2
        assert np.isfinite(vol.affine).all()
        # Interpolation along the slices and in their planes mixes values, never beyond them
        # (HU = stored - 1024; an unsheared grid's padding is the lowest value).
        assert data.min() - 1024 <= vol.data.min() and vol.data.max() <= data.max() - 1024

    check()
