"""Node gradients of a volume's scalar field (the normals of local illumination).

Central differences on the grid nodes, spacing-aware, one-sided at the borders::

    ds/dx[i] = (s[i+1] - s[i-1]) / (2 sx)     interior nodes
    ds/dx[0] = (s[1] - s[0]) / sx,  ds/dx[n-1] = (s[n-1] - s[n-2]) / sx

in *raw* scalar units per world unit (divide by ``hi - lo`` for the TF's
normalised ``t``).  The GL renderer uploads them as an RGB32F 3D texture
(trilinearly filtered) and the CPU reference interpolates the same float32
values trilinearly, so shaded renders have ground truth.  float32 rather than
half floats: raw uint16 data reaches gradients of 65535 per voxel, above
float16's 65504, and half floats keep only 11 bits of direction.
"""
from __future__ import annotations

import numpy as np

__all__ = ["node_gradients"]


def node_gradients(data, spacing):
    """Central-difference gradient at every node.

    Parameters
    ----------
    data : (nz, ny, nx) array_like
        Scalars on the nodes, at least 2 nodes per axis.
    spacing : (sx, sy, sz) float
        Node spacing in world units.

    Returns
    -------
    (nz, ny, nx, 3) float32 ndarray
        ``(ds/dx, ds/dy, ds/dz)`` in raw scalar units per world unit.
    """
    data = np.asarray(data, dtype=np.float32)
    sx, sy, sz = (float(v) for v in spacing)
    # np.gradient's edge_order=1 is exactly the one-sided border rule above; axes are (z, y, x).
    gz, gy, gx = np.gradient(data, sz, sy, sx, edge_order=1)
    out = np.empty(data.shape + (3,), dtype=np.float32)
    out[..., 0], out[..., 1], out[..., 2] = gx, gy, gz
    return out
