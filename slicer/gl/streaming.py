"""Streaming bricks: window textures, an LRU of them within the memory budget, the streamed draw.

A *window texture* holds nodes ``[lo, hi]`` (inclusive, x y z) of a volume; the shader maps
a node index ``i`` to the texture coordinate ``(i - u_win_lo + 0.5) / u_win_shape``
(``shaders/slab.glsl``), so the whole volume is ``lo = 0, shape = u_shape``.  A brick's
window is its nodes plus an apron of :func:`window_apron` nodes per side, so every
segment the brick draws reads the same trilinear values as from the whole texture
(segments are never split at brick faces, docs/bricks.md).  Lit windows carry the node
gradients of the same nodes, computed from the window plus one node of halo, equal to the
whole volume's (:func:`window_gradients`).

A frame *streams* (docs/bricks.md, "Streaming") when ``Sampling(streaming=True)`` or, with
``streaming=None``, when the volume or its gradient texture does not fit one texture of
the renderer's budget (``Renderer.memory_budget_bytes``), the driver's per-texture cap or
``GL_MAX_3D_TEXTURE_SIZE``: the planes are drawn brick by brick in visibility order, each
with its window bound (uploaded on a miss, :class:`WindowCache`: least recently used out,
its bytes never over the budget); empty (skipped) bricks are never read or uploaded.

The entry cap is drawn per brick after the planes (:meth:`StreamDraw.cap`): the whole
cap geometry, scissored to the brick's screen box, each fragment kept only by the brick
that holds its (interpolated, so bit-identical) entry point.  The cap's segment ends at the
nearest plane drawn at the pixel.  When that end lies outside the brick's window the cap
is longer than any segment a drawn plane in front would leave, so the planes in front at
that pixel were skipped as empty, and the cap runs through skipped segments only: it adds
exactly nothing ("over"/"under": discarded), and its scalar reads the empty value ("mip",
"xray": t = 0; "minip": t = 1) as an empty brick's cap does (docs/bricks.md).

Block renders (:mod:`slicer.planning.blocks`) bind their window (the block's nodes plus apron) from the
same cache.  Functions here work outside the renderer too: :func:`upload_window` makes
the textures of nodes ``[lo, hi]`` and :meth:`Window.use` binds them and sets the window
uniforms on a program.  Regions are read as ``volume.data[z0:z1, y0:y1, x0:x1]``
(:func:`slicer.model.volume.read_block`), which works for arrays, memory maps and lazy arrays alike.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import moderngl
import numpy as np

from preint.errors import InputError

from slicer.gl.gllimits import GlLimits, check_texture, checked
from slicer.gl.gpu import GL_TEXEL_BYTES, dtype_name, linear_clamped, texture_data
from slicer.gl.passes import SAMPLER_UNITS, set_uniform
from slicer.model.volume import read_block, z_slabs  # read_block: nodes [lo, hi] (arrays, memory maps, lazy)
from slicer.numeric.gradients import node_gradients
from slicer.planning.brick_geometry import segment_apron

__all__ = ["read_block", "z_slabs", "window_gradients", "texture_footprint",
           "window_nbytes", "coefficient_nodes", "coefficient_block", "CoefficientArray",
           "upload_coefficient_window", "Window", "upload_window", "WindowCache", "window_apron", "brick_window",
           "streaming_reason", "StreamDraw", "cap_bricks", "GRADIENT_TEXEL_BYTES",
           "MAX_STREAM_BRICKS"]

#: Bytes per texel of a gradient window (RGB32F).
GRADIENT_TEXEL_BYTES = 12
#: The most bricks a streamed frame's automatic brick edge may give: each brick costs
#: planning arrays of ~200 bytes (corners, slice polygons), so 2^20 bricks ~ 0.2 GiB.
MAX_STREAM_BRICKS = 2 ** 20


def window_gradients(volume, lo, hi):
    """``(nz, ny, nx, 3)`` float32 node gradients of nodes ``[lo, hi]``, equal to the whole volume's.

    :func:`slicer.numeric.gradients.node_gradients` of the window widened by one node of halo
    (clamped to the volume, where the one-sided border rule then applies as for the whole
    volume), cropped back: central differences read one neighbour, so every value is the
    whole volume's bit for bit.
    """
    lo, hi = np.asarray(lo, int), np.asarray(hi, int)
    glo, ghi = _halo(volume, lo, hi)
    grad = node_gradients(read_block(volume, glo, ghi), volume.spacing)
    (x0, y0, z0), (x1, y1, z1) = lo - glo, hi - glo
    return np.ascontiguousarray(grad[z0:z1 + 1, y0:y1 + 1, x0:x1 + 1])


def texture_footprint(shape, texel_bytes, limits=None):
    """Bytes a ``shape`` (w, h, d) 3D texture takes in the driver's memory.

    llvmpipe (``limits.max_texture_bytes`` set) pads every row to 64 bytes and the rows of
    a layer to a multiple of 4 (Mesa's ``llvmpipe_texture_layout``: a 43³ R16 window takes
    1.52x its texels, measured in RssAnon); other drivers: the texels' bytes.
    """
    w, h, d = (int(n) for n in shape)
    if limits is not None and limits.max_texture_bytes is not None:
        return -(-w * int(texel_bytes) // 64) * 64 * (-(-h // 4) * 4) * d
    return w * h * d * int(texel_bytes)


def window_nbytes(volume, lo, hi, *, gradient=False, limits=None, coef=None):
    """Texture bytes of the window of nodes ``[lo, hi]`` (plus its gradient window).

    With ``limits``, the driver's footprint (:func:`texture_footprint`), else the texels' bytes.
    ``coef``: ``(clo, chi)``, the coefficient nodes of a cubic window (:func:`coefficient_nodes`):
    its R32F texture instead of the data's (no gradient texture: the shader differentiates).
    """
    if coef is not None:
        shape = tuple(int(b) - int(a) + 1 for a, b in zip(*coef))
        return texture_footprint(shape, 4, limits)
    shape = tuple(int(b) - int(a) + 1 for a, b in zip(lo, hi))
    nbytes = texture_footprint(shape, GL_TEXEL_BYTES[volume.data.dtype.name], limits)
    if gradient:
        nbytes += texture_footprint(shape, GRADIENT_TEXEL_BYTES, limits)
    return nbytes


def coefficient_nodes(volume, lo, hi, *, lit=False):
    """``(clo, chi)``: the B-spline coefficient nodes a cubic window of nodes ``[lo, hi]`` holds.

    The spline at node index ``x`` reads coefficients ``floor(x) - 1 .. floor(x) + 2`` (the
    last with weight 0 at a node, clamped to the window's edge texel there), so a window whose
    points lie in ``[lo, hi]`` needs one more node each side; lit, the shader's central
    differences read one node further (``cubic_gradient``).  Clamped to ``[-1, n]``: the
    mirrored pad node at the volume's boundary, as the whole-volume texture's.
    """
    extra = 2 if lit else 1
    n = np.asarray(volume.shape_xyz)
    clo = np.maximum(np.asarray(lo, int) - extra, -1)
    chi = np.minimum(np.asarray(hi, int) + extra, n)
    return tuple(int(v) for v in clo), tuple(int(v) for v in chi)


def coefficient_block(volume, filter, clo, chi):
    """``(coefficients, read_bytes)``: float32 ``(z, y, x)`` coefficients of nodes ``[clo, chi]``.

    "cubic": :func:`slicer.numeric.prefilter.prefilter_block` over the nodes plus its halo
    (:data:`slicer.numeric.prefilter.HALO`; nodes -1 and n are the mirrored pad); "bspline": the data
    themselves (mirrored at -1 and n).  ``read_bytes``: the voxel bytes read.
    """
    # deferred: Numba (the prefilter's kernels) loads only for a cubic frame
    from slicer.numeric.prefilter import HALO, mirror, prefilter_block
    n = np.asarray(volume.shape_xyz)
    clo, chi = np.asarray(clo, int), np.asarray(chi, int)
    lo = np.maximum(np.minimum(clo, mirror(clo, n)), 0)
    hi = np.minimum(np.maximum(chi, mirror(chi, n)), n - 1)
    if filter == "cubic":
        lo, hi = np.maximum(lo - HALO, 0), np.minimum(hi + HALO, n - 1)
        coef = prefilter_block(volume.data, clo, chi)
    else:
        block = np.asarray(read_block(volume, lo, hi), np.float32)
        picks = [mirror(np.arange(clo[a], chi[a] + 1), n[a]) - lo[a] for a in range(3)]
        coef = np.ascontiguousarray(block[np.ix_(picks[2], picks[1], picks[0])])
    return coef, int(np.prod(hi - lo + 1)) * volume.data.dtype.itemsize


class CoefficientArray:
    """The B-spline coefficients of a volume as a lazy ``(nz, ny, nx)`` array, prefiltered per read.

    ``coef[z0:z1, y0:y1, x0:x1]`` runs :func:`slicer.numeric.prefilter.prefilter_block` over that
    block plus its halo, so brick ranges of a streamed cubic frame
    (:func:`slicer.planning.bricks.brick_ranges`, one z window at a time) never prefilter, nor hold,
    the whole volume: a memory-mapped volume stays streamable.  Equal to the whole-volume
    prefilter within ``|POLE|^HALO`` of the data's scale.
    """

    def __init__(self, data):
        self.data = data
        self.shape = tuple(data.shape)
        self.dtype = np.dtype(np.float32)
        self.ndim = 3

    def __getitem__(self, index):
        from slicer.numeric.prefilter import prefilter_block     # deferred: Numba, cubic frames only
        if not isinstance(index, tuple) or len(index) != 3 or \
                not all(isinstance(s, slice) and s.step in (None, 1) for s in index):
            raise InputError(f"CoefficientArray reads blocks coef[z0:z1, y0:y1, x0:x1], got {index!r}; "
                             "index it with three unit-step slices")
        bounds = [s.indices(n)[:2] for s, n in zip(index, self.shape)]
        lo = [a for a, _ in bounds][::-1]
        hi = [b - 1 for _, b in bounds][::-1]
        return prefilter_block(self.data, lo, hi)


@dataclass
class Window:
    """The textures of nodes ``[lo, lo + shape)`` of a volume (x, y, z), and their bytes.

    ``nbytes``: what they take in the driver's memory (:func:`texture_footprint`);
    ``data_bytes``: the texel bytes uploaded; ``read_bytes``: the voxel bytes read from the
    volume to make them (the gradients' halo window included).
    """

    lo: tuple
    shape: tuple
    volume: object
    gradient: object = None
    nbytes: int = 0
    data_bytes: int = 0
    read_bytes: int = 0
    coef_lo: tuple = None          # a cubic window: ``volume`` holds coefficients of nodes
    coef_shape: tuple = None       # coef_lo + [0, coef_shape) (:func:`coefficient_nodes`)

    @property
    def uniforms(self) -> dict:
        """``u_win_lo`` and ``u_win_shape`` of ``shaders/slab.glsl`` (a cubic window: ``u_coef_*`` too).

        ``coef_at`` maps node index ``x`` to ``((x + 1.5) - u_coef_shift) / u_coef_shape`` with
        ``u_coef_shift`` the first coefficient node + 1: 0 for the whole-volume texture (pad node -1).
        """
        out = {"u_win_lo": tuple(float(v) for v in self.lo),
               "u_win_shape": tuple(float(v) for v in self.shape)}
        if self.coef_lo is not None:
            out["u_coef_shift"] = tuple(float(c + 1) for c in self.coef_lo)
            out["u_coef_shape"] = tuple(float(v) for v in self.coef_shape)
        return out

    def use(self, *programs):
        """Bind the textures to the renderer's units and set the window uniforms on ``programs``."""
        self.volume.use(SAMPLER_UNITS["u_volume"])
        if self.gradient is not None:
            self.gradient.use(SAMPLER_UNITS["u_gradient"])
        for prog in programs:
            for name, value in self.uniforms.items():
                set_uniform(prog, name, value)

    def release(self):
        for tex in (self.volume, self.gradient):
            if tex is not None:
                tex.release()
        self.volume = self.gradient = None


def upload_coefficient_window(ctx, volume, lo, hi, *, filter, lit=False, limits=None):
    """The cubic :class:`Window` of nodes ``[lo, hi]``: R32F B-spline coefficients of ``filter``.

    The texture holds the coefficient nodes :func:`coefficient_nodes` ``(lo, hi, lit)``
    (:func:`coefficient_block`: prefiltered over the window plus its halo for "cubic", the
    data for "bspline"); ``u_win_lo``/``u_win_shape`` stay the nodes ``[lo, hi]``.
    """
    limits = GlLimits.of(ctx) if limits is None else limits
    lo, hi = _checked_nodes(volume, lo, hi)
    clo, chi = coefficient_nodes(volume, lo, hi, lit=lit)
    shape = tuple(b - a + 1 for a, b in zip(clo, chi))
    what = f"the {filter} coefficient window of nodes {clo}..{chi} of volume {volume.name!r} (R32F)"
    check_texture(what, shape, 4, kind="3d", limits=limits, budget_bytes=None,
                  fix="use smaller bricks (bricks=)")
    coef, read = coefficient_block(volume, filter, clo, chi)
    tex = checked(ctx, what, lambda: ctx.texture3d(shape, 1, coef, dtype="f4", alignment=1))
    linear_clamped(tex)
    return Window(lo=lo, shape=tuple(b - a + 1 for a, b in zip(lo, hi)), volume=tex,
                  nbytes=window_nbytes(volume, lo, hi, limits=limits, coef=(clo, chi)),
                  data_bytes=coef.nbytes, read_bytes=read, coef_lo=clo, coef_shape=shape)


def _checked_nodes(volume, lo, hi):
    lo = tuple(int(v) for v in lo)
    hi = tuple(int(v) for v in hi)
    n = volume.shape_xyz
    if not all(0 <= a < b <= m - 1 for a, b, m in zip(lo, hi, n)):
        raise InputError(f"window nodes {lo}..{hi} are not inside volume {volume.name!r} "
                         f"({'x'.join(map(str, n))} nodes) with at least 2 nodes per axis")
    return lo, hi


def upload_window(ctx, volume, lo, hi, *, gradient=False, limits=None):
    """The :class:`Window` of nodes ``[lo, hi]`` (inclusive, x y z) of ``volume``.

    Parameters
    ----------
    ctx : moderngl.Context
    volume : slicer.model.volume.Volume
    lo, hi : (3,) int
        First and last node per axis, ``0 <= lo < hi <= n - 1``.
    gradient : bool
        Also upload the window's node gradients (lighting).
    limits : slicer.gl.gllimits.GlLimits, optional
        Checked before allocating (default: the context's).

    Every texture is checked against the limits before it is made and against the GL
    error state after (:func:`slicer.gl.gllimits.checked`).
    """
    limits = GlLimits.of(ctx) if limits is None else limits
    lo, hi = _checked_nodes(volume, lo, hi)
    shape = tuple(b - a + 1 for a, b in zip(lo, hi))
    name = dtype_name(volume)
    what = f"the window texture of nodes {lo}..{hi} of volume {volume.name!r}"
    fix = "use smaller bricks (bricks=)"
    check_texture(what, shape, GL_TEXEL_BYTES[name], kind="3d", limits=limits, budget_bytes=None, fix=fix)
    voxels = read_block(volume, lo, hi)
    data, dtype = texture_data(volume, voxels)
    tex = checked(ctx, what, lambda: ctx.texture3d(shape, 1, data, dtype=dtype, alignment=1))
    linear_clamped(tex)
    win = Window(lo=lo, shape=shape, volume=tex,
                 nbytes=window_nbytes(volume, lo, hi, gradient=gradient, limits=limits),
                 data_bytes=window_nbytes(volume, lo, hi, gradient=gradient),
                 read_bytes=voxels.nbytes)
    if gradient:
        check_texture(what + " (gradients, RGB32F)", shape, GRADIENT_TEXEL_BYTES, kind="3d",
                      limits=limits, budget_bytes=None, fix=fix)
        grad = window_gradients(volume, lo, hi)
        win.read_bytes += _halo_nbytes(volume, lo, hi)
        try:
            win.gradient = checked(ctx, what + " (gradients)",
                                   lambda: ctx.texture3d(shape, 3, grad, dtype="f4"))
        except InputError:
            win.release()
            raise
        linear_clamped(win.gradient)
    return win


def _halo(volume, lo, hi):
    """Nodes ``[lo - 1, hi + 1]`` clamped to the volume: what :func:`window_gradients` reads."""
    n = np.asarray(volume.shape_xyz)
    return np.maximum(np.asarray(lo) - 1, 0), np.minimum(np.asarray(hi) + 1, n - 1)


def _halo_nbytes(volume, lo, hi):
    glo, ghi = _halo(volume, lo, hi)
    return int(np.prod(ghi - glo + 1)) * volume.data.dtype.itemsize


class WindowCache:
    """Window textures of one volume, least recently used out, within ``budget_bytes``.

    ``nbytes`` is what the held windows take in the driver's memory
    (:func:`texture_footprint`), ``pending_bytes`` what evicted windows may still hold until
    the draws queued before ``ctx.finish()`` are done; their sum never exceeds the budget.
    Counters (``uploads``, ``uploaded_bytes`` of texels, ``hits``, ``finishes``,
    ``peak_bytes`` of the sum) run until :meth:`reset_counters`; ``read_bytes`` (voxel bytes
    read from volumes to make windows, a distributed worker's accounting) never resets.
    The windows are keyed by their node range and the identity of ``volume.data``
    (held, so that the id cannot be reused; new data drops every window).
    """

    def __init__(self, ctx, budget_bytes, *, limits=None):
        self.ctx = ctx
        self.budget_bytes = int(budget_bytes)
        self.limits = limits
        self.windows = OrderedDict()
        self.nbytes = 0
        self.pending_bytes = 0         # released windows a queued draw may still hold
        self.read_bytes = 0
        self._data = None
        self.reset_counters()

    def reset_counters(self):
        """Start counting uploads, uploaded bytes, hits and the peak of held bytes anew."""
        self.uploads = self.uploaded_bytes = self.hits = self.finishes = 0
        self.peak_bytes = self.nbytes + self.pending_bytes

    def set_budget(self, budget_bytes):
        """A new budget; the least recently used windows go until the rest fit it."""
        self.budget_bytes = int(budget_bytes)
        self._make_room(0)

    def window(self, volume, lo, hi, *, gradient=False, filter="linear"):
        """The window of nodes ``[lo, hi]`` (with gradients if asked), uploaded on a miss.

        ``filter`` "cubic"/"bspline": a coefficient window (:func:`upload_coefficient_window`;
        ``gradient`` then widens it by the node the spline's central differences read).
        """
        if self._data is not volume.data:
            self.release()
            self._data = volume.data
        cubic = filter != "linear"
        key = (tuple(int(v) for v in lo), tuple(int(v) for v in hi)) + \
            (((filter, bool(gradient)),) if cubic else ())
        win = self.windows.get(key)
        if win is not None and (cubic or win.gradient is not None or not gradient):
            self.windows.move_to_end(key)
            self.hits += 1
            return win
        if win is not None:                      # a lit frame needs the gradients too
            self._drop(key)
        coef = coefficient_nodes(volume, *key[:2], lit=gradient) if cubic else None
        need = window_nbytes(volume, *key[:2], gradient=gradient, limits=self._limits(), coef=coef)
        if need > self.budget_bytes:
            raise InputError(f"the memory budget of {self.budget_bytes / 2**20:.2f} MiB cannot hold one "
                             f"brick window of volume {volume.name!r} ({need / 2**20:.2f} MiB, nodes "
                             f"{key[0]}..{key[1]}{' with gradients' if gradient else ''}); raise "
                             "Renderer.memory_budget_bytes or use smaller bricks (bricks=)")
        self._make_room(need)
        if cubic:
            win = upload_coefficient_window(self.ctx, volume, *key[:2], filter=filter, lit=gradient,
                                            limits=self._limits())
        else:
            win = upload_window(self.ctx, volume, *key, gradient=gradient, limits=self._limits())
        self.windows[key] = win
        self.nbytes += win.nbytes
        self.peak_bytes = max(self.peak_bytes, self.nbytes + self.pending_bytes)
        self.uploads += 1
        self.uploaded_bytes += win.data_bytes
        self.read_bytes += win.read_bytes
        return win

    def _make_room(self, need):
        """Evict least recently used windows until ``need`` more bytes fit with those pending.

        A released texture that a queued draw still samples is freed by the driver only when
        that draw is done (llvmpipe keeps it with its scene until the scene is rasterised):
        evicted bytes count as *pending* until ``ctx.finish()``, which runs whenever they
        would not leave room, or reach an eighth of the budget.
        """
        while self.nbytes + self.pending_bytes + need > self.budget_bytes:
            if self.pending_bytes and (not self.windows or self.pending_bytes >= self.budget_bytes // 8):
                self.ctx.finish()
                self.pending_bytes = 0
                self.finishes += 1
            elif self.windows:
                self._drop(next(iter(self.windows)))
            else:
                break

    def _limits(self):
        if self.limits is None:
            self.limits = GlLimits.of(self.ctx)
        return self.limits

    def _drop(self, key):
        win = self.windows.pop(key)
        self.nbytes -= win.nbytes
        self.pending_bytes += win.nbytes
        win.release()

    def release(self):
        """Free every window (the cache can be used again)."""
        for key in list(self.windows):
            self._drop(key)
        self._data = None


def window_apron(full_slab, spacing, *, jitter, slabs_per_fragment=1):
    """Window nodes per side beyond a brick: a segment's reach plus one more slab, plus one node.

    :func:`slicer.planning.brick_geometry.segment_apron` with its late cap: a plane fragment's
    segment runs at most ``slabs_per_fragment`` full slabs past its brick (one more with
    jitter); the cap's at most one more where the rasteriser drew the first plane behind
    the entry one plane late (docs/bricks.md).
    """
    return segment_apron(full_slab, spacing, slabs=slabs_per_fragment, jitter=jitter, cap_late=True)


def brick_window(grid, b, apron, shape_xyz):
    """``(lo, hi)`` nodes of brick ``b``'s window: its nodes widened by ``apron``, clamped to the volume."""
    lo = np.maximum(grid.node_lo[b] - np.asarray(apron), 0)
    hi = np.minimum(grid.node_hi[b] + np.asarray(apron), np.asarray(shape_xyz) - 1)
    return tuple(int(v) for v in lo), tuple(int(v) for v in hi)


def streaming_reason(resources, volume, sampling, *, lit):
    """Why this frame streams (a sentence), or None when it draws from one texture.

    ``sampling.streaming``: True always streams (3D slicing), False never, None when
    the volume (or, lit, its gradient texture) does not fit one texture of the
    renderer's budget, the driver's per-texture cap or ``GL_MAX_3D_TEXTURE_SIZE``.
    """
    if sampling.slicing != "3d" or sampling.streaming is False:
        return None
    if sampling.streaming:
        return "streaming=True"
    limits = resources.limits
    caps = [c for c in (resources.memory_budget_bytes, limits.max_texture_bytes) if c is not None]
    cap = min(caps)
    n = volume.shape_xyz
    pad = 2 if sampling.cubic else 0          # the coefficient texture's pad nodes
    if max(n) + pad > limits.max_3d_texture_size:
        return (f"{max(n) + pad} texels along an axis, more than GL_MAX_3D_TEXTURE_SIZE "
                f"({limits.max_3d_texture_size})")
    if sampling.cubic:      # one R32F coefficient texture with its pad nodes, no gradients
        count = math.prod(m + 2 for m in n)
        if count * 4 > cap:
            return (f"the {sampling.filter} coefficient texture ({count * 4 / 2**20:.1f} MiB) is over "
                    f"{cap / 2**20:.1f} MiB")
        return None
    count = math.prod(n)
    texel = GL_TEXEL_BYTES.get(volume.data.dtype.name, 4)
    if count * texel > cap:
        return f"the volume texture ({count * texel / 2**20:.1f} MiB) is over {cap / 2**20:.1f} MiB"
    if lit and count * GRADIENT_TEXEL_BYTES > cap:
        return (f"the gradient texture ({count * GRADIENT_TEXEL_BYTES / 2**20:.1f} MiB) is over "
                f"{cap / 2**20:.1f} MiB")
    return None


def cap_bricks(grid, view, projection, box_min, box_max):
    """Bricks with a face on a front-facing face of the box (where cap fragments can start)."""
    eye = np.asarray(view.eye, np.float64)
    direction = np.asarray(view.view_direction, np.float64)
    keep = np.zeros(grid.n, bool)
    for axis in range(3):
        for side, (bound, nodes, outward) in enumerate(((box_min, grid.node_lo, -1.0),
                                                        (box_max, grid.node_hi, 1.0))):
            plane = float(bound[axis])
            if projection == "orthographic":
                facing = outward * direction[axis] < 1e-9
            else:
                facing = outward * (eye[axis] - plane) > -1e-9 * (1.0 + abs(plane))
            if facing:
                edge = nodes[:, axis] == (0 if side == 0 else nodes[:, axis].max())
                keep |= edge
    return np.flatnonzero(keep)


def _screen_box(corners, mvp, size):
    """Pixel ``(x, y, w, h)`` covering the projected ``corners`` (box frame), or None: all."""
    clip = np.c_[corners, np.ones(len(corners))] @ np.asarray(mvp, np.float64).T
    w = clip[:, 3]
    if np.any(w <= 1e-9 * np.abs(clip[:, :3]).max(initial=1.0)):
        return None
    ndc = clip[:, :2] / w[:, None]
    px = (ndc * 0.5 + 0.5) * np.asarray(size, np.float64)
    x0, y0 = np.floor(px.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(px.max(axis=0)).astype(int) + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, size[0]), min(y1, size[1])
    return (x0, y0, max(x1 - x0, 0), max(y1 - y0, 0))


_CORNERS = np.array([[(c >> i) & 1 for i in range(3)] for c in range(8)], dtype=bool)


class StreamDraw:
    """One streamed frame's draw: planes brick by brick, then the cap per brick.

    Parameters
    ----------
    cache : WindowCache
    volume : slicer.model.volume.Volume
    bricks : slicer.planning.bricks.BrickPlan
        Its grid, the drawn bricks in drawing order and their plane vertex counts, and the
        bricks skipped as empty (never read or uploaded).
    programs : (plane program, cap program)
    frame : dict
        ``fp`` (the frame plan), ``sampling``, ``lit``, ``size`` (w, h), ``empty_t``
        (the scalar an empty brick's cap reads, or None: its cap adds nothing).
    """

    def __init__(self, cache, volume, bricks, programs, frame):
        self.cache, self.volume, self.grid = cache, volume, bricks.grid
        self.order, self.counts = np.asarray(bricks.order), np.asarray(bricks.counts)
        self.empty = np.asarray(bricks.empty, bool)
        self.programs = programs
        self.fp, self.lit, self.size = frame["fp"], frame["lit"], frame["size"]
        self.empty_t = frame["empty_t"]
        self.filter = frame["sampling"].filter
        self.apron = window_apron(self.fp.full_slab, volume.spacing, jitter=frame["sampling"].jitter,
                                  slabs_per_fragment=self.fp.slabs_per_fragment)
        self.drawn_windows = []                  # brick order of this frame's plane windows

    def _window(self, b):
        lo, hi = brick_window(self.grid, b, self.apron, self.volume.shape_xyz)
        return self.cache.window(self.volume, lo, hi, gradient=self.lit, filter=self.filter)

    def planes(self, vao, *, first, blend):
        """Draw every drawn brick's planes with its window bound (``passes.draw``'s ``planes``)."""
        for part in self.parts(math.inf):
            self.render_part(vao, first, part)

    def parts(self, per):
        """Drawn bricks grouped front to back into parts of about ``per`` vertices, for early
        ray termination's marking between parts (:mod:`slicer.gl.termination`):
        ``[(start, count, ((brick, start, count), ...))]`` (starts after the cap)."""
        parts, group, start, total = [], [], 0, 0
        for b, count in zip(self.order, self.counts):
            if count:
                group.append((int(b), start, int(count)))
                total += int(count)
            start += int(count)
            if total >= per:
                parts.append((group[0][1], total, tuple(group)))
                group, total = [], 0
        if group:
            parts.append((group[0][1], total, tuple(group)))
        return parts

    def render_part(self, vao, first, part):
        """Draw one of :meth:`parts`, each brick with its window bound."""
        for b, start, count in part[2]:
            self._window(b).use(self.programs[0])
            vao.render(moderngl.TRIANGLES, vertices=count, first=first + start)

    def cap(self, vao, *, first, count):
        """Draw the cap per brick holding a part of the box entry (``passes.draw``'s ``cap``)."""
        ctx, prog, grid = self.programs[1].ctx, self.programs[1], self.grid
        set_uniform(prog, "u_brick_counts", tuple(float(c) for c in grid.counts))
        set_uniform(prog, "u_brick_cells", float(grid.size))
        if self.fp.clipped:     # the cap lies on the region's faces, inside the box too
            bricks = np.arange(grid.n)
        else:
            bricks = cap_bricks(grid, self.fp.view, self.fp.projection, self.volume.box_min,
                                self.volume.box_max)
        # Most recently drawn windows first: the LRU still holds them.
        rank = np.full(grid.n, -1)
        rank[self.order] = np.arange(len(self.order))
        bricks = bricks[np.argsort(-rank[bricks], kind="stable")]
        for b in bricks:
            b = int(b)
            if self.empty[b] and self.empty_t is None:
                continue
            box = _screen_box(np.where(_CORNERS, grid.box_max[b], grid.box_min[b]), self.fp.mvp, self.size)
            if box is not None and (box[2] == 0 or box[3] == 0):
                continue
            ix, iy, iz = b % grid.counts[0], (b // grid.counts[0]) % grid.counts[1], \
                b // (grid.counts[0] * grid.counts[1])
            set_uniform(prog, "u_brick_index", (float(ix), float(iy), float(iz)))
            set_uniform(prog, "u_empty_t", -1.0 if not self.empty[b] else float(self.empty_t))
            if not self.empty[b]:
                self._window(b).use(prog)
            ctx.scissor = box
            vao.render(moderngl.TRIANGLES, vertices=int(count), first=int(first))
        ctx.scissor = None
