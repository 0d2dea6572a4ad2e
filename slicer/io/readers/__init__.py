"""Volume file readers and :func:`load_volume`, the one entry point.

Every reader returns the data as ``[z, y, x]`` (x the file's fastest axis),
an affine voxel (i, j, k) -> RAS+ patient millimetres where the format has an
orientation (NIfTI, NRRD, MetaImage, DICOM) and None where it has none (npy,
npz, raw, TIFF), and turns every failure into one ``InputError`` naming the
file.  Sizes claimed by headers are checked against the file and the
available memory before anything is allocated; compressed data inflate with
a bound.  See docs/volumes.md.

The formats are one table, :data:`READERS` (a :class:`Reader` per format: its suffixes, its
reader, the options it takes, how a folder or store of it is recognised; the built-in ones at
the end of this module).  :data:`FORMATS`, :data:`BLOCK_FORMATS`, the dispatch of
:func:`load_volume` and the messages that list formats all come from it, so a new format is
one :func:`register_reader` call (and its reader).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

from preint.errors import InputError

from slicer.numeric.unshear import shear_angle, unshear
from slicer.model.volume import Volume, check_spacing
from slicer.io.readers import metaimage, mgh, minc, nifti, nrrd_files, numpy_files, vtk_image
from slicer.io.readers.common import Read, check_alloc, quote, reason
from slicer.io.readers.dicom import read_dicom
from slicer.io.readers.folders import folder_files, holds_dicom, no_volume_in
from slicer.io.readers.raw import DTYPE_NAMES, read_raw
from slicer.io.readers.tiff import read_tiff
from slicer.io.readers.zarr_files import is_zarr_location, read_zarr

__all__ = ["load_volume", "FORMATS", "BLOCK_FORMATS", "DTYPE_NAMES", "READERS", "Reader",
           "register_reader", "unregister_reader"]

#: load_volume's own options that only some formats take (:attr:`Reader.options`), in the order
#: they are checked.
FORMAT_OPTIONS = ("shape", "dtype", "endian", "series")
#: The options choosing one 3D block of a file holding several (:attr:`Reader.blocks`).
BLOCK_OPTIONS = ("time", "channel")


@dataclass(frozen=True)
class Reader:
    """One format of :data:`READERS`: how :func:`load_volume` recognises and reads it.

    Parameters
    ----------
    name : str
        ``Volume.metadata["format"]``, and what messages call a file of this format.
    suffixes : tuple of str
        Lower-case endings of its file names (``.nii.gz`` is matched whole).
    read : callable
        ``read(path, **kw)`` -> :class:`~slicer.io.readers.common.Read`; ``kw``: the
        :attr:`options` and, where :attr:`blocks`, ``time`` and ``channel``.  A
        :attr:`location` reader is given the location, ``spacing``, ``name`` and the options
        given, and returns the Volume itself.
    label : str
        Its name in messages that list formats (readers with one label are listed once).
    blocks : bool
        Its files may hold several 3D blocks, chosen by ``time=`` / ``channel=``.
    options : tuple of str
        The further :func:`load_volume` options its ``read`` takes (from
        :data:`FORMAT_OPTIONS` and ``spacing``; a location reader's own ones, such as Zarr's
        ``level``).
    describes_itself : bool
        False for bytes the caller describes (raw): that reader reads a file of any suffix
        when ``shape`` is given, and its spacing given is the description, not an override.
    slices : bool
        A folder holding files with these suffixes is a stack of slices it reads.
    folder : callable, optional
        ``folder(path) -> bool``: it reads this folder (asked when no :attr:`slices` reader
        claimed the folder's files; it may search the folder's tree).
    location : callable, optional
        ``location(path) -> bool``: a store (a folder or a URL) it opens itself, recognised
        before the path is looked at.
    """

    name: str
    suffixes: tuple
    read: Callable
    label: str = ""
    blocks: bool = False
    options: tuple = ()
    describes_itself: bool = True
    slices: bool = False
    folder: Callable | None = None
    location: Callable | None = None


_READERS = {}
#: Every format load_volume reads, by name, in the order suffixes are matched (a read-only view).
READERS = MappingProxyType(_READERS)
#: File suffixes by format (lower case; ``.nii.gz`` is matched as a whole), from :data:`READERS`.
FORMATS = {}
#: Formats besides Zarr whose files may hold several 3D blocks, chosen by channel= / time=
#: (from :data:`READERS`).
BLOCK_FORMATS = ()


def register_reader(reader):
    """Add a format to :data:`READERS`, after those there (whose suffixes match first).

    Parameters
    ----------
    reader : Reader

    Returns
    -------
    Reader
        ``reader``.

    Raises
    ------
    ValueError
        For a name or suffix registered already, a suffix that is not lower case starting with
        ".", or an option :func:`load_volume` does not have.
    """
    _check_reader(reader)
    _READERS[reader.name] = reader
    _derive()
    return reader


def unregister_reader(name):
    """Remove the format ``name`` added by :func:`register_reader` (the built-in ones stay).

    Returns
    -------
    Reader
        The reader removed.
    """
    if name not in _READERS or name in {r.name for r in _BUILT_IN}:
        added = [r for r in _READERS if r not in {b.name for b in _BUILT_IN}]
        raise ValueError(f"no format {name!r} was added by register_reader; added: "
                         f"{', '.join(added) or 'none'}")
    reader = _READERS.pop(name)
    _derive()
    return reader


def _check_reader(reader):
    if not isinstance(reader, Reader):
        raise TypeError(f"register_reader needs a slicer.io.readers.Reader, got "
                        f"{type(reader).__name__}")
    if reader.name in _READERS:
        raise ValueError(f"a format named {reader.name!r} is registered already")
    if not isinstance(reader.suffixes, tuple):
        raise ValueError(f"suffixes of format {reader.name!r} must be a tuple of str")
    taken = {s: r.name for r in _READERS.values() for s in r.suffixes}
    for suffix in reader.suffixes:
        if not (isinstance(suffix, str) and suffix.startswith(".") and suffix == suffix.lower()):
            raise ValueError(f"suffix {suffix!r} of format {reader.name!r} must be lower case and "
                             "start with '.'")
        if suffix in taken:
            raise ValueError(f"suffix {suffix} of format {reader.name!r} is {taken[suffix]}'s already")
    unknown = set(reader.options) - {*FORMAT_OPTIONS, "spacing"}
    if reader.location is None and unknown:
        raise ValueError(f"format {reader.name!r} takes option(s) {', '.join(sorted(unknown))}, "
                         f"which load_volume does not have; choose from {', '.join(FORMAT_OPTIONS)}, "
                         "spacing")


def _derive():
    """:data:`FORMATS` and :data:`BLOCK_FORMATS` anew from the table (FORMATS in place: other
    modules import it by name)."""
    global BLOCK_FORMATS
    FORMATS.clear()
    FORMATS.update((r.name, r.suffixes) for r in _READERS.values())
    blocks = [r for r in _READERS.values() if r.blocks and r.location is None]
    BLOCK_FORMATS = tuple(r.name for r in sorted(blocks, key=_listing_order))


def _listing_order(reader):
    """Messages list stores first, then file formats, then the formats of folders."""
    return (reader.location is None) + (reader.slices or reader.folder is not None)


def _labels(readers):
    """"A, B and C": the readers' labels in :func:`_listing_order`, each once."""
    labels = list(dict.fromkeys(r.label or r.name for r in sorted(readers, key=_listing_order)))
    return labels[0] if len(labels) == 1 else f"{', '.join(labels[:-1])} and {labels[-1]}"


def load_volume(path, *, shape=None, dtype=None, spacing=None, endian=None, name=None,
                series=None, **options):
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
        the zarr extra; read lazily); or a format added with :func:`register_reader`.  A file
        with another suffix is read as raw when ``shape`` is given.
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
    options : channel=, time=, level=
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
    described = dict(zip(FORMAT_OPTIONS, (shape, dtype, endian, series)))
    store = _store_reader(path, options)
    if store is not None:
        return _open_store(store, path, described, spacing=spacing, name=name, options=options)
    path = Path(path)
    reader = _check_path(path, described)
    block = _check_block_options(path, reader, options)
    got = _read(reader, path, {**described, "spacing": spacing}, block)
    return _volume(got, reader, path, spacing, name)


def _read(reader, path, given, block):
    """``reader.read`` with the options it takes from ``given``; OSError and MemoryError one
    InputError."""
    try:
        return reader.read(path, **{k: given[k] for k in reader.options}, **block)
    except OSError as exc:
        raise InputError(f"volume file {quote(path)} cannot be read ({exc.strerror or reason(exc)}); "
                         "check that it exists and its permissions allow reading") from None
    except MemoryError:
        raise InputError(f"volume file {quote(path)} does not fit in memory; crop or downsample "
                         "it before loading") from None


def _store_reader(path, options):
    """The :attr:`Reader.location` reader of ``path`` (Zarr), or None; refuses unknown options
    and a store's own options elsewhere."""
    stores = [r for r in _READERS.values() if r.location is not None]
    own = list(dict.fromkeys(o for r in stores for o in r.options))
    unknown = sorted(set(options) - {*BLOCK_OPTIONS, *own})
    if unknown:
        raise TypeError(f"load_volume() got unexpected keyword argument(s) {', '.join(unknown)}")
    store = next((r for r in stores if r.location(path)), None)
    given = [o for o in own if options.get(o) is not None]
    if store is None and given:
        owners = [r for r in stores if given[0] in r.options]
        raise InputError(f"option {given[0]} is only for {_labels(owners)}, but {quote(path)} is "
                         f"not one; leave {given[0]} out")
    return store


def _open_store(reader, path, described, *, spacing, name, options):
    """The Volume ``reader`` opens at ``path``; refuses the options of files (a store describes
    itself) and a missing local path."""
    for option, value in described.items():
        if value is not None and option not in reader.options:
            raise InputError(f"option {option} is not for {reader.name.capitalize()} stores, but "
                             f"{quote(path)} is one and describes itself; leave {option} out")
    if not _is_url(path) and not Path(path).exists():
        raise InputError(f"volume file {quote(path)} does not exist; check the path")
    return reader.read(path, spacing=spacing, name=name, **options)


def _check_block_options(path, reader, options):
    """``{"time": .., "channel": ..}`` for a reader of blocks; refuses them elsewhere."""
    block = {k: options.get(k) for k in BLOCK_OPTIONS}
    given = [k for k, v in block.items() if v is not None]
    if given and not reader.blocks:
        owners = [r for r in _READERS.values() if r.blocks]
        raise InputError(f"option {given[0]} is only for {_labels(owners)}, but {quote(path)} is "
                         f"{reader.name}; leave {given[0]} out")
    return block if reader.blocks else {}


def _is_url(path):
    return isinstance(path, str) and "://" in path


def _url_or_zarr(path):
    """Every URL is read as Zarr (through fsspec), and a local Zarr folder or ``.zarr`` path."""
    return _is_url(path) or is_zarr_location(path)


def _volume(got, reader, path, spacing, name):
    """The Volume of a reader's result, with the spacing override and its notes."""
    got = _unsheared(got, path)
    notes = list(got.notes)
    if spacing is not None:
        spacing = check_spacing(spacing, f"volume file {quote(path)}")
        if reader.describes_itself and (got.spacing is not None or got.affine is not None):
            notes.append(f"spacing {tuple(spacing)} given overrides the file's")
    meta = {**got.meta, "format": reader.name}
    use = spacing if spacing is not None else got.spacing
    if got.affine is None and use is None and reader.describes_itself:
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


def _check_path(path, described):
    """The reader of ``path``; refuses a missing path, an unknown suffix and options of other formats."""
    if not path.exists():
        raise InputError(f"volume file {quote(path)} does not exist; check the path")
    reader = _reader_of(path)
    undescribed = next(r for r in _READERS.values() if not r.describes_itself)
    if reader is None and described["shape"] is not None and not path.is_dir():
        reader = undescribed
    if reader is None:
        known = ", ".join(s for r in _READERS.values() for s in r.suffixes)
        raise InputError(f"volume file {quote(path)} has an unknown suffix; use one of {known} "
                         f"(or give shape=/--shape to read it as {undescribed.name})")
    for option, value in described.items():
        if value is None or option in reader.options:
            continue
        owners = [r for r in _READERS.values() if option in r.options]
        if not any(r.describes_itself for r in owners):     # the options that describe the bytes
            raise InputError(f"option {option} is only for {_labels(owners)} files, but {quote(path)} "
                             f"is {reader.name} and describes itself; leave {option} out")
        raise InputError(f"option {option} is only for {_labels(owners)}, but {quote(path)} is "
                         f"{reader.name}; leave it out")
    return reader


def _reader_of(path):
    """The reader of an existing path: a folder's by what it holds, a file's by its suffix
    (None: an unknown suffix)."""
    if path.is_dir():
        return _folder_reader(path)
    lower = path.name.lower()
    return next((r for r in _READERS.values() if r.location is None and lower.endswith(r.suffixes)),
                None)


def _folder_reader(path):
    """The reader of a folder: one whose slices it holds, else one that recognises it (a
    search of the folder's tree, so second); one InputError when none does."""
    files = folder_files(path)
    for reader in _READERS.values():
        if reader.slices and any(p.name.lower().endswith(reader.suffixes) for p in files):
            return reader
    for reader in _READERS.values():
        if reader.folder is not None and reader.folder(path):
            return reader
    raise no_volume_in(path)


def _stem(path):
    name = path.name
    for reader in _READERS.values():
        for suffix in sorted(reader.suffixes, key=len, reverse=True):
            if name.lower().endswith(suffix):
                return name[: -len(suffix)]
    return path.stem


# -- the built-in formats (in the order their suffixes are matched and listed) -----------------
_BUILT_IN = tuple(map(register_reader, (
    Reader("npy", (".npy",), numpy_files.read_npy),
    Reader("npz", (".npz",), numpy_files.read_npz),
    Reader("raw", (".raw", ".bin", ".dat"), read_raw, options=("shape", "dtype", "spacing", "endian"),
           describes_itself=False),
    Reader("nifti", (".nii", ".nii.gz"), nifti.read_nifti, "NIfTI", blocks=True),
    Reader("mgh", (".mgh", ".mgz"), mgh.read_mgh, "MGH", blocks=True),
    Reader("minc", (".mnc", ".mnc.gz"), minc.read_minc, "MINC", blocks=True),
    Reader("nrrd", (".nrrd", ".nhdr"), nrrd_files.read_nrrd, "NRRD", blocks=True),
    Reader("metaimage", (".mhd", ".mha"), metaimage.read_metaimage, "MetaImage", blocks=True),
    Reader("dicom", (".dcm", ".dicom"), read_dicom, "DICOM", blocks=True, options=("series",),
           folder=holds_dicom),
    Reader("tiff", (".ome.tif", ".ome.tiff", ".tif", ".tiff"), read_tiff, "TIFF", slices=True),
    Reader("zarr", (".zarr",), read_zarr, "Zarr / OME-Zarr stores", blocks=True, options=("level",),
           location=_url_or_zarr),
    Reader("vti", (".vti",), vtk_image.read_vti, "VTK .vti/.pvti", blocks=True),
    Reader("pvti", (".pvti",), vtk_image.read_pvti, "VTK .vti/.pvti", blocks=True),
    Reader("vtk", (".vtk",), vtk_image.read_legacy_vtk, "VTK .vtk"),
)))
