"""MetaImage (``.mha``/``.mhd``): own parser, memory-mapped or bounded-inflated data.

Orientation (ITK's MetaImageIO, the writer of nearly all such files): world is
LPS mm.  ``Offset`` (alias ``Position``, ``Origin``) is the position of node 0.
``TransformMatrix`` (alias ``Rotation``, ``Orientation``) lists N*N numbers
row-major where number ``a*N + b`` is component b of the direction of voxel
axis a: the first three numbers are the unit direction of i (x, the fastest
axis), the next three that of j, then k.  As a matrix with the directions in
columns (ITK's ``GetDirection()``) the file holds its transpose.  Voxel ->
LPS: ``p = D @ diag(spacing) @ (i, j, k) + offset``; RAS+: flip x and y.

Several 3D blocks (ITK's 4D images and vector pixels): ``NDims = 4`` adds a 4th axis,
time (slowest in the file; its spacing, direction row and offset entry are the time
axis's and are not spatial), and ``ElementNumberOfChannels = C`` stores C components per
voxel, interleaved (fastest).  ``time=`` and ``channel=`` choose one block; an uncompressed
file is memory-mapped, so only the chosen block is read.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import (LPS_TO_RAS, MAX_HEADER_BYTES, Read, affine_from, choose_index,
                                      finite_numbers, inflate, no_axis, quote, xyz_to_zyx)

_MET_TYPES = {"MET_UCHAR": "u1", "MET_CHAR": "i1", "MET_USHORT": "u2", "MET_SHORT": "i2",
              "MET_UINT": "u4", "MET_INT": "i4", "MET_FLOAT": "f4", "MET_DOUBLE": "f8"}
_ORIGIN_KEYS = ("Offset", "Position", "Origin")
_MATRIX_KEYS = ("TransformMatrix", "Rotation", "Orientation")


def _header(path, where):
    """(header dict, byte offset after the ElementDataFile line)."""
    with open(path, "rb") as fh:
        blob = fh.read(MAX_HEADER_BYTES)
    header, pos = {}, 0
    while True:
        end = blob.find(b"\n", pos)
        line_end = len(blob) if end < 0 else end
        line = blob[pos:line_end].decode("latin-1").strip()
        pos = line_end + 1
        if line:
            key, sep, value = line.partition("=")
            if not sep:
                raise InputError(f"{where} has a header line {line[:40]!r} without '='; "
                                 "each header line must read 'Key = Value'")
            header[key.strip()] = value.strip()
            if key.strip() == "ElementDataFile":
                return header, pos
        if end < 0:
            raise InputError(f"{where} has no ElementDataFile line in its first "
                             f"{MAX_HEADER_BYTES} bytes; end the header with "
                             "'ElementDataFile = LOCAL' or the data file's name")


#: NDims up to this are read: 3 spatial axes and time.
MAX_NDIMS = 4


def read_metaimage(path, *, time=None, channel=None):
    """Read ``path``; ``time`` / ``channel`` choose a block of a 4D or vector image (see the module)."""
    where = f"MetaImage file {quote(path)}"
    header, data_start = _header(path, where)

    def flag(key):
        return str(header.get(key, "False")).lower() in ("true", "1", "yes")

    def whole(key, default):
        try:
            return int(header.get(key, default))
        except ValueError:
            raise InputError(f"{where} has {key} {header.get(key)!r}; it must be a whole "
                             "number") from None

    try:
        dims = [int(v) for v in header.get("DimSize", "").split()]
    except ValueError:
        dims = []
    ndims = whole("NDims", len(dims))
    if not dims or len(dims) != ndims or min(dims) < 1:
        raise InputError(f"{where} needs 'DimSize' with NDims whole numbers >= 1 (x y z); got "
                         f"DimSize {header.get('DimSize')!r}, NDims {header.get('NDims')!r}")
    channels = whole("ElementNumberOfChannels", 1)
    if channels < 1:
        raise InputError(f"{where} has ElementNumberOfChannels {channels}; it must be >= 1 "
                         "(fix the header)")
    if ndims > MAX_NDIMS:
        raise InputError(f"{where} has NDims {ndims}; up to {MAX_NDIMS} (x y z and time) can be "
                         "read: write one 3D or 4D image per file")
    etype = header.get("ElementType")
    if etype not in _MET_TYPES:
        raise InputError(f"{where} has ElementType {etype!r}; use one of MET_UCHAR, MET_USHORT, "
                         "MET_SHORT, MET_FLOAT (or MET_CHAR, MET_UINT, MET_INT, MET_DOUBLE)")
    msb = flag("ElementByteOrderMSB") or flag("BinaryDataByteOrderMSB")
    dt = np.dtype((">" if msb else "<") + _MET_TYPES[etype])
    if header.get("BinaryData", "True").lower() not in ("true", "1"):
        raise InputError(f"{where} stores ASCII data (BinaryData = False); convert it to binary")
    spacing_text = header.get("ElementSpacing", header.get("ElementSize"))
    spacing = None
    if spacing_text is not None:
        spacing = finite_numbers(spacing_text, ndims, where, "ElementSpacing")
        if min(spacing) <= 0:
            raise InputError(f"{where} has ElementSpacing {spacing_text!r}; each must be > 0")
    header_size = whole("HeaderSize", 0)
    if header_size < -1:
        raise InputError(f"{where} has HeaderSize {header_size}; it must be >= 0, or -1 (the data "
                         "are the file's last bytes)")
    data_path, data_where, offset = _data_file(path, where, header, data_start)
    picks = _picks(where, dims, channels, time, channel)
    arr = _payload(data_path, data_where, offset, header, flag("CompressedData"), dims + [channels],
                   dt, etype)
    data = _xyz_to_zyx_meta(arr, dims, channels, picks, where)
    affine = _affine(header, where, ndims, spacing)
    meta = {key: header[key] for key in (*_MATRIX_KEYS, *_ORIGIN_KEYS, "CenterOfRotation",
                                         "AnatomicalOrientation") if key in header}
    for option, (index, n) in picks.items():
        if n > 1 or {"time": time, "channel": channel}[option] is not None:
            meta.update({option: index, f"{option}_count": n})
    return Read(data, spacing=tuple(spacing[:3]) if spacing else None, affine=affine, meta=meta)


def _picks(where, dims, channels, time, channel):
    """``{option: (index, count)}`` of the chosen time point and channel."""
    counts = {"time": dims[3] if len(dims) > 3 else None,
              "channel": channels if channels > 1 else None}
    axes = {"time": "NDims 4: the 4th DimSize", "channel": "ElementNumberOfChannels"}
    picks = {}
    for option, value in (("time", time), ("channel", channel)):
        n = counts[option]
        if n is None:
            if value is not None:
                raise no_axis(where, option, f"DimSize {' '.join(map(str, dims))}, "
                                             f"ElementNumberOfChannels {channels}")
            continue
        picks[option] = (choose_index(where, option, value, n, axes[option]), n)
    return picks


def _xyz_to_zyx_meta(arr, dims, channels, picks, where):
    # C order [t, z, y, x, c]: the chosen block, then an x-first view, back to [z, y, x]
    # after the squeeze (a strided view of a memory map: nothing else is read).
    block = arr.reshape(dims[::-1] + [channels])[..., picks.get("channel", (0,))[0]]
    if len(dims) > 3:
        block = block[picks["time"][0]]
    return xyz_to_zyx(block.T, where)


def _data_file(path, where, header, data_start):
    datafile = header.get("ElementDataFile")
    if datafile.upper() == "LOCAL":
        return path, where, data_start
    if datafile.upper().startswith("LIST") or "%" in datafile or " " in datafile:
        raise InputError(f"{where} splits its data over several files (ElementDataFile "
                         f"{datafile!r}); merge them into one file first")
    data_path = path.parent / datafile
    if not data_path.is_file():
        raise InputError(f"{where} names data file {datafile!r}, which does not exist beside "
                         "it; put the data file next to the header or fix ElementDataFile")
    return data_path, f"MetaImage data file {quote(data_path)}", 0


def _payload(data_path, data_where, offset, header, compressed, dims, dt, etype):
    count = math.prod(dims)                       # dims: DimSize and the channel count
    expected = count * dt.itemsize
    header_size = int(header.get("HeaderSize", 0))
    size = data_path.stat().st_size
    shape = "x".join(map(str, dims[:-1])) + (f" x {dims[-1]} channels" if dims[-1] > 1 else "")
    if compressed:
        start = offset + max(header_size, 0)
        length = size - start
        if header.get("CompressedDataSize") is not None:
            try:
                length = min(length, int(header["CompressedDataSize"]))
            except ValueError:
                raise InputError(f"{data_where} has CompressedDataSize "
                                 f"{header['CompressedDataSize']!r}; it must be a whole number") from None
        with open(data_path, "rb") as fh:
            fh.seek(start)
            packed = fh.read(max(length, 0))
        raw = inflate(packed, expected, f"{data_where} (DimSize {shape} of {etype})",
                      label="CompressedData")
        return np.frombuffer(raw, dtype=dt, count=count)
    start = size - expected if header_size == -1 else offset + header_size
    if start < offset or size - start != expected:
        raise InputError(f"{data_where} has {max(size - max(start, offset), 0)} data bytes but "
                         f"DimSize {shape} of {etype} needs {expected}; check DimSize, "
                         "ElementType and HeaderSize")
    # Copy-on-write map: lazily read, writable, never written back.
    return np.asarray(np.memmap(data_path, dtype=dt, mode="c", offset=start, shape=(count,)))


def _affine(header, where, ndims, spacing):
    """Voxel -> RAS+ from TransformMatrix/Offset (ITK's LPS), or None when neither is given."""
    matrix_key = next((k for k in _MATRIX_KEYS if k in header), None)
    origin_key = next((k for k in _ORIGIN_KEYS if k in header), None)
    if (matrix_key is None and origin_key is None) or ndims < 3:
        return None
    rows = np.eye(3)
    if matrix_key is not None:
        full = finite_numbers(header[matrix_key], ndims * ndims, where, matrix_key)
        rows = np.array(full).reshape(ndims, ndims)[:3, :3]   # 4D: the time row and column dropped
    origin = np.zeros(3)
    if origin_key is not None:
        origin = np.array(finite_numbers(header[origin_key], ndims, where, origin_key)[:3])
    norms = np.linalg.norm(rows, axis=1)
    if not np.all(norms > 0):
        raise InputError(f"{where} has {matrix_key} {header[matrix_key]!r} with a zero direction; "
                         "fix the header")
    steps = rows / norms[:, None] * np.asarray(spacing[:3] if spacing else (1.0, 1.0, 1.0))[:, None]
    return affine_from(steps, origin, LPS_TO_RAS)
