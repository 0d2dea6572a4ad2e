"""Broken and hostile files: each is one InputError naming the file, what is wrong and the fix.

Issue 10's reader cases.  No reader may allocate what a header claims before
checking it against the file and the available memory, nor inflate more than
the bytes it expects.
"""
import gzip
import io
import json
import re
import struct
import tracemalloc
import zipfile
import zlib

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers.common import available_memory, check_alloc
from slicer.io.readers import load_volume

NX, NY, NZ = 5, 4, 3


def coded(dtype="uint16"):
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (100 * z + 10 * y + x).astype(dtype)


def refused(path, pattern, **kw):
    """load_volume(path) raises one InputError that names the file and matches ``pattern``."""
    with pytest.raises(InputError) as info:
        load_volume(path, **kw)
    message = str(info.value)
    assert path.name in message, message
    assert not re.search(r"(^|\s)\(\s*\)", message), message    # never an empty reason
    assert re.search(pattern, message), message
    return message


def npy_bytes(arr):
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def huge_npy_header(shape=(100000, 100000, 100000)):
    header = f"{{'descr': '<u2', 'fortran_order': False, 'shape': {shape}, }}".encode()
    header += b" " * (118 - len(header)) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


# -- numpy ------------------------------------------------------------------------------
def test_npy_cases(tmp_path):
    (tmp_path / "empty.npy").write_bytes(b"")
    refused(tmp_path / "empty.npy", r"is not a readable \.npy array \(.+\); save it with numpy\.save")
    (tmp_path / "cut.npy").write_bytes(npy_bytes(coded())[:-7])
    refused(tmp_path / "cut.npy", r"has 113 data bytes but its header claims shape \(3, 4, 5\) of "
                                  r"uint16 \(120 bytes\); the file is truncated")
    (tmp_path / "huge.npy").write_bytes(huge_npy_header() + bytes(64))
    refused(tmp_path / "huge.npy", r"claims shape \(100000, 100000, 100000\)")
    (tmp_path / "obj.npy").write_bytes(npy_bytes(np.array([None, 1], dtype=object)))
    refused(tmp_path / "obj.npy", r"not a readable \.npy array|not plain numbers")


def backed_by_a_file_map(arr):
    """True when ``arr``'s memory is a memory map of a file (followed through its bases)."""
    import mmap

    base = arr
    while base is not None:
        if isinstance(base, (np.memmap, mmap.mmap)):
            return True
        base = getattr(base, "base", None)
    return False


def test_npy_is_memory_mapped(tmp_path):
    np.save(tmp_path / "v.npy", coded())
    vol = load_volume(tmp_path / "v.npy")
    np.testing.assert_array_equal(vol.data, coded())
    assert backed_by_a_file_map(vol.data)
    assert not backed_by_a_file_map(np.array(vol.data))      # the check can fail


def test_npz_cases(tmp_path):
    (tmp_path / "empty.npz").write_bytes(b"")
    refused(tmp_path / "empty.npz", r"is not a readable \.npz archive \(.+\); save it again")
    np.savez_compressed(tmp_path / "ok.npz", data=coded())
    blob = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(blob[: len(blob) // 2])
    refused(tmp_path / "cut.npz", r"is not a readable \.npz archive \(.+\)")
    np.savez(tmp_path / "crc.npz", data=coded())               # stored: flip one data byte
    blob = bytearray((tmp_path / "crc.npz").read_bytes())
    at = blob.index(npy_bytes(coded())[-20:])
    blob[at] ^= 0xFF
    (tmp_path / "crc.npz").write_bytes(bytes(blob))
    refused(tmp_path / "crc.npz", r"(?i)crc|bad")
    np.save(tmp_path / "arr.npy", coded())
    (tmp_path / "arr.npz").write_bytes((tmp_path / "arr.npy").read_bytes())
    refused(tmp_path / "arr.npz", r"is a \.npy array named \.npz; rename it to \.npy")
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as zf:
        zf.writestr("data.npy", huge_npy_header() + bytes(64))
    refused(tmp_path / "huge.npz", r"array 'data\.npy', holds 64 data bytes but its header claims "
                                   r"shape \(100000, 100000, 100000\)")


def test_check_alloc_refuses_more_than_available():
    with pytest.raises(InputError, match=r"claims .* MiB for the volume, more than the .* MiB of "
                                         r"memory available"):
        check_alloc(2 * available_memory() + 1, "file 'x'")
    check_alloc(1024, "file 'x'")


# -- raw + sidecar ------------------------------------------------------------------------
@pytest.mark.parametrize("value, pattern", [
    (5, r"dtype 5; it must be a string"), (["uint8"], r"dtype \['uint8'\]; it must be a string"),
    ({"a": 1}, r"dtype \{'a': 1\}; it must be a string")])
def test_sidecar_dtype_of_the_wrong_type(tmp_path, value, pattern):
    coded().tofile(tmp_path / "v.raw")
    (tmp_path / "v.raw.json").write_text(json.dumps({"shape": [NX, NY, NZ], "dtype": value}))
    with pytest.raises(InputError, match=r"sidecar '.*v\.raw\.json' has " + pattern):
        load_volume(tmp_path / "v.raw")


def test_sidecar_other_types_depth_and_size(tmp_path):
    coded().tofile(tmp_path / "v.raw")
    side = tmp_path / "v.raw.json"
    for bad, pattern in (({"shape": "5 4 3", "dtype": "uint16"}, "shape '5 4 3'; it must be a list"),
                         ({"shape": [5, 4, 3], "dtype": "uint16", "offset": True}, "offset True"),
                         ({"shape": [5, 4, 3], "dtype": "uint16", "spacing": [1, "a", 1]}, "spacing")):
        side.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=r"v\.raw\.json' has " + pattern):
            load_volume(tmp_path / "v.raw")
    side.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(InputError, match=r"v\.raw\.json' nests JSON too deeply"):
        load_volume(tmp_path / "v.raw")
    side.write_text(json.dumps({"shape": [100000, 100000, 100000], "dtype": "uint16"}))
    refused(tmp_path / "v.raw", r"has 120 data bytes but shape 100000x100000x100000 of uint16 needs")


def test_raw_and_metaimage_are_memory_mapped(tmp_path):
    coded().tofile(tmp_path / f"v_{NX}x{NY}x{NZ}_uint16.raw")
    vol = load_volume(tmp_path / f"v_{NX}x{NY}x{NZ}_uint16.raw")
    np.testing.assert_array_equal(vol.data, coded())
    assert backed_by_a_file_map(vol.data)
    mha(tmp_path / "v.mha", payload=coded().astype("<u2").tobytes())
    vol = load_volume(tmp_path / "v.mha")
    np.testing.assert_array_equal(vol.data, coded())
    assert backed_by_a_file_map(vol.data)


# -- NIfTI ---------------------------------------------------------------------------------
def nifti_bytes(pixdim=(1.0, 1.0, 1.0), dims=None, data=None):
    nib = pytest.importorskip("nibabel")
    img = nib.Nifti1Image(np.zeros((NX, NY, NZ), np.int16) if data is None else data, np.eye(4))
    h = img.header
    h["pixdim"][1:4] = pixdim
    if dims is not None:
        h["dim"][1:4] = dims
    h["vox_offset"] = 352
    return h.binaryblock + bytes(4) + (np.zeros(NX * NY * NZ, np.int16).tobytes())


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_cases(tmp_path, suffix):
    pytest.importorskip("nibabel")
    pack = gzip.compress if suffix.endswith(".gz") else (lambda b: b)
    for name, pixdim in (("nan", (np.nan, 1, 1)), ("zero", (1, 0, 1))):
        path = tmp_path / f"{name}{suffix}"
        path.write_bytes(pack(nifti_bytes(pixdim=pixdim)))
        refused(path, r"has voxel sizes \(pixdim\) \[.*\]; each must be a finite non-zero length: fix")
    path = tmp_path / f"huge{suffix}"
    path.write_bytes(pack(nifti_bytes(dims=(30000, 30000, 30000))))
    refused(path, r"truncated|more than gzip can hold")
    path = tmp_path / f"cut{suffix}"
    path.write_bytes(pack(nifti_bytes())[:-30] if suffix == ".nii" else pack(nifti_bytes())[:-30])
    refused(path, r"truncated|cannot be read \(.+\)")


# -- NRRD ------------------------------------------------------------------------------------
def nrrd_file(path, fields, payload):
    lines = ["NRRD0004", "type: uint16", "dimension: 3", f"sizes: {NX} {NY} {NZ}", "endian: little",
             *fields]
    path.write_bytes(("\n".join(lines) + "\n\n").encode() + payload)


def test_nrrd_cases(tmp_path):
    pytest.importorskip("nrrd")
    raw = coded().astype("<u2").tobytes()
    nrrd_file(tmp_path / "nan.nrrd", ["encoding: raw", "space: left-posterior-superior",
                                      "space directions: (nan,0,0) (0,1,0) (0,0,1)"], raw)
    refused(tmp_path / "nan.nrrd", r"has space directions .*finite 3D vectors .* fix the header")
    nrrd_file(tmp_path / "sp.nrrd", ["encoding: raw", "spacings: nan 1 1"], raw)
    refused(tmp_path / "sp.nrrd", r"has spacings \[nan, 1\.0, 1\.0\]; the first three must be finite")
    nrrd_file(tmp_path / "cut.nrrd", ["encoding: raw"], raw[:-10])
    refused(tmp_path / "cut.nrrd", r"has 110 data bytes but sizes 5x4x3 of uint16 need 120")
    big = (tmp_path / "big.nrrd")
    big.write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100000 100000 100000\n"
                    b"encoding: gzip\n\n" + gzip.compress(bytes(1000)))
    refused(big, r"claims .* MiB for the volume, more than the .* MiB of memory available")
    bomb = zlib.compressobj(9, zlib.DEFLATED, 31)
    packed = b"".join(bomb.compress(bytes(1 << 20)) for _ in range(64)) + bomb.flush()
    nrrd_file(tmp_path / "bomb.nrrd", ["encoding: gzip"], packed)
    refused(tmp_path / "bomb.nrrd", r"inflates to more than the 120 bytes its header claims")


# -- MetaImage --------------------------------------------------------------------------------
def mha(path, extra=(), dims=f"{NX} {NY} {NZ}", payload=b""):
    lines = ["ObjectType = Image", "NDims = 3", f"DimSize = {dims}", "ElementType = MET_USHORT",
             *extra, "ElementDataFile = LOCAL"]
    path.write_bytes(("\n".join(lines) + "\n").encode() + payload)


def test_metaimage_cases(tmp_path):
    raw = coded().astype("<u2").tobytes()
    mha(tmp_path / "hs.mha", ["HeaderSize = -5"], payload=raw)
    refused(tmp_path / "hs.mha", r"HeaderSize -5; it must be >= 0, or -1")
    mha(tmp_path / "neg.mha", dims="5 -4 3", payload=raw)
    refused(tmp_path / "neg.mha", r"needs 'DimSize' with NDims whole numbers >= 1 .* got DimSize '5 -4 3'")
    mha(tmp_path / "huge.mha", dims="100000 100000 100000", payload=raw)
    refused(tmp_path / "huge.mha", r"has 120 data bytes but DimSize 100000x100000x100000 of "
                                   r"MET_USHORT needs 2000000000000000")
    mha(tmp_path / "hugez.mha", ["CompressedData = True"], dims="100000 100000 100000",
        payload=zlib.compress(raw))
    refused(tmp_path / "hugez.mha", r"more than deflate can hold")
    mha(tmp_path / "sp.mha", ["ElementSpacing = 1 nan 1"], payload=raw)
    refused(tmp_path / "sp.mha", r"ElementSpacing '1 nan 1'; it must be 3 finite numbers")
    mha(tmp_path / "tm.mha", ["TransformMatrix = 1 0 0 0 1"], payload=raw)
    refused(tmp_path / "tm.mha", r"TransformMatrix '1 0 0 0 1'; it must be 9 finite numbers")


def test_metaimage_zlib_bomb_inflates_no_more_than_expected(tmp_path):
    # A 1 MiB stream of zeros inflates to about 1 GiB; the header expects 120 bytes.
    comp = zlib.compressobj(9)
    chunk = bytes(1 << 20)
    packed = b"".join(comp.compress(chunk) for _ in range(1024)) + comp.flush()
    assert len(packed) < 1.1 * 2**20
    mha(tmp_path / "bomb.mha", ["CompressedData = True"], payload=packed)
    tracemalloc.start()
    try:
        refused(tmp_path / "bomb.mha", r"inflates to more than the 120 bytes its header claims")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20                  # the stream (1 MiB) and a bounded output, not 1 GiB
