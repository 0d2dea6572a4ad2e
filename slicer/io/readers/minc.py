"""MINC 1 and 2 (``.mnc``: BrainWeb phantoms, MNI templates, the MINC tools' output) through nibabel.

nibabel's affine maps the array's spatial axes (in the file's dimension order, often zspace,
yspace, xspace) to MINC world coordinates, which are RAS+ mm as NIfTI's (x left to right, y
posterior to anterior, z inferior to superior); the fastest of them (the last) is the
volume's i axis.  Values are MINC's real values (the image-min/image-max scaling applied),
float32.  One non-spatial dimension is chosen from: ``time`` (fMRI, dynamic PET) with
``time=``, any other (``vector_dimension``) with ``channel=``; only that volume is read.
MINC 2 files are HDF5 and need h5py (in the ``io`` extra).
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import Read, check_alloc, choose_index, guarded, no_axis, quote
from slicer.io.readers.nifti import import_nibabel, quietly


def read_minc(path, *, time=None, channel=None):
    """Read ``path`` (see the module); ``time`` / ``channel`` choose along its one non-spatial
    dimension."""
    where = f"MINC file {quote(path)}"
    nibabel = import_nibabel(where)
    return guarded(where, "check that it is a complete .mnc file", quietly, _read, nibabel, path,
                   where, {"time": time, "channel": channel})


def _read(nibabel, path, where, picks):
    try:
        img = nibabel.load(str(path))          # header only; the data stay on disk
    except ModuleNotFoundError:                # nibabel imports h5py for MINC 2 only
        raise InputError(f"{where} is MINC 2 (HDF5), which needs h5py: pip install h5py, or "
                         "convert it to MINC 1 (mincconvert) or NIfTI (mnc2nii)") from None
    shape = tuple(int(n) for n in img.shape)
    names = list(getattr(getattr(img.dataobj, "minc_file", None), "_dim_names", None) or
                 ["time"] * (len(shape) - 3) + ["zspace", "yspace", "xspace"])
    spatial = [a for a, name in enumerate(names) if str(name).endswith("space")]
    other = [a for a in range(len(shape)) if a not in spatial]
    if len(spatial) != 3 or len(other) > 1 or len(names) != len(shape):
        raise InputError(f"{where} has dimensions {', '.join(map(str, names))} (shape {shape}); "
                         "a volume needs xspace, yspace, zspace and at most one more (time or a "
                         "vector dimension)")
    index, chosen = _choose(where, shape, names, other, picks)
    check_alloc(8 * math.prod(shape[a] for a in spatial), where)      # nibabel scales in float64
    affine = np.asarray(img.affine, dtype=np.float64)
    steps = np.linalg.norm(affine[:3, :3], axis=0)
    if not np.all(np.isfinite(affine)) or not np.all(steps > 0):
        raise InputError(f"{where} has voxel->world {np.round(affine[:3], 6).tolist()}: not finite "
                         "or a zero step; fix its dimensions' step, start and direction_cosines")
    arr = np.asarray(img.dataobj[index], dtype=np.float32)
    # The array's last axis varies fastest in the file (xspace, usually): it becomes i, so the
    # data need no transpose; the affine's columns follow (nibabel's are in array order).
    return Read(arr, affine=affine[:, [2, 1, 0, 3]],
                meta={"minc_affine": affine, "minc_dimensions": [str(n) for n in names], **chosen})


def _choose(where, shape, names, other, picks):
    """The array index of the chosen volume and ``{option: index, ...}``."""
    option = None
    if other:
        option = "time" if str(names[other[0]]) == "time" else "channel"
    for name, value in picks.items():
        if value is not None and name != option:
            raise no_axis(where, name, f"dimensions {', '.join(map(str, names))}")
    if option is None:
        return (slice(None),) * 3, {}
    axis = other[0]
    k = choose_index(where, option, picks[option], shape[axis], f"the {names[axis]!r} dimension")
    index = [slice(None)] * len(shape)
    index[axis] = k
    return tuple(index), {option: k, f"{option}_count": shape[axis]}
