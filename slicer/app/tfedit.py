"""The transfer-function editor's model (no GL, no ImGui): points, histogram, mapping, undo.

A :class:`TFEditor` holds the control points of a piecewise-linear TF (scalar,
linear RGB, extinction τ) and shows them on a canvas: x is the scalar (in data
units: the TF's domain is drawn over the frame's scalar range), y the opacity of
one *unit distance* ``α = 1 − exp(−τ u)`` (0 at the bottom, 1 at the top), over a
histogram of the volume's scalars with log counts (:func:`histogram`, from a
strided sample of at most ``max_samples`` voxels, so memory-mapped volumes are
read only in part).  Pointer events in canvas pixels add, drag and delete points;
every change goes on an undo stack (:meth:`undo`/:meth:`redo` restore the points
exactly).  :meth:`transfer_function` is the TF to render; :attr:`version` counts
changes.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError
from preint.transfer import TransferFunction

__all__ = ["TFEditor", "histogram", "HIT_RADIUS", "MAX_OPACITY", "HISTOGRAM_SAMPLES"]

#: A press within this many pixels of a point picks it.
HIT_RADIUS = 7.0
#: The top of the canvas: opacity 1 would be infinite extinction.
MAX_OPACITY = 0.999
#: Voxels sampled (strided) for the histogram.
HISTOGRAM_SAMPLES = 1 << 20


def histogram(data, value_range, *, bins=128, max_samples=HISTOGRAM_SAMPLES):
    """``(counts (bins,), edges (bins + 1,))`` of ``data`` over ``value_range`` (data units).

    At most ``max_samples`` voxels are read: every ``s``-th along each axis, ``s``
    the smallest stride that fits (a memory map is read only there).
    """
    lo, hi = (float(v) for v in value_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"histogram value_range ({lo:g}, {hi:g}) must be finite with lo < hi")
    stride = max(1, math.ceil((data.size / max_samples) ** (1.0 / data.ndim)))
    sample = np.asarray(data[(slice(None, None, stride),) * data.ndim], dtype=np.float64)
    counts, edges = np.histogram(sample, bins=int(bins), range=(lo, hi))
    return counts, edges


class TFEditor:
    """Control points of a TF with canvas mapping, pointer editing and undo.

    Parameters
    ----------
    tf : preint.transfer.TransferFunction
        The starting TF (data-unit domain).
    data_range : (lo, hi), optional
        The scalars the TF's domain is drawn over (the frame's scalar range);
        default the TF's domain.
    unit_distance : float
        The length whose opacity the canvas shows (world units, > 0).
    counts : (bins,) array_like, optional
        Histogram counts over ``data_range`` (:func:`histogram`).
    """

    def __init__(self, tf, *, data_range=None, unit_distance=1.0, counts=None):
        if not unit_distance > 0:
            raise InputError(f"unit_distance={unit_distance!r} must be > 0 world units")
        self.unit_distance = float(unit_distance)
        self.data_range = tuple(float(v) for v in (data_range or tf.domain))
        self.counts = None if counts is None else np.asarray(counts, dtype=np.float64)
        self.canvas = (0.0, 0.0, 1.0, 1.0)
        self.selected, self.dragging = None, False
        self.version = 0
        self._undo, self._redo = [], []
        self.load(tf, record=False)

    # -- the TF ---------------------------------------------------------------------------
    def load(self, tf, *, record=True):
        """Replace the points by ``tf``'s (a preset or a file); undoable."""
        if record:
            self._push()
        self.domain, self.name = tuple(tf.domain), tf.name
        self.scalars = [float(s) for s in tf.scalars]
        self.colors = [tuple(float(c) for c in rgb) for rgb in tf.colors]
        self.extinction = [float(t) for t in tf.extinction]
        self.selected = None
        self.version += 1

    def transfer_function(self) -> TransferFunction:
        return TransferFunction(self.scalars, self.colors, self.extinction, domain=self.domain,
                                name=self.name)

    def _snapshot(self):
        return (list(self.scalars), list(self.colors), list(self.extinction), self.domain, self.name)

    def _push(self):
        self._undo.append(self._snapshot())
        self._redo.clear()

    def _restore(self, snap):
        self.scalars, self.colors, self.extinction = list(snap[0]), list(snap[1]), list(snap[2])
        self.domain, self.name = snap[3], snap[4]
        self.selected, self.dragging = None, False
        self.version += 1

    def undo(self) -> bool:
        """Restore the points before the last change; False when there is none."""
        if not self._undo:
            return False
        self._redo.append(self._snapshot())
        self._restore(self._undo.pop())
        return True

    def redo(self) -> bool:
        if not self._redo:
            return False
        self._undo.append(self._snapshot())
        self._restore(self._redo.pop())
        return True

    # -- mapping ----------------------------------------------------------------------------
    def opacity(self, extinction):
        return -math.expm1(-extinction * self.unit_distance)

    def to_data(self, scalar):
        """A TF scalar in data units (the domain drawn over ``data_range``)."""
        (d0, d1), (lo, hi) = self.domain, self.data_range
        return lo + (scalar - d0) / (d1 - d0) * (hi - lo)

    def to_screen(self, index):
        """Canvas pixel ``(x, y)`` of point ``index`` (y down)."""
        x0, y0, w, h = self.canvas
        d0, d1 = self.domain
        return (x0 + w * (self.scalars[index] - d0) / (d1 - d0),
                y0 + h * (1.0 - self.opacity(self.extinction[index])))

    def from_screen(self, x, y):
        """``(TF scalar, extinction)`` at canvas pixel ``(x, y)``, clamped to the canvas."""
        x0, y0, w, h = self.canvas
        d0, d1 = self.domain
        u = min(1.0, max(0.0, (x - x0) / w))
        alpha = min(MAX_OPACITY, max(0.0, 1.0 - (y - y0) / h))
        return d0 + u * (d1 - d0), -math.log1p(-alpha) / self.unit_distance

    def hit(self, x, y):
        """The point within :data:`HIT_RADIUS` pixels of ``(x, y)`` (nearest), or None."""
        best, index = HIT_RADIUS, None
        for k in range(len(self.scalars)):
            px, py = self.to_screen(k)
            dist = math.hypot(px - x, py - y)
            if dist <= best:
                best, index = dist, k
        return index

    # -- pointer ----------------------------------------------------------------------------
    def press(self, x, y, *, button=0):
        """Left: pick a point to drag, or add one (colour interpolated); right: delete one."""
        k = self.hit(x, y)
        if button == 1:
            if k is not None and len(self.scalars) > 2:
                self._push()
                for seq in (self.scalars, self.colors, self.extinction):
                    del seq[k]
                self.selected = None
                self.version += 1
            return
        if k is None:
            k = self._add(*self.from_screen(x, y))
        else:
            self._push()
        self.selected, self.dragging = k, True

    def _add(self, scalar, extinction):
        if scalar in self.scalars:
            return self.scalars.index(scalar)
        self._push()
        colour = tuple(float(c) for c in self.transfer_function().evaluate(np.array([scalar]))[0][0])
        k = int(np.searchsorted(self.scalars, scalar))
        self.scalars.insert(k, scalar)
        self.colors.insert(k, colour)
        self.extinction.insert(k, extinction)
        self.version += 1
        return k

    def drag_to(self, x, y):
        """Move the dragged point: opacity to ``y``, scalar to ``x`` between its neighbours."""
        if not self.dragging or self.selected is None:
            return
        k = self.selected
        scalar, extinction = self.from_screen(x, y)
        gap = 1e-6 * (self.domain[1] - self.domain[0])
        lo = self.scalars[k - 1] + gap if k > 0 else -math.inf
        hi = self.scalars[k + 1] - gap if k + 1 < len(self.scalars) else math.inf
        self.scalars[k] = min(hi, max(lo, scalar))
        self.extinction[k] = extinction
        self.version += 1

    def release(self):
        self.dragging = False

    def set_color(self, index, rgb):
        """Colour of point ``index`` (linear RGB in 0..1); undoable."""
        rgb = tuple(min(1.0, max(0.0, float(c))) for c in rgb)
        if rgb != self.colors[index]:
            self._push()
            self.colors[index] = rgb
            self.version += 1

    def log_counts(self):
        """Histogram heights in 0..1: ``log(1 + count) / log(1 + max)`` (None without counts)."""
        if self.counts is None or self.counts.max() <= 0:
            return None
        return np.log1p(self.counts) / np.log1p(self.counts.max())
