"""FreeSurfer MGH / MGZ (``.mgh``, ``.mgz``: ``T1.mgz``, ``brain.mgz``, ``aseg.mgz``) through nibabel.

The header's vox2ras is already RAS+ mm (nibabel's ``img.affine``); a 4th dimension holds
frames (time points of a functional or diffusion series), chosen with ``time=``.  A ``.mgh``
is memory-mapped and only the chosen frame is read; a ``.mgz`` is inflated up to it.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import Read, guarded, quote, xyz_to_zyx
from slicer.io.readers.nifti import block_index, check_sizes, import_nibabel, quietly

#: Bytes of an MGH header before its voxels.
HEADER_BYTES = 284


def read_mgh(path, *, time=None, channel=None):
    """Read ``path``; ``time`` chooses a frame of a 4D file (``channel``: refused, MGH has none)."""
    where = f"MGH file {quote(path)}"
    nibabel = import_nibabel(where)
    return guarded(where, "check that it is a complete .mgh/.mgz file", quietly, _read, nibabel,
                   path, where, {"time": time, "channel": channel})


def _read(nibabel, path, where, picks):
    img = nibabel.load(str(path))          # header only; the data stay on disk
    shape = tuple(int(n) for n in img.header.get_data_shape())
    check_sizes(path, where, shape, img.header.get_data_dtype(),
                compressed=str(path).lower().endswith(".mgz"), offset=HEADER_BYTES)
    block, chosen = block_index(shape, where, picks)
    zooms = [float(v) for v in img.header.get_zooms()[:3]]
    if not all(math.isfinite(v) and v > 0 for v in zooms):
        raise InputError(f"{where} has voxel sizes {zooms}; each must be a finite length > 0 (fix "
                         "the header)")
    arr = np.asanyarray(img.dataobj[block] if block else img.dataobj)
    affine = np.asarray(img.affine, dtype=np.float64)
    return Read(xyz_to_zyx(arr, where), affine=affine, meta={"mgh_affine": affine, **chosen})
