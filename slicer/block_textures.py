"""Window textures of block renders: a block's nodes plus apron, and their gradients.

A block render (:mod:`slicer.blocks`) reads the volume only inside the block
widened by the apron (``bricks.apron_nodes``: every segment a block draws, its
part of the cap included, ends within one slab, two with jitter, of the block),
so its texture holds only those nodes: the shader maps node indices through
``u_win_lo``/``u_win_shape`` (``shaders/slab.glsl``).  The gradient texture of a
window is computed from the window plus one node of halo (clamped to the
volume) and cropped: central differences inside, the volume's one-sided ones
at its faces, the whole volume's values bit for bit.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from .gllimits import checked
from .gpu import linear_clamped, texture_data

__all__ = ["BlockTextures", "WINDOWS_KEPT"]

#: Windows kept per renderer (a worker that renders several blocks of a frame keeps each).
WINDOWS_KEPT = 4


class BlockTextures:
    """Window textures ``(volume, gradient or None)`` per (data array, window), LRU.

    ``bytes_read`` counts the voxel bytes read from volumes to make them (a
    distributed worker's per-task accounting).
    """

    def __init__(self, ctx):
        self.ctx = ctx
        self.bytes_read = 0
        self._data = None
        self._kept = OrderedDict()

    def get(self, volume, lo, hi, *, lit):
        """Textures of nodes ``lo .. hi`` (x, y, z, inclusive); the gradient one when ``lit``."""
        if self._data is not volume.data:
            self.release()
            self._data = volume.data
        key = (tuple(int(v) for v in lo), tuple(int(v) for v in hi))
        if key not in self._kept:
            self._kept[key] = [self._volume(volume, *key), None]
            while len(self._kept) > WINDOWS_KEPT:
                for tex in self._kept.popitem(last=False)[1]:
                    if tex is not None:
                        tex.release()
        self._kept.move_to_end(key)
        entry = self._kept[key]
        if lit and entry[1] is None:
            entry[1] = self._gradient(volume, *key)
        return entry[0], entry[1]

    def _volume(self, volume, lo, hi):
        sub = np.asarray(volume.data[lo[2]:hi[2] + 1, lo[1]:hi[1] + 1, lo[0]:hi[0] + 1])
        self.bytes_read += sub.nbytes
        data, dtype = texture_data(volume, sub)
        size = tuple(int(h - l + 1) for l, h in zip(lo, hi))
        tex = checked(self.ctx, f"the block texture of volume {volume.name!r}",
                      lambda: self.ctx.texture3d(size, 1, np.ascontiguousarray(data), dtype=dtype,
                                                 alignment=1))
        linear_clamped(tex)
        return tex

    def _gradient(self, volume, lo, hi):
        from .gradients import node_gradients
        n = np.asarray(volume.shape_xyz)
        glo, ghi = np.maximum(np.asarray(lo) - 1, 0), np.minimum(np.asarray(hi) + 1, n - 1)
        sub = np.asarray(volume.data[glo[2]:ghi[2] + 1, glo[1]:ghi[1] + 1, glo[0]:ghi[0] + 1])
        self.bytes_read += sub.nbytes
        a, b = np.asarray(lo) - glo, np.asarray(hi) - glo
        grad = node_gradients(sub, volume.spacing)[a[2]:b[2] + 1, a[1]:b[1] + 1, a[0]:b[0] + 1]
        size = tuple(int(h - l + 1) for l, h in zip(lo, hi))
        tex = checked(self.ctx, f"the block gradient texture of volume {volume.name!r}",
                      lambda: self.ctx.texture3d(size, 3, np.ascontiguousarray(grad), dtype="f4"))
        linear_clamped(tex)
        return tex

    def release(self):
        for entry in self._kept.values():
            for tex in entry:
                if tex is not None:
                    tex.release()
        self._kept.clear()
        self._data = None
