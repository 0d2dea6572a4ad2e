"""Bare x-fastest arrays: shape, dtype and spacing from arguments, a JSON sidecar or the name."""
from __future__ import annotations

import re

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import Read, load_json, quote

#: Names accepted for a raw file's element type (file names, sidecars, ``dtype=``).
DTYPE_NAMES = {
    "uint8": "u1", "u8": "u1", "uchar": "u1", "ubyte": "u1",
    "int8": "i1", "i8": "i1", "char": "i1",
    "uint16": "u2", "u16": "u2", "ushort": "u2",
    "int16": "i2", "i16": "i2", "short": "i2",
    "uint32": "u4", "u32": "u4", "int32": "i4", "i32": "i4",
    "float32": "f4", "f32": "f4", "float": "f4",
    "float64": "f8", "f64": "f8", "double": "f8",
}
DTYPE_NAMES.update({code: code for code in ("u1", "i1", "u2", "i2", "u4", "i4", "f4", "f8")})

_NAME_PATTERN = re.compile(r"(\d+)x(\d+)x(\d+)(?:[_\-.]([a-z]+\d*))?", re.IGNORECASE)
_SIDECAR_KEYS = ("shape", "dtype", "spacing", "endian", "offset", "name")


def _sidecar(path):
    for candidate in (path.with_name(path.name + ".json"), path.with_suffix(".json")):
        if candidate.is_file():
            info = load_json(candidate)
            if not isinstance(info, dict):
                raise InputError(f"sidecar {quote(candidate)} must hold a JSON object with keys "
                                 f"{', '.join(_SIDECAR_KEYS)}")
            unknown = sorted(set(info) - set(_SIDECAR_KEYS))
            if unknown:
                raise InputError(f"sidecar {quote(candidate)} has unknown key(s) {unknown}; "
                                 f"the keys are {', '.join(_SIDECAR_KEYS)}")
            _check_sidecar_types(info, candidate)
            return info, candidate
    return {}, None


def _check_sidecar_types(info, path):
    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)

    def is_num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    kinds = {"shape": ("a list of three whole numbers [x, y, z]",
                       lambda v: isinstance(v, list) and all(map(is_int, v))),
             "dtype": ("a string such as \"uint16\"", lambda v: isinstance(v, str)),
             "spacing": ("a list of three numbers [sx, sy, sz]",
                         lambda v: isinstance(v, list) and all(map(is_num, v))),
             "endian": ("\"little\" or \"big\"", lambda v: isinstance(v, str)),
             "offset": ("a whole number of bytes >= 0", lambda v: is_int(v) and v >= 0),
             "name": ("a string", lambda v: isinstance(v, str))}
    for key, value in info.items():
        text, ok = kinds[key]
        if not ok(value):
            raise InputError(f"sidecar {quote(path)} has {key} {json_text(value)}; it must be "
                             f"{text}")


def json_text(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _from_name(path):
    """Shape (x, y, z) and dtype from a name like ``head_256x256x128_uint8.raw``."""
    found = None
    for match in _NAME_PATTERN.finditer(path.name):
        found = match
    if found is None:
        return None, None
    dims = tuple(int(v) for v in found.groups()[:3])
    word = found.group(4)
    dtype = word.lower() if word and word.lower() in DTYPE_NAMES else None
    if dtype is None:
        # The dtype may stand elsewhere in the name (head_uint16_256x256x128.raw).
        words = re.split(r"[_\-.]", path.name.lower())
        dtype = next((w for w in words if w in DTYPE_NAMES), None)
    return dims, dtype


def _raw_dtype(dtype, endian, where):
    if isinstance(dtype, str):
        name = dtype.lower()
    else:
        try:
            name = np.dtype(dtype).name
        except TypeError:
            name = None
    if name not in DTYPE_NAMES:
        raise InputError(f"dtype {dtype!r} of {where} is unknown; use one of uint8, uint16, int16, "
                         "float32 (or int8, uint32, int32, float64, converted on load)")
    if endian not in ("little", "big"):
        raise InputError(f"endian {endian!r} of {where} is unknown; use \"little\" or \"big\"")
    return np.dtype(("<" if endian == "little" else ">") + DTYPE_NAMES[name])


def read_raw(path, *, shape=None, dtype=None, spacing=None, endian=None):
    where = f"raw file {quote(path)}"
    info, sidecar = _sidecar(path)
    name_shape, name_dtype = _from_name(path)
    shape = shape if shape is not None else info.get("shape", name_shape)
    dtype = dtype if dtype is not None else info.get("dtype", name_dtype)
    endian = endian if endian is not None else info.get("endian", "little")
    offset = info.get("offset", 0)
    if shape is None or dtype is None:
        missing = " and ".join(w for w, v in (("shape", shape), ("dtype", dtype)) if v is None)
        raise InputError(f"{where} does not say its {missing}; pass --shape X Y Z / --dtype "
                         "(shape=, dtype=), add a JSON sidecar or name it like "
                         "name_256x256x128_uint8.raw")
    try:
        dims = tuple(int(v) for v in shape)
        ok = len(dims) == 3 and all(int(v) == v for v in shape) and min(dims) >= 1
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise InputError(f"shape {shape!r} of {where} must be three positive whole numbers x y z")
    dt = _raw_dtype(dtype, endian, where)
    nx, ny, nz = dims
    expected = nx * ny * nz * dt.itemsize
    actual = path.stat().st_size - offset
    if actual != expected:
        raise InputError(
            f"{where} has {actual} data bytes but shape {nx}x{ny}x{nz} of {dt.name} needs {expected} "
            f"({nx}*{ny}*{nz}*{dt.itemsize}{f', after an offset of {offset}' if offset else ''}); "
            "check the shape, dtype and offset")
    # Copy-on-write map: read lazily, never written back.
    data = np.asarray(np.memmap(path, dtype=dt, mode="c", offset=offset, shape=(nz, ny, nx)))
    file_spacing = spacing if spacing is not None else info.get("spacing")
    meta = {"raw_dtype": dt.str, "offset": offset}
    if sidecar is not None:
        meta["sidecar"] = str(sidecar)
        if info.get("name"):
            meta["name"] = str(info["name"])
    return Read(data, spacing=file_spacing, meta=meta)
