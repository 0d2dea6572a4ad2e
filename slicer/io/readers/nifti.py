"""NIfTI-1/2 through nibabel: sform/qform orientation (already RAS+ mm), bounded reading.

A 4D or 5D file (fMRI, diffusion, perfusion; vector images) holds several 3D blocks: its
4th dimension is time, its 5th the components of each voxel (the NIfTI standard's use
of dim[4] and dim[5]); ``time=`` and ``channel=`` choose one, and only it is read.
"""
from __future__ import annotations

import gzip
import math
import struct
import warnings
import zlib

import numpy as np

from preint.errors import InputError

from slicer.model.volume import check_affine
from slicer.io.readers.common import (DEFLATE_MAX_RATIO, IO_HINT, Read, check_alloc, choose_index,
                                      guarded, no_axis, quote, xyz_to_zyx)

#: NIfTI xform codes (the header's sform_code/qform_code) by number.
XFORM_CODES = {0: "unknown", 1: "scanner", 2: "aligned", 3: "talairach", 4: "mni", 5: "template"}


#: The axis each block option chooses along (0-based: the standard's dim[4] is axis 3).
BLOCK_AXES = {"time": 3, "channel": 4}


def read_nifti(path, *, time=None, channel=None):
    """Read ``path``; ``time`` / ``channel`` choose a block of a 4D / 5D file (see the module)."""
    where = f"NIfTI file {quote(path)}"
    nibabel = import_nibabel(where)
    _check_raw_pixdim(path, where)      # nibabel silently turns a pixdim of 0 into 1
    return guarded(where, "check that it is a complete .nii/.nii.gz file", quietly, _read, nibabel,
                   path, where, {"time": time, "channel": channel})


def import_nibabel(where):
    """The nibabel module, or the InputError saying how to install it."""
    try:
        import nibabel  # deferred: optional extra (io), needed only for NIfTI/MGH/MINC
    except ImportError:
        raise InputError(f"reading {where} needs nibabel, which is not installed; {IO_HINT}") from None
    return nibabel


def quietly(read, *args):
    """``read(*args)`` with nibabel's warnings silenced (damage is reported by what follows)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read(*args)


def _read(nibabel, path, where, picks):
    img = nibabel.load(str(path))          # header only; the data stay on disk
    header = img.header
    shape = tuple(int(n) for n in header.get_data_shape())
    dtype = header.get_data_dtype()
    # Scaled data become float64 before the float32 conversion.
    slope = header["scl_slope"]
    check_sizes(path, where, shape, dtype, compressed=str(path).lower().endswith(".gz"),
                offset=int(header.get_data_offset()),
                scaled=bool(np.isfinite(slope) and slope not in (0, 1)))
    block, chosen = block_index(shape, where, picks)
    pixdim = [float(v) for v in header["pixdim"][1:4]]
    if not all(math.isfinite(v) and v != 0 for v in pixdim[:len(shape)]):
        raise InputError(f"{where} has voxel sizes (pixdim) {pixdim}; each must be a finite "
                         "non-zero length: fix the header (nibabel: img.header.set_zooms)")
    affine, note = _best_affine(header, where)
    # dataobj applies scl_slope/scl_inter when set; uncompressed files are memory-mapped,
    # and indexing it reads only the chosen block.
    arr = np.asanyarray(img.dataobj[block] if block else img.dataobj)
    meta = {"nifti_affine": np.asarray(img.affine, dtype=np.float64),
            "sform_code": XFORM_CODES.get(int(header["sform_code"]), "unknown"),
            "qform_code": XFORM_CODES.get(int(header["qform_code"]), "unknown"),
            "units": header.get_xyzt_units()[0], **chosen}
    spacing = tuple(abs(v) for v in pixdim) if affine is None else None
    return Read(xyz_to_zyx(arr, where), spacing=spacing, affine=affine, meta=meta,
                notes=[note] if note else [])


def block_index(shape, where, picks):
    """The index of the chosen 3D block (None for a 3D file) and ``{option: index}`` chosen.

    ``shape`` in the file's axis order (x y z, then time, then channel: NIfTI and MGH)."""
    for option, axis in BLOCK_AXES.items():
        if picks[option] is not None and len(shape) <= axis:
            raise no_axis(where, option, f"shape {shape}")
    if len(shape) <= 3:
        return None, {}
    extra = {a + 1: n for a, n in enumerate(shape) if a > max(BLOCK_AXES.values()) and n != 1}
    if extra:
        raise InputError(f"{where} has shape {shape}: dimensions {sorted(extra)} hold more than "
                         "one block and only time (4th) and channel (5th) can be chosen; write "
                         "one 3D block per file")
    index, chosen = [slice(None)] * 3 + [0] * (len(shape) - 3), {}
    for option, a in BLOCK_AXES.items():
        if a >= len(shape):
            continue
        index[a] = choose_index(where, option, picks[option], shape[a], f"{a + 1}th axis")
        if shape[a] > 1 or picks[option] is not None:
            chosen.update({option: index[a], f"{option}_count": shape[a]})
    return tuple(index), chosen


def _check_raw_pixdim(path, where):
    """Refuse pixdim[1:4] that are NaN, infinite or 0, read from the header bytes themselves."""
    try:
        opener = gzip.open if str(path).lower().endswith(".gz") else open
        with opener(path, "rb") as fh:
            head = fh.read(540)
    except (OSError, EOFError, zlib.error):
        return                                  # nibabel's error says more
    if len(head) < 348:
        return
    for order in "<>":
        size = struct.unpack(order + "i", head[:4])[0]
        if size == 348:
            pixdim = struct.unpack(order + "8f", head[76:108])
        elif size == 540 and len(head) >= 540:
            pixdim = struct.unpack(order + "8d", head[104:168])
        else:
            continue
        values = [float(v) for v in pixdim[1:4]]
        if not all(math.isfinite(v) and v != 0 for v in values):
            raise InputError(f"{where} has voxel sizes (pixdim) {values}; each must be a finite "
                             "non-zero length: fix the header (nibabel: img.header.set_zooms)")
        return


def check_sizes(path, where, shape, dtype, *, compressed, offset, scaled=False):
    """The header's size against the file (gzip: its 1032:1 bound) and one 3D block against the
    memory (``scaled``: read as float64 first); NIfTI and MGH."""
    if not shape or any(n < 1 for n in shape):
        raise InputError(f"{where} has image size {list(shape)}; every dim must be >= 1 (fix "
                         "the header)")
    need = math.prod(shape) * dtype.itemsize
    size = path.stat().st_size
    if compressed and need > DEFLATE_MAX_RATIO * size + 4096:
        raise InputError(f"{where} claims {need} bytes of voxels ({'x'.join(map(str, shape))} "
                         f"{dtype}) from a {size}-byte gzip file, more than gzip can hold; the "
                         "header is wrong or the file is truncated")
    if not compressed and size < offset + need:
        raise InputError(f"{where} has {size} bytes but its header claims "
                         f"{'x'.join(map(str, shape))} {dtype} voxels after byte {offset} ({need} "
                         "bytes); the file is truncated")
    block = math.prod(shape[:3]) * dtype.itemsize       # one 3D block is read (block_index)
    check_alloc(block * (8 // dtype.itemsize if scaled else 1) if dtype.itemsize else block, where)


def _best_affine(header, where):
    """sform when coded, else qform when coded, else None (no orientation), and a note."""
    sform, scode = header.get_sform(coded=True)
    qform, qcode = header.get_qform(coded=True)
    if sform is not None and qform is not None:
        try:
            check_affine(sform, where)
        except InputError:
            return np.asarray(qform, dtype=np.float64), (
                "the sform has shear, so the qform (a rotation) gives the orientation")
    if sform is not None:
        return np.asarray(sform, dtype=np.float64), None
    if qform is not None:
        return np.asarray(qform, dtype=np.float64), None
    return None, "sform_code and qform_code are 0: the orientation is unknown (unoriented box)"
