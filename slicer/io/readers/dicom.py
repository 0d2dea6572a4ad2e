"""DICOM series (a folder of slices, or one enhanced multi-frame file) through pydicom.

Geometry (DICOM PS3.3 C.7.6.2): ImageOrientationPatient is the row direction
(along which the column index, our i, grows) then the column direction (j);
PixelSpacing is (between rows, between columns); ImagePositionPatient is the
centre of the first pixel.  Patient coordinates are LPS mm; the affine passed
on is RAS+ (x and y flipped).  Slices are sorted by their position along the
normal row x column, which becomes k.

A series whose slices repeat positions (cardiac phases, dynamic or multi-echo series)
holds several volumes: the first of TemporalPositionIdentifier, TriggerTime and
AcquisitionNumber that varies tells the time points apart (``time=``, in the order of its
values), EchoNumbers the echoes (``channel=``); one is read.  The frames of an enhanced
multi-frame file are told apart by their functional groups the same way: TemporalPositionIndex
(FrameContentSequence) or NominalCardiacTriggerDelayTime, and EffectiveEchoTime (MREchoSequence).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Callable

import numpy as np

from preint.errors import InputError

from slicer.numeric.unshear import MAX_GROWTH
from slicer.io.readers.common import (IO_HINT, LPS_TO_RAS, Read, check_alloc, choose_index, guarded,
                                      no_axis, quote, reason)
from slicer.io.readers.folders import MAX_DEPTH, is_dicom_name, walk_files

#: Slice gaps count as uniform within 1 % or 0.01 mm, whichever is larger.
GAP_RTOL, GAP_ATOL = 0.01, 0.01
#: Direction cosines of different slices agree within this (they are written with ~6 digits).
ORIENT_TOL = 1e-4


#: Header fields that tell a series' volumes apart, and the option choosing among them.
PHASE_KEYS = (("TemporalPositionIdentifier", "time"), ("TemporalPositionIndex", "time"),
              ("TriggerTime", "time"), ("NominalCardiacTriggerDelayTime", "time"),
              ("AcquisitionNumber", "time"), ("EchoNumbers", "channel"),
              ("EffectiveEchoTime", "channel"))
#: Where an enhanced file's frames keep those fields: functional group sequence, per key.
FRAME_PHASE_KEYS = {"TemporalPositionIndex": "FrameContentSequence",
                    "NominalCardiacTriggerDelayTime": "CardiacSynchronizationSequence",
                    "EffectiveEchoTime": "MREchoSequence"}


@dataclass
class Slice:
    """One 2D frame: its geometry, rescale and a way to get its stored pixels ``[row, col]``."""

    position: np.ndarray       # (3,) LPS mm of the first pixel's centre
    orientation: np.ndarray    # (6,) row then column direction cosines
    pixel_spacing: tuple       # (between rows, between columns) mm
    slope: float
    intercept: float
    rows: int
    cols: int
    pixels: Callable
    source: str


def _pydicom(where):
    try:
        import pydicom  # deferred: optional extra (io), needed only for DICOM
    except ImportError:
        raise InputError(f"reading DICOM {where} needs pydicom, which is not installed; "
                         f"{IO_HINT}") from None
    return pydicom


def read_dicom(path, *, series=None, time=None, channel=None):
    """Read a series; ``time`` / ``channel`` choose a volume of a multi-phase one (module doc)."""
    where = f"DICOM {'folder' if path.is_dir() else 'file'} {quote(path)}"
    pydicom = _pydicom(where)
    # pydicom's values of damaged headers fail in many ways: one error naming the series.
    return guarded(where, "a header is damaged or not what DICOM allows", _read, pydicom, path,
                   series, where, {"time": time, "channel": channel})


def _read(pydicom, path, series, where, picks):
    if path.is_file():
        ds = _header(pydicom, path)
        if "Rows" not in ds or "Columns" not in ds:
            raise InputError(f"{where} holds no image (no Rows/Columns); it is not an image file "
                             "or it is damaged")
        if int(getattr(ds, "NumberOfFrames", 1) or 1) > 1:
            return _enhanced(pydicom, path, ds, where, picks)
        # One slice of a series: read the whole series from its folder (not its subfolders).
        series = series or str(getattr(ds, "SeriesInstanceUID", "")) or None
        path, depth = path.parent, 0
        where = f"DICOM folder {quote(path)}"
    else:
        depth = MAX_DEPTH
    groups = _scan_folder(pydicom, path, where, depth)
    uid = _choose_series(groups, series, where, path)
    headers, notes = _without_localizers(groups[uid], where)
    if any(int(getattr(ds, "NumberOfFrames", 1) or 1) > 1 for _, ds in headers):
        if len(headers) != 1:
            raise InputError(f"series {uid} in {where} mixes multi-frame files with others; "
                             "give one multi-frame file (path/to/file.dcm)")
        fpath, ds = headers[0]
        return _enhanced(pydicom, fpath, ds, where, picks)
    slices = [_classic_slice(pydicom, fpath, ds) for fpath, ds in headers]
    slices, chosen = _choose_phase([ds for _, ds in headers], slices, where, picks)
    meta = {**_series_meta(headers[0][1], len(slices)), **chosen}
    return _from_slices(slices, where, meta, notes)


def _is_localizer(ds):
    """ImageType names the image a LOCALIZER (a scout: PS3.3 C.8.2.1.1.1, C.8.16.1)."""
    value = getattr(ds, "ImageType", None) or ()
    values = [value] if isinstance(value, str) else list(value)
    return any(str(v).strip().upper() == "LOCALIZER" for v in values)


def _without_localizers(headers, where):
    """The series' images less its localizers, and a note naming them.

    Some scanners store the scout images (often three planes, other sizes and orientations) in
    the series they planned; they are no slices of its volume.  A series of localizers only is
    kept whole (the user asked for it).
    """
    marks = [_is_localizer(ds) for _, ds in headers]
    scouts = [fpath for (fpath, _), mark in zip(headers, marks) if mark]
    if not scouts or len(scouts) == len(headers):
        return headers, []
    names = ", ".join(quote(f.name) for f in scouts[:3]) + (", ..." if len(scouts) > 3 else "")
    note = (f"{len(scouts)} localizer image(s) of {where} left out (ImageType LOCALIZER: "
            f"{names}); the other {len(headers) - len(scouts)} form the volume")
    return [h for h, mark in zip(headers, marks) if not mark], [note]


def _enhanced(pydicom, fpath, ds, where, picks):
    """The chosen volume of an enhanced multi-frame file (its frames told apart as slices are)."""
    slices, frame_headers = _enhanced_frames(pydicom, fpath, ds)
    slices, chosen = _choose_phase(frame_headers, slices, where, picks)
    return _from_slices(slices, where, {**_series_meta(ds, 1), **chosen})


def _choose_phase(headers, slices, where, picks):
    """The slices of the chosen volume of a series with repeated positions, and the choices."""
    keys = _phase_keys(headers, [tuple(np.round(s.position, 2)) for s in slices])
    chosen, keep = {}, np.ones(len(slices), bool)
    for option, value in picks.items():
        if option not in keys:
            if value is not None:
                keys_of = ", ".join(k for k, o in PHASE_KEYS if o == option)
                raise no_axis(where, option, f"no repeated slice positions told apart by {keys_of}")
            continue
        key, values = keys[option]
        distinct = sorted(set(values))
        shown = ", ".join(f"{v:g}" for v in distinct[:4]) + (", ..." if len(distinct) > 4 else "")
        index = choose_index(where, option, value, len(distinct), f"{key} {shown}")
        keep &= np.array(values) == distinct[index]
        chosen.update({option: index, f"{option}_count": len(distinct), f"{option}_key": key,
                       f"{option}_value": distinct[index]})
    return [s for s, k in zip(slices, keep) if k], chosen


def _phase_keys(headers, positions):
    """``{option: (key, per-slice values)}`` that split repeated positions into equal volumes.

    Empty when no position repeats, or when no combination of a time key and an echo key
    gives volumes of one size with one slice per position (``_uniform_grid`` then names two
    slices at one position).
    """
    if len(set(positions)) == len(positions):
        return {}
    varying = {key: values for key, _ in PHASE_KEYS
               for values in [[_phase_value(ds, key) for ds in headers]]
               if None not in values and len(set(values)) > 1}
    times = [k for k, o in PHASE_KEYS if o == "time" and k in varying] + [None]
    echoes = [k for k, o in PHASE_KEYS if o == "channel" and k in varying] + [None]
    for tk in times:
        for ek in echoes:
            if tk is None and ek is None:
                continue
            groups = {}
            for k, pos in enumerate(positions):
                label = (varying[tk][k] if tk else None, varying[ek][k] if ek else None)
                groups.setdefault(label, []).append(pos)
            sizes = {len(g) for g in groups.values()}
            if len(sizes) == 1 and all(len(set(g)) == len(g) for g in groups.values()):
                return {o: (k, varying[k]) for o, k in (("time", tk), ("channel", ek)) if k}
    return {}


def _phase_value(ds, key):
    """The header's ``key`` as a float (first value of a multi-valued one), or None."""
    value = getattr(ds, key, None)
    if value is None or value == "":
        return None
    try:
        return float(value[0] if isinstance(value, (list, tuple)) or hasattr(value, "__len__")
                     and not isinstance(value, str) else value)
    except (TypeError, ValueError, IndexError):
        return None


def _header(pydicom, fpath):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # damage is reported by what follows
            return pydicom.dcmread(str(fpath), stop_before_pixels=True)
    except Exception as exc:  # InvalidDicomError, EOFError, struct errors, ...
        raise InputError(f"DICOM file {quote(fpath)} cannot be read ({reason(exc)}); it is not a "
                         "DICOM file or it is damaged") from None


def _scan_folder(pydicom, folder, where, depth):
    """{SeriesInstanceUID: [(path, header dataset), ...]} of the image files in ``folder`` and
    its subfolders ``depth`` levels down (:func:`slicer.io.readers.folders.walk_files`)."""
    groups = {}
    for fpath in walk_files(folder, max_depth=depth):
        if not is_dicom_name(fpath):
            continue
        ds = _header(pydicom, fpath)
        if "Rows" not in ds or "Columns" not in ds:
            continue          # DICOMDIR, reports, presentation states: no image
        groups.setdefault(str(getattr(ds, "SeriesInstanceUID", "?")), []).append((fpath, ds))
    if not groups:
        raise InputError(f"{where} holds no DICOM images; give the folder of one series' slices")
    return groups


def _choose_series(groups, series, where, folder):
    if series is not None and str(series) in groups:
        return str(series)
    if series is None and len(groups) == 1:
        return next(iter(groups))

    def place(items):                      # the subfolder of a study tree holding the series
        sub = items[0][0].parent.relative_to(folder)
        return f", in {sub.as_posix()}" if sub.parts else ""

    listing = "; ".join(
        f"{uid} ({str(getattr(items[0][1], 'SeriesDescription', '') or 'no description')}, "
        f"{len(items)} file(s){place(items)})" for uid, items in sorted(groups.items()))
    head = (f"{where} has no series {series!r}" if series is not None
            else f"{where} holds {len(groups)} series")
    raise InputError(f"{head}: {listing}; choose one with series=UID (CLI: --series UID)")


def _series_meta(ds, count):
    keys = ("SeriesInstanceUID", "SeriesDescription", "Modality", "SOPClassUID", "PatientPosition")
    meta = {k: str(getattr(ds, k)) for k in keys if k in ds}
    meta["dicom_files"] = count
    return meta


def _numbers(ds, key, count, fpath):
    value = getattr(ds, key, None)
    try:
        out = [float(v) for v in (value if value is not None else [])]
    except (TypeError, ValueError):
        out = []
    if len(out) != count or not all(map(math.isfinite, out)):
        raise InputError(f"DICOM file {quote(fpath)} has {key} {value!r}; it needs {count} finite "
                         "numbers to place the slice (an image without it cannot be stacked)")
    return out


def _rescale(ds, fpath):
    try:
        slope = float(getattr(ds, "RescaleSlope", 1.0) or 1.0)
        intercept = float(getattr(ds, "RescaleIntercept", 0.0) or 0.0)
    except (TypeError, ValueError):
        slope = intercept = math.nan
    if not (math.isfinite(slope) and math.isfinite(intercept)):
        raise InputError(f"DICOM file {quote(fpath)} has RescaleSlope/RescaleIntercept that are "
                         "not finite numbers; fix the header")
    return slope, intercept


def _classic_slice(pydicom, fpath, ds):
    _check_pixel_bytes(ds, fpath)
    spacing = _numbers(ds, "PixelSpacing", 2, fpath)
    slope, intercept = _rescale(ds, fpath)

    def pixels():
        full = _pixels_dataset(pydicom, fpath)
        return _decode(full, fpath)

    return Slice(np.array(_numbers(ds, "ImagePositionPatient", 3, fpath)),
                 np.array(_numbers(ds, "ImageOrientationPatient", 6, fpath)),
                 tuple(spacing), slope, intercept, int(ds.Rows), int(ds.Columns), pixels,
                 str(fpath))


def _syntax(ds, fpath):
    """The file's transfer syntax UID (None when absent), checked to be one."""
    ts = getattr(getattr(ds, "file_meta", None), "TransferSyntaxUID", None)
    if ts is not None:
        try:
            ts.is_compressed
        except ValueError:
            raise InputError(f"DICOM file {quote(fpath)} has TransferSyntaxUID {str(ts)!r}, which "
                             "is not a transfer syntax; the file is damaged") from None
    return ts


def _check_pixel_bytes(ds, fpath, frames=1):
    """Uncompressed pixel data cannot be larger than the file: refuse such headers early."""
    ts = _syntax(ds, fpath)
    try:
        need = int(ds.Rows) * int(ds.Columns) * frames * int(getattr(ds, "BitsAllocated", 16)) // 8
    except (TypeError, ValueError):
        raise InputError(f"DICOM file {quote(fpath)} has Rows/Columns/BitsAllocated that are not "
                         "whole numbers; fix the header") from None
    if need <= 0 or (not (ts is not None and ts.is_compressed) and need > fpath.stat().st_size):
        raise InputError(f"DICOM file {quote(fpath)} claims {ds.Rows}x{ds.Columns} pixels "
                         f"x {frames} frame(s) ({need} bytes) but the file has "
                         f"{fpath.stat().st_size} bytes; it is truncated or its header is wrong")


def _pixels_dataset(pydicom, fpath):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pydicom.dcmread(str(fpath))
    except Exception as exc:
        raise InputError(f"DICOM file {quote(fpath)} cannot be read ({reason(exc)}); it is "
                         "damaged") from None


def _decode(ds, fpath):
    """The stored pixel values ``[row, col]`` (or ``[frame, row, col]``), before rescaling."""
    ts = _syntax(ds, fpath)
    if int(getattr(ds, "SamplesPerPixel", 1) or 1) != 1:
        raise InputError(f"DICOM file {quote(fpath)} has {ds.SamplesPerPixel} samples per pixel "
                         "(colour); only greyscale images form a scalar volume")
    if ts is not None and ts.is_compressed:
        from pydicom.pixels import get_decoder  # deferred: optional extra (io)

        try:
            available = get_decoder(ts).is_available
        except (NotImplementedError, ValueError):
            available = False
        if not available:
            raise InputError(f"DICOM file {quote(fpath)} is compressed ({ts.name}, {ts}) and no "
                             "decoder for it is installed; install one (pip install pylibjpeg "
                             "pylibjpeg-libjpeg pylibjpeg-openjpeg, or gdcm) or decompress the "
                             "series (e.g. gdcmconv --raw)")
    if "PixelData" not in ds:
        raise InputError(f"DICOM file {quote(fpath)} has no pixel data")
    try:
        return ds.pixel_array
    except Exception as exc:  # decoders raise many types
        raise InputError(f"DICOM file {quote(fpath)} has pixel data that cannot be decoded "
                         f"({reason(exc)}); the file is damaged or its image fields are wrong") from None


def _enhanced_frames(pydicom, fpath, ds):
    """The frames of an enhanced (multi-frame) image as :class:`Slice` objects, and each
    frame's phase fields (:func:`_frame_phase`)."""
    n = int(ds.NumberOfFrames)
    _check_pixel_bytes(ds, fpath, n)
    per = getattr(ds, "PerFrameFunctionalGroupsSequence", None)
    if per is None or len(per) != n:
        raise InputError(f"DICOM file {quote(fpath)} has {n} frames but no per-frame functional "
                         "groups for each (PerFrameFunctionalGroupsSequence); without frame "
                         "positions it cannot be stacked")
    shared = ds.SharedFunctionalGroupsSequence[0] if "SharedFunctionalGroupsSequence" in ds else None
    cache = {}

    def frame(index):
        if "all" not in cache:
            arr = _decode(_pixels_dataset(pydicom, fpath), fpath)
            if arr.ndim != 3 or arr.shape[0] != n:
                raise InputError(f"DICOM file {quote(fpath)} decodes to shape {arr.shape}, not "
                                 f"{n} frames of {ds.Rows}x{ds.Columns}")
            cache["all"] = arr
        return cache["all"][index]

    def item(group, name, fnum):
        for source in (group, shared):
            if source is not None and name in source and len(source[name].value):
                return source[name].value[0]
        if name == "PixelValueTransformationSequence":
            return None
        raise InputError(f"DICOM file {quote(fpath)} frame {fnum + 1} has no {name}; its "
                         "position, orientation and pixel spacing are needed to stack it")

    slices, headers = [], []
    for f, group in enumerate(per):
        headers.append(_frame_phase(group, shared))
        pos = item(group, "PlanePositionSequence", f)
        orient = item(group, "PlaneOrientationSequence", f)
        measures = item(group, "PixelMeasuresSequence", f)
        trans = item(group, "PixelValueTransformationSequence", f)
        slope, intercept = _rescale(trans, fpath) if trans is not None else (1.0, 0.0)
        slices.append(Slice(np.array(_numbers(pos, "ImagePositionPatient", 3, fpath)),
                            np.array(_numbers(orient, "ImageOrientationPatient", 6, fpath)),
                            tuple(_numbers(measures, "PixelSpacing", 2, fpath)), slope, intercept,
                            int(ds.Rows), int(ds.Columns), lambda f=f: frame(f),
                            f"{fpath} frame {f + 1}"))
    return slices, headers


def _frame_phase(group, shared):
    """A frame's :data:`FRAME_PHASE_KEYS` fields (per-frame groups, else shared), as attributes."""
    out = SimpleNamespace()
    for key, seq in FRAME_PHASE_KEYS.items():
        for source in (group, shared):
            if source is not None and seq in source and len(source[seq].value) \
                    and key in source[seq].value[0]:
                setattr(out, key, source[seq].value[0][key].value)
                break
    return out


def _from_slices(slices, where, meta, notes=()):
    """Stack, validate and rescale 2D slices into a :class:`Read` (affine voxel -> RAS+);
    ``notes``: the reader's notes so far (left-out localizers)."""
    if len(slices) < 2:
        raise InputError(f"{where} holds a single slice; a volume needs at least 2 (give the "
                         "folder with the whole series)")
    _check_alike(slices, where)
    row, col = slices[0].orientation[:3], slices[0].orientation[3:]
    if abs(np.linalg.norm(row) - 1) > 1e-3 or abs(np.linalg.norm(col) - 1) > 1e-3 or \
            abs(row @ col) > 1e-3:
        raise InputError(f"{where} has ImageOrientationPatient {slices[0].orientation.tolist()}, "
                         "not two perpendicular unit vectors; fix the headers")
    row, col = row / np.linalg.norm(row), col / np.linalg.norm(col)
    normal = np.cross(row, col)
    slices = sorted(slices, key=lambda s: float(s.position @ normal))
    depth = np.array([s.position @ normal for s in slices])
    grid, grid_note = _uniform_grid(depth, slices, where)
    rs, cs = slices[0].pixel_spacing
    lps = np.eye(4)
    # The k step: along the normal, or slanted where the gantry was tilted (load_volume
    # resamples that sheared grid, slicer.numeric.unshear).
    lps[:3, 0], lps[:3, 1] = row * cs, col * rs
    step = (grid[-1] - grid[0]) / (len(grid) - 1)
    lps[:3, 2] = _slice_line(slices, depth, normal, where) * step
    lps[:3, 3] = slices[0].position
    data, note = _stack(slices, where)
    notes = [*notes, note] if note else list(notes)
    if grid_note:
        data = _onto_grid(data, depth, grid, where)
        notes.append(grid_note)
        meta["acquired_slice_positions_mm"] = depth.tolist()
    meta["slice_positions_mm"] = grid.tolist()
    return Read(data, affine=LPS_TO_RAS @ lps, meta=meta, notes=notes)


def _check_alike(slices, where):
    first = slices[0]
    for s in slices[1:]:
        if (s.rows, s.cols) != (first.rows, first.cols):
            raise InputError(f"{where} mixes slice sizes: {first.cols}x{first.rows} ({first.source}) "
                             f"and {s.cols}x{s.rows} ({s.source}); a volume needs slices of one "
                             "size: give one series' files only")
        if np.max(np.abs(s.orientation - first.orientation)) > ORIENT_TOL:
            raise InputError(f"{where} mixes slice orientations ({first.source} and {s.source} "
                             "differ in ImageOrientationPatient); give slices of one stack only")
        if not np.allclose(s.pixel_spacing, first.pixel_spacing, rtol=1e-4, atol=0):
            raise InputError(f"{where} mixes pixel spacings {first.pixel_spacing} and "
                             f"{s.pixel_spacing} ({s.source}); give slices of one stack only")
    if min(first.pixel_spacing) <= 0:
        raise InputError(f"{where} has PixelSpacing {first.pixel_spacing}; both must be > 0")


def _uniform_grid(depth, slices, where):
    """``(grid, note)``: the slice depths of the volume (mm along the normal) and, where the
    acquired ``depth`` are not uniformly spaced, a note that they are resampled onto ``grid``.

    Uniform within 1 % of the median gap or 0.01 mm: ``grid`` is ``depth`` and no note.  Else
    (missing files, a protocol changing its spacing) the slices are interpolated onto a uniform
    grid from the first to the last at about the median gap (of an even count of gaps the lower
    middle one), as 3D Slicer's acquisition geometry regularization does too.  Refused: two
    slices at one position, and gaps so irregular that the grid would have over MAX_GROWTH
    times the slices.
    """
    gaps = np.diff(depth)
    step = float(np.sort(gaps)[(len(gaps) - 1) // 2])    # the median gap; of two, the finer
    for g, gap in enumerate(gaps):
        if gap < GAP_ATOL:
            raise InputError(f"{where} has two slices at position {depth[g]:.6g} mm along the "
                             f"slice normal ({slices[g].source}, {slices[g + 1].source}); a series "
                             "with repeated positions (several acquisitions or echoes) cannot be "
                             "stacked: separate them into one folder each")
    tol = max(GAP_RTOL * step, GAP_ATOL)
    odd = np.flatnonzero(np.abs(gaps - step) > tol)
    if not odd.size:
        return depth, None
    g = int(odd[0])
    span = float(depth[-1] - depth[0])
    count = int(round(span / step)) + 1
    missing = round(gaps[g] / step) - 1
    if missing >= 1 and abs(gaps[g] - (missing + 1) * step) <= tol * (missing + 1):
        what = (f"{missing} slice(s) missing between positions {depth[g]:.6g} and "
                f"{depth[g + 1]:.6g} mm")
    else:
        what = (f"a gap of {gaps[g]:.6g} mm between positions {depth[g]:.6g} and "
                f"{depth[g + 1]:.6g} mm")
    what += (f" ({slices[g].source}, {slices[g + 1].source}) where the others are {step:.6g} mm"
             + (f", and {odd.size - 1} other odd gap(s)" if odd.size > 1 else ""))
    if count > MAX_GROWTH * len(depth):
        raise InputError(f"{where} has non-uniform slice spacing: {what}; a uniform grid at that "
                         f"step would need {count} slices for {len(depth)} (over {MAX_GROWTH}x): "
                         "give slices of one stack only")
    note = (f"slice positions are not uniform ({what}): resampled along the slice normal onto "
            f"{count} slices {span / (count - 1):.6g} mm apart, linearly between neighbouring "
            "slices")
    return np.linspace(depth[0], depth[-1], count), note


def _onto_grid(data, depth, grid, where):
    """``data[k]`` at ``depth[k]`` interpolated linearly onto the depths ``grid``; integer data
    rounded (a slice on its own position is copied)."""
    check_alloc(len(grid) * data[0].nbytes + 2 * data[0].size * 8, where)
    out = np.empty((len(grid),) + data.shape[1:], data.dtype)
    hi = np.clip(np.searchsorted(depth, grid, side="right"), 1, len(depth) - 1)
    lo = hi - 1
    weights = (grid - depth[lo]) / (depth[hi] - depth[lo])
    for m, (a, b, w) in enumerate(zip(lo, hi, weights)):
        if w < 1e-6 or w > 1 - 1e-6:
            out[m] = data[a if w < 0.5 else b]
            continue
        value = (1.0 - w) * data[a].astype(np.float64) + w * data[b]
        out[m] = np.rint(value) if data.dtype.kind in "iu" else value
    return out


def _slice_line(slices, depth, normal, where):
    """The line through the slice positions: LPS mm per mm along the normal (the normal
    itself, or slanted for a tilted gantry); sideways offsets off one straight line are no
    grid at all and are refused."""
    first = slices[0].position
    span = float(depth[-1] - depth[0])
    line = (slices[-1].position - first) / span
    sideways = float(np.linalg.norm(line - (line @ normal) * normal)) * span
    if sideways <= GAP_ATOL + 1e-3 * span:
        return normal                  # untilted: the positions' rounding is no shear
    tol = max(GAP_RTOL * span / (len(slices) - 1), GAP_ATOL)     # as the gaps along the normal
    for k, s in enumerate(slices):
        off = s.position - (first + (depth[k] - depth[0]) * line)
        side = float(np.linalg.norm(off - (off @ normal) * normal))
        if side > tol:
            raise InputError(f"{where} has slices offset sideways irregularly: {s.source} lies "
                             f"{side:.3g} mm off the line through the first and last slices' "
                             "positions (ImagePositionPatient); give slices of one stack only")
    return line


def _stack(slices, where):
    """(data[k, j, i] rescaled, note): int16/uint16 when the rescale is lossless, else float32."""
    n, rows, cols = len(slices), slices[0].rows, slices[0].cols
    whole = all(float(s.slope).is_integer() and float(s.intercept).is_integer() for s in slices)
    check_alloc(n * rows * cols * (10 if whole else 4), where)
    out = np.empty((n, rows, cols), np.int64 if whole else np.float32)
    for k, s in enumerate(slices):
        stored = np.asarray(s.pixels())
        if stored.shape != (rows, cols) or stored.dtype.kind not in "iub":
            raise InputError(f"DICOM {s.source} decodes to {stored.shape} {stored.dtype}, not "
                             f"{rows}x{cols} integers as its header says")
        if whole:
            out[k] = stored.astype(np.int64) * int(s.slope) + int(s.intercept)
        else:
            out[k] = stored.astype(np.float64) * s.slope + s.intercept
    rescaled = any(s.slope != 1 or s.intercept != 0 for s in slices)
    note = None
    if whole:
        lo, hi = int(out.min()), int(out.max())
        target = next((t for t in ("int16", "uint16") if np.iinfo(t).min <= lo and hi <= np.iinfo(t).max),
                      "float32")
        out = out.astype(target)
        if target == "float32":
            note = f"rescaled values {lo}..{hi} exceed int16 and uint16: stored as float32"
    elif rescaled:
        note = "RescaleSlope/RescaleIntercept are not whole numbers: values stored as float32"
    return out, note
