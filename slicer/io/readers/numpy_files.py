"""``.npy`` (memory-mapped) and ``.npz`` (bounded, CRC-checked) volumes."""
from __future__ import annotations

import math
import zipfile

import numpy as np

from preint.errors import InputError

from slicer.model.volume import check_spacing
from slicer.io.readers.common import (DEFLATE_MAX_RATIO, MAX_HEADER_BYTES, Read, check_alloc, quote,
                                      reason)

_NPY_MAGIC = b"\x93NUMPY"


def _npy_header(fh, where):
    """(shape, fortran_order, dtype) of the .npy stream at ``fh``, validated."""
    try:
        version = np.lib.format.read_magic(fh)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        shape, fortran, dtype = read(fh, max_header_size=MAX_HEADER_BYTES)
    except Exception as exc:  # numpy raises ValueError, EOFError, SyntaxError... for bad headers
        raise InputError(f"{where} is not a readable .npy array ({reason(exc)}); save it with "
                         "numpy.save") from None
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        raise InputError(f"{where} holds {dtype} elements, not plain numbers; save a numeric "
                         "array with numpy.save")
    return tuple(int(n) for n in shape), bool(fortran), dtype


def read_npy(path):
    where = f"volume file {quote(path)}"
    with open(path, "rb") as fh:
        shape, fortran, dtype = _npy_header(fh, where)
        offset = fh.tell()
    size = path.stat().st_size
    need = math.prod(shape) * dtype.itemsize
    if size - offset != need:
        raise InputError(f"{where} has {size - offset} data bytes but its header claims shape "
                         f"{shape} of {dtype} ({need} bytes); the file is truncated or damaged: "
                         "save it again with numpy.save")
    if need == 0:
        raise InputError(f"{where} holds an empty array of shape {shape}; a volume needs at "
                         "least 2 nodes per axis")
    # Copy-on-write map: pages are read when used, and writes never reach the file.
    data = np.memmap(path, dtype=dtype, mode="c", offset=offset, shape=shape,
                     order="F" if fortran else "C")
    return Read(np.asarray(data))


def read_npz(path):
    where = f"volume file {quote(path)}"
    with open(path, "rb") as fh:
        head = fh.read(len(_NPY_MAGIC))
    if head == _NPY_MAGIC:
        raise InputError(f"{where} is a .npy array named .npz; rename it to .npy")
    try:
        with zipfile.ZipFile(path) as zf:
            members = {info.filename[:-4] if info.filename.endswith(".npy") else info.filename:
                       info for info in zf.infolist()}
            key = _pick_key(members, where)
            data = _read_member(zf, members[key], where)
            spacing = None
            if "spacing" in members:
                spacing = _read_member(zf, members["spacing"], where, limit=1024)
    except InputError:
        raise
    except Exception as exc:  # zipfile: BadZipFile (CRC, damage), NotImplementedError, ...
        raise InputError(f"{where} is not a readable .npz archive ({reason(exc)}); save it "
                         "again with numpy.savez") from None
    if spacing is not None:
        spacing = check_spacing(spacing, f"key \"spacing\" of {quote(path)}")
    return Read(data, spacing=spacing, meta={"npz_key": key})


def _pick_key(members, where):
    key = next((k for k in ("data", "volume") if k in members), None)
    if key is None:
        others = [k for k in members if k != "spacing"]
        if len(others) != 1:
            raise InputError(f"{where} holds arrays {sorted(members)}; store the volume under "
                             "the key \"data\" (or \"volume\"), optionally with \"spacing\"")
        key = others[0]
    return key


def _read_member(zf, info, where, limit=None):
    """One array of the archive, its size checked before reading and its CRC after."""
    name = f"{where}, array {info.filename!r},"
    if info.compress_type != zipfile.ZIP_STORED and \
            info.file_size > DEFLATE_MAX_RATIO * max(info.compress_size, 1) + 1024:
        raise InputError(f"{name} claims {info.file_size} bytes from {info.compress_size} "
                         "compressed bytes, more than deflate can hold; the archive is damaged")
    with zf.open(info) as fh:
        shape, fortran, dtype = _npy_header(fh, name)
        need = math.prod(shape) * dtype.itemsize
        if limit is not None and need > limit:
            raise InputError(f"{name} has shape {shape}; spacing must be three numbers")
        if need + fh.tell() != info.file_size:
            raise InputError(f"{name} holds {info.file_size - fh.tell()} data bytes but its "
                             f"header claims shape {shape} of {dtype} ({need} bytes); the "
                             "archive is damaged: save it again with numpy.savez")
        check_alloc(need, name)
        out = np.empty(shape, dtype=dtype, order="F" if fortran else "C")
        buf = memoryview(out.reshape(-1, order="A").view(np.uint8)) if out.size else memoryview(b"")
        got = fh.readinto(buf) if need else 0
        if got != need or fh.read(1):   # the read past the end checks the CRC
            raise InputError(f"{name} is truncated ({got} of {need} bytes); save it again")
    return out
