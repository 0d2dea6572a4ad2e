"""The scalar under the cursor: the first visible voxel along a pixel's ray (numpy, no GL)."""
from __future__ import annotations

import numpy as np

from slicer.planning.frameplan import box_view

__all__ = ["scalar_at_pixel", "PICK_SAMPLES"]

#: Points sampled along the ray's chord through the box.
PICK_SAMPLES = 512


def scalar_at_pixel(volume, camera, x, y, *, tf=None, scalar_range=None, samples=PICK_SAMPLES):
    """The raw scalar at the first point of pixel ``(x, y)``'s ray (window pixels, y down) where
    ``tf`` has extinction > 0 (without ``tf``: the first point inside the box), nearest voxel;
    None when the ray misses the box or sees nothing.  ``scalar_range``: the scalars the TF's
    domain spans (the frame's ``FrameInfo.scalar_range``; default the TF's domain).
    """
    col, row = int(x), int(y)
    if not (0 <= col < camera.width and 0 <= row < camera.height):
        return None
    origins, directions = camera.rays()
    view = box_view(volume, camera)
    o = view.points_to_box(origins[row, col])
    d = view.to_box(directions[row, col])
    lo, hi = volume.box_min, volume.box_max
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - o) / d, (hi - o) / d
    near = np.nanmax(np.minimum(t0, t1))
    far = np.nanmin(np.maximum(t0, t1))
    if not far > max(near, 0.0):
        return None
    t = np.linspace(max(near, 0.0), far, samples)
    p = o + t[:, None] * d
    idx = np.clip(np.rint((p - lo) / np.asarray(volume.spacing)), 0, np.array(volume.shape_xyz) - 1)
    idx = idx.astype(np.int64)
    values = np.asarray(volume.data[idx[:, 2], idx[:, 1], idx[:, 0]], dtype=np.float64)
    if tf is not None:
        (d0, d1), (r0, r1) = tf.domain, scalar_range or tf.domain
        visible = tf.evaluate(d0 + (values - r0) / (r1 - r0) * (d1 - d0))[1] > 0
        if not visible.any():
            return None
        return float(values[np.argmax(visible)])
    return float(values[0])

