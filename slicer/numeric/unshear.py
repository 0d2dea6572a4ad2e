"""Sheared grids (gantry-tilted CT) resampled onto a rectilinear grid at load time.

A CT series acquired with a tilted gantry has slices that are parallel but offset sideways
from one to the next, so its voxel -> world affine has shear (its k column is not
perpendicular to the slice plane).  The renderer needs rotations and scalings only, so a
reader's sheared grid is resampled here, as dcm2niix and 3D Slicer do for such series.

With ``A = Q R`` (QR of the affine's 3x3, ``R`` upper triangular with a positive diagonal),
the output grid's axes are ``Q``'s columns with spacings ``diag(R)``: i keeps its direction,
j is made perpendicular to i in the slice plane, k perpendicular to both.  Output node
``n`` (shifted by whole nodes so that no data is lost) maps to the input index
``U (n + shift)`` with ``U = diag(R)^-1``-scaled ``R^-1 diag(R)``, unit upper triangular:
the slice index is unchanged, so each output slice is its input slice shifted (bilinear)
in its own plane, and slice 0 lands on the input's nodes.  Nodes outside the input take
the data's minimum (air, for CT).
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

#: Largest |cos| between unit voxel axes counted as perpendicular (as the Volume checks).
SHEAR_TOL = 1e-4
#: Largest growth of the node count by the resampling (a damaged header, not a tilt, beyond).
MAX_GROWTH = 8


def shear_angle(affine) -> float:
    """Degrees by which the voxel axes of ``affine`` miss being perpendicular (0 without shear)."""
    cols = np.asarray(affine, dtype=np.float64)[:3, :3]
    norms = np.linalg.norm(cols, axis=0)
    if not np.all(norms > 0) or not np.all(np.isfinite(cols)):
        return 0.0                       # the Volume's own check names what is wrong
    unit = cols / norms
    cos = float(np.abs(unit.T @ unit - np.eye(3)).max())
    return math.degrees(math.asin(min(1.0, cos))) if cos > SHEAR_TOL else 0.0


def unshear(data, affine, *, where, memory_check=None):
    """``(data, affine, note)`` of ``data[z, y, x]`` on a sheared ``affine``, resampled.

    Parameters
    ----------
    data : (nz, ny, nx) array
        Node values; integer data stay integer (rounded to the nearest value).
    affine : (4, 4) array
        Voxel (i, j, k) -> world, with shear.
    where : str
        The file, for messages.
    memory_check : callable, optional
        ``memory_check(nbytes, where, what)``, called before the output is allocated.

    Returns
    -------
    data : (nz, ny', nx') ndarray
        The resampled nodes (the grid grows sideways to hold every input node).
    affine : (4, 4) ndarray
        Its rotation-and-scaling affine.
    note : str
        What was done, for the volume's notes.
    """
    # deferred: the kernels are Numba's; the Volume's shear check (shear_angle) needs none
    from slicer.numeric.unshear_kernels import unshear_slices

    data = np.asarray(data)
    if not data.dtype.isnative:                 # big-endian files (MGH, VTK): Numba needs native
        data = data.astype(data.dtype.newbyteorder("="))
    angle = shear_angle(affine)
    a = np.asarray(affine, dtype=np.float64)
    q, diag, u = _factor(a[:3, :3], angle, where)
    nz, ny, nx = data.shape
    x0, y0, shape = _output_grid(data.shape, u)
    if math.prod(shape) > MAX_GROWTH * data.size:
        raise InputError(f"{where}: its shear ({angle:.3g} degrees) would grow the grid from "
                         f"{nx}x{ny}x{nz} to {shape[2]}x{shape[1]}x{shape[0]} nodes to resample it "
                         f"(over {MAX_GROWTH}x); a gantry tilt is tens of degrees at most: check the "
                         "file's orientation header")
    dtype = data.dtype if data.dtype.kind in "iu" else np.dtype(np.float32)
    if memory_check is not None:
        memory_check(math.prod(shape) * dtype.itemsize, where, "the volume resampled off its shear")
    out = np.empty(shape, dtype=dtype)
    unshear_slices(data, u[0, 1], u[0, 2], u[1, 2], float(x0), float(y0), float(np.min(data)),
                   dtype.kind in "iu", out)
    new = np.eye(4)
    new[:3, :3] = q * diag
    new[:3, 3] = a[:3, 3] + q @ (diag * np.array([x0, y0, 0.0]))
    note = (f"sheared grid (voxel axes {angle:.3g} degrees from perpendicular, e.g. a gantry "
            f"tilt) resampled onto a rectilinear one: {nx}x{ny}x{nz} -> "
            f"{shape[2]}x{shape[1]}x{shape[0]} nodes, each slice shifted in its plane (bilinear)")
    return out, new, note


def _factor(m, angle, where):
    """``(Q, diag(R), U = R^-1 diag(R))`` of ``m = Q R``, R's diagonal positive."""
    q, r = np.linalg.qr(m)
    if np.min(np.abs(np.diag(r)) / np.linalg.norm(m, axis=0)) < 1e-6:
        raise InputError(f"{where} has voxel axes that are (nearly) parallel, {90 - angle:.3g} "
                         "degrees apart: its orientation header describes no grid; fix it")
    signs = np.sign(np.diag(r))
    q, r = q * signs, (r.T * signs).T     # positive diagonal: each axis keeps its direction
    diag = np.diag(r)
    return q, diag, np.linalg.solve(r, np.diag(diag))      # U: unit upper triangular


def _output_grid(shape, u):
    """``(x0, y0, (nz, ny', nx'))``: the output's first node index and size, holding every input node.

    The output index (before the shift) of input node (i, j, k) is U^-1 (i, j, k):
    y' = j - u12 k, x' = i - u01 y' - u02 k; linear, so the input's corners bound it.
    """
    nz, ny, nx = shape
    u01, u02, u12 = u[0, 1], u[0, 2], u[1, 2]
    corners = [(i, j, k) for i in (0, nx - 1) for j in (0, ny - 1) for k in (0, nz - 1)]
    ys = [j - u12 * k for i, j, k in corners]
    xs = [i - u01 * (j - u12 * k) - u02 * k for i, j, k in corners]
    y0, y1 = math.floor(min(ys) + 1e-9), math.ceil(max(ys) - 1e-9)
    x0, x1 = math.floor(min(xs) + 1e-9), math.ceil(max(xs) - 1e-9)
    return x0, y0, (nz, y1 - y0 + 1, x1 - x0 + 1)
