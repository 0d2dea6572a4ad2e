"""Level of detail: which level of a multiscale volume (``Volume.levels``) a frame draws.

A level is right when its voxels project to about one pixel: finer levels add
texels the image cannot show (and read more chunks), coarser ones blur.  The
pixel's size in world units is the camera's:

* orthographic: ``view_height / height`` everywhere;
* perspective: ``2 r tan(fov / 2) / height`` at the distance ``r`` from the eye
  to the nearest point of the (finest level's) box, 0 with the eye inside, so
  the part of the volume closest to the eye is never undersampled.

The chosen level is the coarsest whose largest voxel edge is at most
``bias`` pixels (level 0 when even that one is larger).  The frame then renders
that level as a volume of its own, with its own spacing, so slab spacing,
table lengths and brick sizes follow it; :attr:`slicer.model.frame.FrameInfo.level`
reports it.  ``Sampling(level=k)`` forces level ``k``.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

__all__ = ["pixel_size", "choose_level", "level_volume"]


def pixel_size(volume, camera) -> float:
    """World length of one pixel where ``camera`` sees ``volume`` nearest (see the module docstring)."""
    if camera.projection == "orthographic":
        return camera.view_height / camera.height
    m = volume.box_to_world
    eye_box = m[:3, :3].T @ (np.asarray(camera.eye, np.float64) - m[:3, 3])
    nearest = np.clip(eye_box, volume.box_min, volume.box_max)
    r = float(np.linalg.norm(eye_box - nearest))
    return 2.0 * r * math.tan(math.radians(camera.fov) / 2.0) / camera.height


def choose_level(spacings, pixel, *, bias=1.0) -> int:
    """Index of the coarsest level whose largest spacing is at most ``bias * pixel`` (else 0).

    Parameters
    ----------
    spacings : (L, 3) float
        Spacing ``(sx, sy, sz)`` of each level, finest first.
    pixel : float
        World length of one pixel (:func:`pixel_size`).
    bias : float
        > 0; larger picks coarser levels.
    """
    edge = np.max(np.asarray(spacings, np.float64).reshape(-1, 3), axis=1)
    fits = np.nonzero(edge <= bias * pixel * (1.0 + 1e-9))[0]
    return int(fits.max()) if fits.size else 0


def level_volume(volume, camera, level=None):
    """``(volume to draw, level index or None)`` for this frame.

    ``level`` None: level of detail when ``volume`` has several levels (None
    reported for a single-level volume); an int forces that level.
    """
    levels = volume.levels
    if level is None:
        if len(levels) == 1:
            return volume, None
        level = choose_level([v.spacing for v in levels], pixel_size(volume, camera))
    elif level >= len(levels):
        raise InputError(f"level={level} (--pyramid-level) was asked for, but volume {volume.name!r} has "
                         f"{len(levels)} level(s) (0..{len(levels) - 1}); choose one of them or "
                         "leave level out (level of detail)")
    return levels[level], int(level)
