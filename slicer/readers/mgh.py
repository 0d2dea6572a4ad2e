"""FreeSurfer MGH / MGZ (``.mgh``, ``.mgz``: ``T1.mgz``, ``brain.mgz``, ``aseg.mgz``) through nibabel.

The header's vox2ras is already RAS+ mm (nibabel's ``img.affine``); a 4th dimension holds
frames (time points of a functional or diffusion series), chosen with ``time=``.  A ``.mgh``
is memory-mapped and only the chosen frame is read; a ``.mgz`` is inflated up to it.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from preint.errors import InputError

from ._common import DEFLATE_MAX_RATIO, IO_HINT, Read, check_alloc, quote, reason, xyz_to_zyx


def read_mgh(path, *, time=None, channel=None):
    """Read ``path``; ``time`` chooses a frame of a 4D file (``channel``: refused, MGH has none)."""
    from .nifti import _block

    where = f"MGH file {quote(path)}"
    try:
        import nibabel
    except ImportError:
        raise InputError(f"reading MGH file {quote(path)} needs nibabel, which is not installed; "
                         f"{IO_HINT}") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            img = nibabel.load(str(path))          # header only; the data stay on disk
            shape = tuple(int(n) for n in img.header.get_data_shape())
            dtype = img.header.get_data_dtype()
            _check_size(path, where, shape, dtype)
            block, chosen = _block(shape, where, {"time": time, "channel": channel})
            zooms = [float(v) for v in img.header.get_zooms()[:3]]
            if not all(math.isfinite(v) and v > 0 for v in zooms):
                raise InputError(f"{where} has voxel sizes {zooms}; each must be a finite length "
                                 "> 0 (fix the header)")
            arr = np.asanyarray(img.dataobj[block] if block else img.dataobj)
            affine = np.asarray(img.affine, dtype=np.float64)
    except (InputError, OSError, MemoryError):
        raise
    except Exception as exc:  # nibabel raises many types for broken files
        raise InputError(f"{where} cannot be read ({reason(exc)}); check that it is a complete "
                         ".mgh/.mgz file") from None
    return Read(xyz_to_zyx(arr, where), affine=affine, meta={"mgh_affine": affine, **chosen})


def _check_size(path, where, shape, dtype):
    if not shape or any(n < 1 for n in shape):
        raise InputError(f"{where} has image size {list(shape)}; every dimension must be >= 1 "
                         "(fix the header)")
    need = math.prod(shape) * dtype.itemsize
    size = path.stat().st_size
    if str(path).lower().endswith(".mgz"):
        if need > DEFLATE_MAX_RATIO * size + 4096:
            raise InputError(f"{where} claims {need} bytes of voxels ({'x'.join(map(str, shape))} "
                             f"{dtype}) from a {size}-byte gzip file, more than gzip can hold; the "
                             "header is wrong or the file is truncated")
    elif size < 284 + need:                        # the MGH header is 284 bytes
        raise InputError(f"{where} has {size} bytes but its header claims "
                         f"{'x'.join(map(str, shape))} {dtype} voxels after byte 284 ({need} "
                         "bytes); the file is truncated")
    check_alloc(math.prod(shape[:3]) * dtype.itemsize, where)     # one frame is read
