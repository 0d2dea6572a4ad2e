"""Small MINC 1 files (netCDF classic, as the MINC tools write them) for the reader tests and fuzz,
written with the netCDF writer nibabel ships (``nibabel.externals.netcdf``)."""
import gzip
import tempfile
from pathlib import Path

import numpy as np


def write_minc1(path, data, *, step=(0.5, 0.75, 2.0), start=(10.0, 20.0, 30.0), cosines=None,
                real_range=None, extra="time"):
    """Write ``data[z, y, x]`` (or ``[t, z, y, x]``, the 4th dimension named ``extra``).

    ``cosines``: the x, y, z axes' direction cosines (rows; identity by default);
    ``real_range``: the (image-min, image-max) that the stored range maps to (default: the
    stored range itself, values unscaled).  A ``.gz`` path is gzip-compressed.
    """
    from nibabel.externals.netcdf import netcdf_file  # deferred: nibabel is an optional extra (io)

    target = str(path)[:-3] if str(path).endswith(".gz") else str(path)
    f = netcdf_file(target, "w")
    dims = ([extra] if data.ndim == 4 else []) + ["zspace", "yspace", "xspace"]
    for name, n in zip(dims, data.shape):
        f.createDimension(name, n)
    if data.ndim == 4:                     # MINC gives every dimension its variable
        v = f.createVariable(extra, "d", ())
        v.step, v.start, v.spacing, v.alignment = 1.0, 0.0, b"regular__", b"centre"
    cos = np.eye(3) if cosines is None else np.asarray(cosines, float)
    for a, name in enumerate(("xspace", "yspace", "zspace")):
        v = f.createVariable(name, "i", ())
        v.step, v.start, v.direction_cosines = step[a], start[a], cos[a]
        v.spacing, v.alignment = b"regular__", b"centre"
    image = f.createVariable("image", data.dtype.char, tuple(dims))
    image[:] = data
    image.signtype = b"signed__"
    image.valid_range = np.array([data.min(), data.max()], data.dtype)
    lo, hi = (float(data.min()), float(data.max())) if real_range is None else real_range
    for name, value in (("image-min", lo), ("image-max", hi)):
        f.createVariable(name, "d", ()).data[...] = value
    f.close()
    if str(path).endswith(".gz"):
        with open(target, "rb") as src, gzip.open(str(path), "wb") as dst:
            dst.write(src.read())


def minc1_bytes(data):
    """The bytes of :func:`write_minc1`'s file of ``data`` (the fuzz cases damage them)."""
    with tempfile.TemporaryDirectory() as folder:
        write_minc1(Path(folder) / "v.mnc", data)
        return (Path(folder) / "v.mnc").read_bytes()
