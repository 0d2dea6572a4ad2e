"""The visible region of a frame as box-frame half-spaces (numpy only, no GL).

A frame draws the convex polyhedron *volume box ∩ crop box ∩ clip half-spaces ∩
near half-space*.  Everything is a half-space ``dot(n, p) <= w`` in the volume's
box frame (``n`` unit), where the renderer and the reference integrate:

* a crop box in voxel units is axis-aligned there: ``box_min + index * spacing``;
* world planes and a world crop box are moved there by the inverse of
  ``Volume.box_to_world`` (``n_box = Rᵀ n``, ``w_box = w − n · centre``);
* the *near plane*: the part of the region closer than :func:`near_depth` to the
  camera (along the view direction) is cut away, so the eye may sit inside the
  volume (orthographic and perspective alike).  It is added only where it cuts
  the box, so frames seen from outside are unchanged.

Half-spaces that cut nothing of the box are dropped (a crop box equal to the box
is no cut at all); one that removes the whole box leaves an empty region.  The
GL renderer (``segment_cut`` in ``shaders/slab.glsl``) and the CPU reference
(:mod:`slicer.reference`) end every ray at the exit of the same half-spaces.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slicer.planning.proxy import box_corners

__all__ = ["Region", "region", "world_halfspaces", "removes_all", "frustum_halfspaces",
           "near_depth", "NEAR_FRACTION", "MAX_HALFSPACES"]

#: The near plane's distance from the eye, as a fraction of the smallest voxel spacing.
NEAR_FRACTION = 1e-3
#: At most: crop box (6) + clip planes (6) + near plane (1); the shader's ``CLIP_COUNT``.
MAX_HALFSPACES = 13


@dataclass(frozen=True)
class Region:
    """A frame's visible region (box frame).

    Attributes
    ----------
    halfspaces : (K, 4) float64
        ``(nx, ny, nz, w)``: kept where ``dot(n, p) <= w``; the cuts a ray's segment ends at.
        Empty: the whole box.
    near : float or None
        The near plane's depth along the view direction from the eye, when it cuts the box.
    empty : bool
        Nothing of the box is left.
    """

    halfspaces: np.ndarray
    near: float | None
    empty: bool

    @property
    def clipped(self) -> bool:
        return len(self.halfspaces) > 0 or self.empty


def near_depth(volume) -> float:
    """Depth (world units along the view direction) in front of the eye where drawing starts."""
    return NEAR_FRACTION * float(min(volume.spacing))


def world_halfspaces(clipping, volume):
    """The crop box and clip planes of ``clipping`` as box-frame half-spaces, ``(K, 4)`` float64."""
    out = []
    if clipping is None:
        return np.zeros((0, 4))
    rot, centre = volume.box_to_world[:3, :3], volume.box_to_world[:3, 3]

    def from_world(n, w):
        n = np.asarray(n, np.float64)
        return np.concatenate([rot.T @ n, [w - n @ centre]])

    if clipping.crop is not None:
        lo, hi = np.array(clipping.crop[0::2]), np.array(clipping.crop[1::2])
        for a in range(3):
            e = np.eye(3)[a]
            if clipping.crop_units == "voxel":
                spacing, bmin = np.asarray(volume.spacing, np.float64), volume.box_min
                out += [np.concatenate([-e, [-(bmin[a] + lo[a] * spacing[a])]]),
                        np.concatenate([e, [bmin[a] + hi[a] * spacing[a]]])]
            else:
                out += [from_world(-e, -lo[a]), from_world(e, hi[a])]
    for nx, ny, nz, d in clipping.planes:       # kept: n . p >= d, i.e. (-n) . p <= -d
        out.append(from_world((-nx, -ny, -nz), -d))
    return np.array(out, dtype=np.float64).reshape(-1, 4)


def removes_all(clipping, volume):
    """Which cut of ``clipping`` alone leaves nothing of the volume's box, or None.

    Returns ``("crop", k)`` for bound ``k`` of ``clipping.crop`` (0 = x0, 1 = x1, ...),
    ``("plane", i)`` for ``clipping.planes[i]``, or None.  (Several cuts that only together
    leave nothing are not looked for: the frame is then empty, as :func:`region` says.)
    """
    corners = box_corners(volume.box_min, volume.box_max)
    ncrop = 0 if clipping is None or clipping.crop is None else 6
    for i, q in enumerate(world_halfspaces(clipping, volume)):
        if np.all(corners @ q[:3] - q[3] > 0):
            return ("crop", i) if i < ncrop else ("plane", i - ncrop)
    return None


def region(volume, view, camera, clipping) -> Region:
    """The frame's visible region: ``clipping`` (may be None) and the near plane, box frame.

    ``view`` is the :class:`slicer.planning.frameplan.BoxView` of ``camera``.
    """
    corners = box_corners(volume.box_min, volume.box_max)
    spaces = list(world_halfspaces(clipping, volume))
    near = near_depth(volume)
    v = np.asarray(view.view_direction, np.float64)
    if np.min((corners - view.eye) @ v) < near:
        spaces.append(np.concatenate([-v, [-(v @ view.eye + near)]]))
    else:
        near = None
    kept, empty = [], False
    for q in spaces:
        s = corners @ q[:3] - q[3]
        if np.any(s > 0):          # cuts the box (all s > 0: removes all of it)
            kept.append(q)
            empty |= bool(np.all(s > 0))
    arr = np.array(kept, dtype=np.float64).reshape(-1, 4)
    return Region(halfspaces=arr, near=near, empty=empty)


def frustum_halfspaces(view, camera, *, margin=2.0):
    """The perspective view pyramid's four sides (box frame), widened by ``margin`` pixels.

    Only geometry uses them (slice polygons, cap, the angle bound of the table's
    lengths when the eye is inside): pixel rays never cross them.
    """
    right, up, back = (np.asarray(b, np.float64) for b in view.basis)
    forward = -back
    ty = np.tan(np.radians(camera.fov) / 2) * (1 + 2 * margin / min(camera.width, camera.height))
    tx = ty * camera.aspect
    out = []
    for side, t in ((right, tx), (-right, tx), (up, ty), (-up, ty)):
        n = side - t * forward
        n /= np.linalg.norm(n)
        out.append(np.concatenate([n, [n @ view.eye]]))
    return np.array(out)
