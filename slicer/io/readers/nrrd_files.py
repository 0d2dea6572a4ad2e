"""NRRD: header through pynrrd, data read here (memory-mapped raw, bounded gzip/bzip2).

Orientation: ``space directions`` row a is the world step of axis a, ``space
origin`` the position of node 0, both in the frame named by ``space``
(converted to RAS+: LPS flips x and y).

A file with more than three axes (diffusion, time series, vector or colour images) has
three spatial ones, those with a space direction (or, without directions, of kind
``domain``/``space``), and others of one point each or chosen: an axis of kind ``time``
by ``time=``, any other (``list``, ``vector``, ``RGB-color``, ...) by ``channel=``.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import (IO_HINT, Read, affine_from, check_alloc, choose_index, inflate,
                                      no_axis, quote, reason, xyz_to_zyx)

#: Sign of each RAS axis in the patient spaces NRRD names (world_ras = diag(sign) @ world_space).
PATIENT_SPACES = {"right-anterior-superior": (1, 1, 1), "ras": (1, 1, 1),
                  "left-anterior-superior": (-1, 1, 1), "las": (-1, 1, 1),
                  "left-posterior-superior": (-1, -1, 1), "lps": (-1, -1, 1)}
PATIENT_SPACES.update({k + ("t" if len(k) == 3 else "-time"): v for k, v in PATIENT_SPACES.items()})
_ENCODINGS = {"raw": "raw", "gzip": "gzip", "gz": "gzip", "bzip2": "bzip2", "bz2": "bzip2",
              "ascii": "text", "text": "text", "txt": "text"}


def read_nrrd(path, *, time=None, channel=None):
    """Read ``path``; ``time`` / ``channel`` choose a block of a file with more than 3 axes."""
    where = f"NRRD file {quote(path)}"
    try:
        # deferred: optional extra (io), needed only for NRRD
        import nrrd
        from nrrd.reader import _TYPEMAP_NRRD2NUMPY  # deferred: optional extra (io)
    except ImportError:
        raise InputError(f"reading NRRD file {quote(path)} needs pynrrd, which is not installed; "
                         f"{IO_HINT}") from None
    with open(path, "rb") as fh:
        try:
            header = nrrd.read_header(fh)
            start = fh.tell()
        except Exception as exc:  # pynrrd raises several types for broken headers
            raise InputError(f"{where} cannot be read ({reason(exc)}); check that it is a valid "
                             "NRRD file") from None
    try:
        sizes = [int(v) for v in np.asarray(header["sizes"]).reshape(-1)]
        dtype = np.dtype(_TYPEMAP_NRRD2NUMPY[header["type"]])
    except (KeyError, TypeError, ValueError, OverflowError):
        raise InputError(f"{where} needs 'sizes' and a numeric 'type' (got sizes "
                         f"{header.get('sizes')!r}, type {header.get('type')!r}); fix the header") from None
    if not sizes or min(sizes) < 1:
        raise InputError(f"{where} has sizes {sizes}; each must be a whole number >= 1")
    if dtype.itemsize > 1:
        dtype = dtype.newbyteorder(">" if header.get("endian") == "big" else "<")
    spatial = _spatial_axes(header, sizes, where)
    index, chosen = _block(header, sizes, spatial, where, {"time": time, "channel": channel})
    arr = _read_data(path, where, header, start, sizes, dtype)
    data = xyz_to_zyx(arr.reshape(sizes[::-1]).T[index], where)
    affine, spacing, notes = _geometry(header, where, spatial)
    meta = {"nrrd_header": {k: v for k, v in header.items() if k not in ("data file", "datafile")},
            **chosen}
    if header.get("space") is not None:
        meta["space"] = header["space"]
    return Read(data, spacing=spacing, affine=affine, meta=meta, notes=notes)


def _spatial_axes(header, sizes, where):
    """The three spatial axes (file order): with a space direction, else of a domain kind."""
    if len(sizes) <= 3:
        return list(range(len(sizes)))
    rows = header.get("space directions")
    kinds = [str(k).lower() for k in header.get("kinds") or []]
    if rows is not None and np.ndim(rows) == 2 and len(rows) == len(sizes):
        axes = [a for a, row in enumerate(np.asarray(rows, np.float64)) if np.all(np.isfinite(row))]
        why = "a space direction"
    elif len(kinds) == len(sizes):
        axes = [a for a, k in enumerate(kinds) if k in ("domain", "space")]
        why = "kind domain or space"
    else:
        axes, why = [0, 1, 2], None
    if len(axes) != 3:
        raise InputError(f"{where} has {len(sizes)} axes (sizes {sizes}) of which {len(axes)} have "
                         f"{why}; a volume needs exactly 3 spatial axes: fix the header")
    return axes


def _block(header, sizes, spatial, where, picks):
    """The index of the chosen block into the [axis 0, axis 1, ...] array, and the choices."""
    kinds = [str(k).lower() for k in header.get("kinds") or []]
    if len(kinds) != len(sizes):
        kinds = ["unknown"] * len(sizes)
    index = [slice(None) if a in spatial else 0 for a in range(len(sizes))]
    chosen, axes = {}, {}                   # option -> (axis, points), the largest of its kind
    for a, n in enumerate(sizes):
        if a in spatial:
            continue
        option = "time" if kinds[a] == "time" else "channel"
        if n > 1 and axes.get(option, (None, 1))[1] > 1:
            raise InputError(f"{where} has axes {axes[option][0]} and {a} that both hold several "
                             f"{option} points; only one time and one channel axis can be chosen")
        if n > 1 or option not in axes:
            axes[option] = (a, n)
    for option, value in picks.items():
        if value is not None and option not in axes:
            raise no_axis(where, option, f"sizes {sizes}")
    for option, (a, n) in axes.items():
        index[a] = choose_index(where, option, picks[option], n, f"axis {a}, kind {kinds[a]}")
        if n > 1 or picks[option] is not None:
            chosen.update({option: index[a], f"{option}_count": n})
    return tuple(index), chosen


def _read_data(path, where, header, start, sizes, dtype):
    encoding = _ENCODINGS.get(str(header.get("encoding", "raw")).lower())
    if encoding is None:
        raise InputError(f"{where} has encoding {header.get('encoding')!r}; use raw, gzip or bzip2")
    need = math.prod(sizes) * dtype.itemsize
    datafile = header.get("data file", header.get("datafile"))
    source, offset = path, start
    if datafile is not None:
        if not isinstance(datafile, str) or datafile.upper().startswith("LIST") or "%" in datafile \
                or " " in datafile.strip():
            raise InputError(f"{where} splits its data over several files ({datafile!r}); merge "
                             "them into one file first")
        source, offset = path.parent / datafile, 0
        if not source.is_file():
            raise InputError(f"{where} names data file {datafile!r}, which does not exist beside it")
    try:
        line_skip = int(header.get("line skip", header.get("lineskip", 0)))
        byte_skip = int(header.get("byte skip", header.get("byteskip", 0)))
    except (TypeError, ValueError):
        raise InputError(f"{where} has a line skip or byte skip that is not a whole number") from None
    if line_skip < 0 or byte_skip < -1 or (byte_skip == -1 and encoding != "raw"):
        raise InputError(f"{where} has line skip {line_skip}, byte skip {byte_skip}; line skip "
                         "must be >= 0 and byte skip >= 0 (or -1 for raw data)")
    with open(source, "rb") as fh:
        fh.seek(offset)
        for _ in range(line_skip):
            fh.readline(1 << 20)
        offset = fh.tell()
    size = source.stat().st_size
    if encoding == "raw":
        offset = size - need if byte_skip == -1 else offset + byte_skip
        if offset < 0 or size - offset < need:
            raise InputError(f"{where} has {max(size - offset, 0)} data bytes but sizes "
                             f"{'x'.join(map(str, sizes))} of {header['type']} need {need}; the "
                             "data are truncated or the header is wrong")
        return np.asarray(np.memmap(source, dtype=dtype, mode="c", offset=offset, shape=(math.prod(sizes),)))
    check_alloc(need, where)
    if encoding == "text":
        return _read_text(source, offset, sizes, dtype, where)
    with open(source, "rb") as fh:
        fh.seek(offset)
        payload = fh.read()
    raw = inflate(payload, byte_skip + need, where, kind=encoding, label=f"encoding {encoding}")
    return np.frombuffer(raw, dtype=dtype, offset=byte_skip, count=math.prod(sizes))


def _read_text(source, offset, sizes, dtype, where):
    count = math.prod(sizes)
    if count > source.stat().st_size:   # every value takes at least 2 characters
        raise InputError(f"{where} claims {count} ASCII values, more than its data can hold")
    with open(source, "rb") as fh:
        fh.seek(offset)
        text = fh.read().decode("latin-1")
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError:
        raise InputError(f"{where} has ASCII data that are not all numbers; fix the file") from None
    if values.size != count:
        raise InputError(f"{where} has {values.size} ASCII values but its sizes need {count}")
    return values.astype(dtype.newbyteorder("="))


def _geometry(header, where, spatial):
    """(affine or None, spacing or None, notes) from the orientation fields of the spatial axes."""
    directions = header.get("space directions")
    if directions is None:
        spacings = header.get("spacings")
        if spacings is None:
            return None, None, []
        values = np.asarray(spacings, dtype=np.float64).reshape(-1)
        values = [float(v) for v in (values[spatial] if values.size > max(spatial) else values[:3])]
        if len(values) < 3 or not all(math.isfinite(v) and v > 0 for v in values):
            raise InputError(f"{where} has spacings {values}; the first three must be finite "
                             "lengths > 0: fix the header (or delete the field and pass --spacing)")
        return None, tuple(values), []
    rows = np.asarray(directions, dtype=np.float64)
    if rows.ndim == 2 and rows.shape[0] > max(spatial):
        rows = rows[spatial]
    if rows.ndim != 2 or rows.shape[0] < 3 or rows.shape[1] != 3 or not np.all(np.isfinite(rows[:3])):
        raise InputError(f"{where} has space directions {rows.tolist()}; the three spatial axes "
                         "need finite 3D vectors (NaN or 'none' leaves the voxel size unknown): fix "
                         "the header")
    origin = np.asarray(header.get("space origin", np.zeros(3)), dtype=np.float64).reshape(-1)
    if origin.size != 3 or not np.all(np.isfinite(origin)):
        raise InputError(f"{where} has space origin {origin.tolist()}; it must be 3 finite numbers")
    space = str(header.get("space", "")).lower()
    notes = []
    sign = PATIENT_SPACES.get(space)
    if sign is None:
        notes.append(f"space {header.get('space', 'unnamed')!r} is not a patient frame; its axes "
                     "are taken as right, anterior, superior")
        sign = (1, 1, 1)
    flip = np.diag([*map(float, sign), 1.0])
    return affine_from(rows[:3], origin, flip), None, notes
