"""TIFF stacks through tifffile: one multi-page file, or a folder of 2D slices (natural order).

Page rows are y (top row first), columns x, pages (or files) z; TIFF carries
no patient orientation, so the volume is unoriented.  Spacing comes from
ImageJ metadata (XResolution/YResolution and ``spacing``, ``unit``) or OME-XML
(PhysicalSizeX/Y/Z and their units), else from ``spacing=`` (default 1, noted).
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import IO_HINT, Read, check_alloc, quote, reason
from slicer.io.readers.folders import TIFF_SUFFIXES

#: Lengths in micrometres, to bring OME axes given in different units to one.
_UM = {"Å": 1e-4, "nm": 1e-3, "µm": 1.0, "um": 1.0, "micron": 1.0, "mm": 1e3, "cm": 1e4,
       "m": 1e6}
#: Axes that may stack 2D pages into a volume (tifffile's names: Z depth, I/Q generic).
_STACK_AXES = "ZIQ"
#: No TIFF codec expands more than this (LZW: 4096 bytes from one 12-bit code).
_MAX_RATIO = 4096


def _tifffile(where):
    try:
        import tifffile  # deferred: optional extra (io), needed only for TIFF
    except ImportError:
        raise InputError(f"reading TIFF {where} needs tifffile, which is not installed; "
                         f"{IO_HINT}") from None
    return tifffile


def natural_key(name):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def read_tiff(path):
    if path.is_dir():
        return _read_folder(path)
    where = f"TIFF file {quote(path)}"
    tifffile = _tifffile(where)
    try:
        with tifffile.TiffFile(str(path)) as tif:
            series = tif.series[0]
            shape, axes = _volume_axes(series, where, want=3)
            _check_bytes(tif, math.prod(shape) * series.dtype.itemsize, path, where)
            data = series.asarray().reshape(shape)
            spacing, unit = _spacing(tif, where)
    except InputError:
        raise
    except Exception as exc:  # tifffile raises TiffFileError, ValueError, KeyError, ...
        raise InputError(f"{where} cannot be read ({reason(exc)}); check that it is a complete "
                         "TIFF file (compressed TIFFs may need `pip install imagecodecs`)") from None
    return _result(data, spacing, unit, {"tiff_axes": axes})


def _check_bytes(tif, need, path, where):
    """Pixels claimed by the tags must fit the file (uncompressed) or a plausible ratio."""
    size = path.stat().st_size
    ratio = 1 if all(p.compression == 1 for p in tif.pages) else _MAX_RATIO
    if need > ratio * size:
        raise InputError(f"{where} claims {need} bytes of pixels but has {size} bytes"
                         f"{'' if ratio == 1 else ' (compressed)'}; it is truncated or its tags "
                         "are wrong")
    check_alloc(need, where)


def _volume_axes(series, where, *, want):
    """(shape without singleton axes, axes) of a series; ``want`` dims ending in y, x."""
    kept = [(n, a) for n, a in zip(series.shape, series.axes) if n != 1]
    shape, axes = tuple(n for n, _ in kept), "".join(a for _, a in kept)
    if len(shape) != want or not axes.endswith("YX") or (want == 3 and axes[0] not in _STACK_AXES):
        what = "a 2D greyscale slice" if want == 2 else "a 3D greyscale stack of pages"
        raise InputError(f"{where} holds an image of shape {list(series.shape)} (axes "
                         f"{series.axes!r}), not {what}; colour (S), channel (C) or time (T) "
                         "axes cannot be rendered: export one greyscale stack")
    return shape, axes


def _spacing(tif, where):
    """((sx, sy, sz) or None, unit or None) from ImageJ or OME metadata."""
    if tif.is_ome and tif.ome_metadata:
        return _ome_spacing(tif.ome_metadata, where)
    meta = tif.imagej_metadata
    if meta:
        page = tif.pages[0]
        sx, sy = (_inverse_resolution(page, key, where) for key in ("XResolution", "YResolution"))
        sz = float(meta.get("spacing", 1.0))
        if not all(math.isfinite(v) and v > 0 for v in (sx, sy, sz)):
            raise InputError(f"{where} has ImageJ spacing ({sx}, {sy}, {sz}); each must be a "
                             "finite length > 0: fix it or pass --spacing")
        return (sx, sy, sz), str(meta.get("unit", "pixel"))
    return None, None


def _inverse_resolution(page, key, where):
    tag = page.tags.get(key)
    if tag is None:
        return 1.0
    num, den = tag.value
    if num <= 0 or den <= 0:
        raise InputError(f"{where} has {key} {num}/{den}; it must be > 0 (fix it or pass --spacing)")
    return den / num


def _ome_spacing(xml, where):
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise InputError(f"{where} has OME-XML that does not parse ({reason(exc)}); fix it or "
                         "pass --spacing") from None
    pixels = next((el for el in root.iter() if el.tag.endswith("Pixels")), None)
    if pixels is None or "PhysicalSizeX" not in pixels.attrib:
        return None, None
    values, units = [], []
    for axis in "XYZ":
        try:
            values.append(float(pixels.attrib.get(f"PhysicalSize{axis}", "1")))
        except ValueError:
            values.append(math.nan)
        units.append(pixels.attrib.get(f"PhysicalSize{axis}Unit", "µm"))
    if not all(math.isfinite(v) and v > 0 for v in values) or any(u not in _UM for u in units):
        raise InputError(f"{where} has OME PhysicalSizeX/Y/Z {values} {units}; each must be a "
                         "finite length > 0 in a known unit: fix it or pass --spacing")
    unit = units[0]
    return tuple(v * _UM[u] / _UM[unit] for v, u in zip(values, units)), unit


def _read_folder(folder):
    where = f"TIFF folder {quote(folder)}"
    tifffile = _tifffile(where)
    files = sorted((p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in TIFF_SUFFIXES
                    and not p.name.startswith(".")), key=lambda p: natural_key(p.name))
    if len(files) < 2:
        raise InputError(f"{where} holds {len(files)} TIFF file(s); a stack needs at least 2 slices")
    slices, spacing, unit = [], None, None
    for index, fpath in enumerate(files):
        fwhere = f"TIFF file {quote(fpath)}"
        try:
            with tifffile.TiffFile(str(fpath)) as tif:
                shape, _ = _volume_axes(tif.series[0], fwhere, want=2)
                if slices and (shape != slices[0].shape or tif.series[0].dtype != slices[0].dtype):
                    raise InputError(f"{where} mixes slices: {files[0].name} is {slices[0].shape} "
                                     f"{slices[0].dtype}, {fpath.name} is {shape} "
                                     f"{tif.series[0].dtype}; every slice needs one size and type")
                _check_bytes(tif, math.prod(shape) * tif.series[0].dtype.itemsize, fpath, fwhere)
                if index == 0:
                    check_alloc(math.prod(shape) * tif.series[0].dtype.itemsize * len(files), where)
                    spacing, unit = _spacing(tif, fwhere)
                slices.append(tif.series[0].asarray().reshape(shape))
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{fwhere} cannot be read ({reason(exc)}); check that it is a complete "
                             "TIFF file (compressed TIFFs may need `pip install imagecodecs`)") from None
    return _result(np.stack(slices), spacing, unit,
                   {"tiff_files": [p.name for p in files]})


def _result(data, spacing, unit, meta):
    notes = []
    if unit is not None:
        meta["unit"] = unit
        notes.append(f"spacing from the TIFF metadata, in {unit}")
    return Read(data, spacing=spacing, meta=meta, notes=notes)
