"""Volume file readers and :func:`load_volume`, the one entry point.

Every reader returns the data as ``[z, y, x]`` (x the file's fastest axis),
an affine voxel (i, j, k) -> RAS+ patient millimetres where the format has an
orientation (NIfTI, NRRD, MetaImage, DICOM) and None where it has none (npy,
npz, raw, TIFF), and turns every failure into one ``InputError`` naming the
file.  Sizes claimed by headers are checked against the file and the
available memory before anything is allocated; compressed data inflate with
a bound.  See docs/volumes.md.
"""
from __future__ import annotations

import os
from pathlib import Path

from preint.errors import InputError

from slicer.numeric.unshear import shear_angle, unshear
from slicer.model.volume import Volume, check_spacing
from slicer.io.readers import metaimage, mgh, minc, nifti, nrrd_files, numpy_files, vtk_image
from slicer.io.readers.common import Read, check_alloc, quote, reason
from slicer.io.readers.dicom import read_dicom
from slicer.io.readers.folders import folder_format
from slicer.io.readers.raw import DTYPE_NAMES, read_raw
from slicer.io.readers.tiff import read_tiff
from slicer.io.readers.zarr_files import is_zarr_location, read_zarr

__all__ = ["load_volume", "FORMATS", "DTYPE_NAMES"]

#: File suffixes by format (lower case; ``.nii.gz`` is matched as a whole).
FORMATS = {
    "npy": (".npy",), "npz": (".npz",), "raw": (".raw", ".bin", ".dat"),
    "nifti": (".nii", ".nii.gz"), "mgh": (".mgh", ".mgz"), "minc": (".mnc", ".mnc.gz"),
    "nrrd": (".nrrd", ".nhdr"),
    "metaimage": (".mhd", ".mha"),
    "dicom": (".dcm", ".dicom"), "tiff": (".ome.tif", ".ome.tiff", ".tif", ".tiff"),
    "zarr": (".zarr",), "vti": (".vti",), "pvti": (".pvti",), "vtk": (".vtk",),
}
#: Options of Zarr / OME-Zarr locations (slicer.io.readers.zarr_files.read_zarr).
ZARR_OPTIONS = ("channel", "time", "level")
#: Formats besides Zarr whose files may hold several 3D blocks, chosen by channel= / time=.
BLOCK_FORMATS = ("nifti", "mgh", "minc", "nrrd", "metaimage", "vti", "pvti", "dicom")


def load_volume(path, *, shape=None, dtype=None, spacing=None, endian=None, name=None,
                series=None, **zarr_options):
    """Read a volume file, a DICOM series folder, a folder of TIFF slices or a Zarr store.

    Parameters
    ----------
    path : str or Path
        ``.npy``, ``.npz``, ``.raw``/``.bin``/``.dat``, ``.nii``/``.nii.gz``
        (needs nibabel), FreeSurfer ``.mgh``/``.mgz`` and MINC ``.mnc`` (need nibabel),
        ``.nrrd``/``.nhdr`` (needs pynrrd), ``.mhd``/``.mha``, VTK image data
        ``.vti``/``.pvti``/``.vtk``, ``.tif``/``.tiff`` (needs tifffile), ``.dcm`` or a folder of DICOM
        slices or of TIFF slices (needs pydicom / tifffile), a Zarr / OME-Zarr
        folder (``.zarr`` or one holding ``zarr.json``/``.zarray``/``.zattrs``)
        or a URL such as ``http://host/image.zarr`` or ``memory://x`` (needs
        the zarr extra; read lazily).  A file with another suffix is read as
        raw when ``shape`` is given.
    shape : (nx, ny, nz) ints, optional
        Raw files only: node counts, x fastest in the file.
    dtype : str, optional
        Raw files only: element type (``uint8``, ``uint16``, ``int16``,
        ``float32``, ... see ``DTYPE_NAMES``).
    spacing : (sx, sy, sz) float, optional
        World units per node; overrides the file's spacing (a note records it).
        For oriented files the directions and the position of node 0 are kept.
    endian : {"little", "big"}, optional
        Raw files only (default little).
    name : str, optional
        Label for the volume (default: the file name without suffixes).
    series : str, optional
        DICOM only: the SeriesInstanceUID to read from a folder holding several
        series (the error for such a folder lists them).
    zarr_options : channel=, time=, level=
        The channel (index, or an OME-Zarr label) and time point of a Zarr, 4D/5D NIfTI,
        MGH, NRRD or MetaImage file or multi-phase DICOM series (docs/volumes.md, "4D and 5D
        files"); a Zarr pyramid level to read alone (default: all, chosen per frame).

    Returns
    -------
    Volume
        ``oriented`` with ``affine`` voxel -> RAS+ mm for NIfTI, MGH, NRRD,
        MetaImage (with TransformMatrix/Offset) and DICOM; unoriented otherwise.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"load_volume needs a file or folder path (str or Path), got "
                         f"{type(path).__name__}; for an array use slicer.Volume(data, spacing=...)")
    if _check_zarr_options(path, zarr_options):
        return _zarr(path, shape, dtype, endian, series, spacing=spacing, name=name, **zarr_options)
    path = Path(path)
    fmt = _check_path(path, shape, dtype, endian, series)
    block = _check_block_options(path, fmt, zarr_options)
    try:
        got = _dispatch(fmt, path, shape=shape, dtype=dtype, spacing=spacing, endian=endian,
                        series=series, block=block)
    except OSError as exc:
        raise InputError(f"volume file {quote(path)} cannot be read ({exc.strerror or reason(exc)}); "
                         "check that it exists and its permissions allow reading") from None
    except MemoryError:
        raise InputError(f"volume file {quote(path)} does not fit in memory; crop or downsample "
                         "it before loading") from None
    return _volume(got, fmt, path, spacing, name)


def _check_zarr_options(path, options):
    """True when ``path`` is a Zarr location; refuses unknown options and Zarr options elsewhere."""
    unknown = sorted(set(options) - set(ZARR_OPTIONS))
    if unknown:
        raise TypeError(f"load_volume() got unexpected keyword argument(s) {', '.join(unknown)}")
    if _is_url(path) or _format_of_zarr(path):
        return True
    if options.get("level") is not None:
        raise InputError(f"option level is only for Zarr / OME-Zarr stores, but {quote(path)} "
                         "is not one; leave level out")
    return False


def _check_block_options(path, fmt, options):
    """``{"time": .., "channel": ..}`` for a :data:`BLOCK_FORMATS` file; refuses them elsewhere."""
    block = {k: options.get(k) for k in ("time", "channel")}
    given = [k for k, v in block.items() if v is not None]
    if given and fmt not in BLOCK_FORMATS:
        raise InputError(f"option {given[0]} is only for Zarr / OME-Zarr stores, NIfTI, MGH, "
                         f"MINC, NRRD, MetaImage, VTK .vti/.pvti and DICOM, but {quote(path)} is "
                         f"{fmt}; leave {given[0]} out")
    return block if fmt in BLOCK_FORMATS else {}


def _is_url(path):
    return isinstance(path, str) and "://" in path


def _format_of_zarr(path):
    return is_zarr_location(path)


def _zarr(path, shape, dtype, endian, series, **options):
    for option, value in (("shape", shape), ("dtype", dtype), ("endian", endian), ("series", series)):
        if value is not None:
            raise InputError(f"option {option} is not for Zarr stores, but {quote(path)} is one and "
                             f"describes itself; leave {option} out")
    if not _is_url(path) and not Path(path).exists():
        raise InputError(f"volume file {quote(path)} does not exist; check the path")
    return read_zarr(path, **options)


def _volume(got, fmt, path, spacing, name):
    """The Volume of a reader's result, with the spacing override and its notes."""
    got = _unsheared(got, path)
    notes = list(got.notes)
    if spacing is not None:
        spacing = check_spacing(spacing, f"volume file {quote(path)}")
        if fmt != "raw" and (got.spacing is not None or got.affine is not None):
            notes.append(f"spacing {tuple(spacing)} given overrides the file's")
    meta = {**got.meta, "format": fmt}
    use = spacing if spacing is not None else got.spacing
    if got.affine is None and use is None and fmt != "raw":
        notes.append("the file gives no spacing; 1 is used (pass spacing= / --spacing)")
    if got.affine is not None:
        meta["affine"] = got.affine
    vol = Volume(got.data, spacing=use, affine=got.affine,
                 name=name or meta.pop("name", None) or _stem(path), source=str(path),
                 metadata=meta, notes=notes)
    if vol.oriented:
        vol.metadata["orientation"] = vol.axis_codes
    return vol


def _unsheared(got, path):
    """``got`` with a sheared grid (gantry tilt) resampled onto a rectilinear one (slicer.numeric.unshear),
    the note saying so among its notes."""
    if got.affine is None or not shear_angle(got.affine):
        return got
    what = "volume folder" if path.is_dir() else "volume file"      # a DICOM series' folder
    data, affine, note = unshear(got.data, got.affine, where=f"{what} {quote(path)}",
                                 memory_check=check_alloc)
    return Read(data, spacing=None, affine=affine, meta={**got.meta, "sheared_affine": got.affine},
                notes=[*got.notes, note])


def _check_path(path, shape, dtype, endian, series):
    if not path.exists():
        raise InputError(f"volume file {quote(path)} does not exist; check the path")
    fmt = _format_of(path)
    if fmt is None and shape is not None and not path.is_dir():
        fmt = "raw"
    if fmt is None:
        known = ", ".join(s for suffixes in FORMATS.values() for s in suffixes)
        raise InputError(f"volume file {quote(path)} has an unknown suffix; use one of {known} "
                         "(or give shape=/--shape to read it as raw)")
    if fmt != "raw":
        for option, value in (("shape", shape), ("dtype", dtype), ("endian", endian)):
            if value is not None:
                raise InputError(f"option {option} is only for raw files, but {quote(path)} is "
                                 f"{fmt} and describes itself; leave {option} out")
    if series is not None and fmt != "dicom":
        raise InputError(f"option series is only for DICOM, but {quote(path)} is {fmt}; leave "
                         "it out")
    return fmt


def _dispatch(fmt, path, *, shape, dtype, spacing, endian, series, block):
    if fmt == "raw":
        return read_raw(path, shape=shape, dtype=dtype, spacing=spacing, endian=endian)
    if fmt == "dicom":
        return read_dicom(path, series=series, **block)
    if fmt == "tiff":
        return read_tiff(path)
    readers = {"npy": numpy_files.read_npy, "npz": numpy_files.read_npz,
               "nifti": nifti.read_nifti, "mgh": mgh.read_mgh, "minc": minc.read_minc,
               "nrrd": nrrd_files.read_nrrd,
               "metaimage": metaimage.read_metaimage, "vti": vtk_image.read_vti,
               "pvti": vtk_image.read_pvti, "vtk": vtk_image.read_legacy_vtk}
    return readers[fmt](path, **block)      # block: {} except for BLOCK_FORMATS


def _format_of(path):
    if path.is_dir():
        return folder_format(path)
    lower = path.name.lower()
    for fmt, suffixes in FORMATS.items():
        if any(lower.endswith(s) for s in suffixes):
            return fmt
    return None


def _stem(path):
    name = path.name
    for suffixes in FORMATS.values():
        for suffix in sorted(suffixes, key=len, reverse=True):
            if name.lower().endswith(suffix):
                return name[: -len(suffix)]
    return path.stem
