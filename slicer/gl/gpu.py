"""GPU resources: texture formats, GL limits and the one cache of a renderer's textures.

Texture formats
---------------
Every supported scalar type goes up as a single-channel texture; the fetched
value ``f`` maps back to the raw value by ``raw = k f + b`` (:func:`value_scale`,
:func:`value_offset`).  uint8 goes up as R16 UNORM of ``q * 257`` (drivers may
filter R8 at 8 bits, llvmpipe does, which terraces pre-integrated images);
int16 as R16 UNORM of ``v + 32768`` (never R16_SNORM: llvmpipe stores its
negative texels as 0); uint16 as R16; float32 as R32F.

:class:`GpuResources` owns, per renderer, the volume texture (identity-keyed
on the data array), 2D stacks, the gradient texture, the jitter noise, and
the gradient stacks (lighting with 2D slicing), and
least-recently-used caches of pre-integration tables and TF textures.  Every texture is
checked against the context's limits before it is made and against the GL error state after
(:mod:`slicer.gl.gllimits`): a texture the driver refused never reaches a frame.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict

import moderngl
import numpy as np

from preint.errors import InputError

from slicer.numeric.gradients import node_gradients
from slicer.planning.frameplan import STACK_AXES
from slicer.gl.gllimits import GlLimits, check_texture, checked

__all__ = ["GL_VALUE_SCALES", "GL_VALUE_OFFSETS", "GL_TEXEL_BYTES", "TEXTURE_DTYPES", "dtype_name",
           "value_scale", "value_offset", "texture_nbytes", "check_gl_limits", "texture_data",
           "jitter_noise", "GpuResources", "TABLE_CACHE_SIZE", "depth_texels", "back_texels", "ALPHA_MAX",
           "coefficient_shape", "coefficient_data", "next_nonzero"]

#: Factor k and offset b with raw value = k * fetched texel + b, per scalar type.
GL_VALUE_SCALES = {"uint8": 255.0, "uint16": 65535.0, "int16": 65535.0, "float32": 1.0}
GL_VALUE_OFFSETS = {"uint8": 0.0, "uint16": 0.0, "int16": -32768.0, "float32": 0.0}
#: Bytes per texel of each scalar type's texture (uint8 goes up as 16 bits).
GL_TEXEL_BYTES = {"uint8": 2, "uint16": 2, "int16": 2, "float32": 4}
#: Scalar type -> moderngl texture dtype.
TEXTURE_DTYPES = {"uint8": "nu2", "uint16": "nu2", "int16": "nu2", "float32": "f4"}
#: Table settings kept (main and back-weighted tables each), and TF textures kept.
TABLE_CACHE_SIZE = 4
TABLE_FIX = "lower table_size (--table-size) or length_samples (--length-samples)"


def dtype_name(volume):
    """``volume.data``'s scalar type name; :class:`InputError` unless a texture can hold it."""
    name = volume.data.dtype.name
    if name not in TEXTURE_DTYPES:
        raise InputError(f"volume {volume.name!r} has dtype {name}; convert it to uint8, uint16, "
                         "int16 or float32")
    return name


def value_scale(volume) -> float:
    """k such that raw value = k * fetched value + :func:`value_offset` (uint8 255, 16-bit 65535, float 1)."""
    return GL_VALUE_SCALES[dtype_name(volume)]


def value_offset(volume) -> float:
    """b such that raw value = :func:`value_scale` * fetched value + b (int16: -32768, else 0)."""
    return GL_VALUE_OFFSETS[dtype_name(volume)]


def texture_nbytes(volume) -> int:
    """Bytes of the single-channel 3D texture holding ``volume.data``."""
    return int(volume.data.size) * GL_TEXEL_BYTES[dtype_name(volume)]


def check_gl_limits(volume, *, max_3d_texture_size, memory_budget_bytes):
    """Raise :class:`InputError` unless ``volume`` fits one GL 3D texture.

    Parameters
    ----------
    volume : slicer.model.volume.Volume
    max_3d_texture_size : int
        ``GL_MAX_3D_TEXTURE_SIZE`` of the context (texels per axis).
    memory_budget_bytes : int
        The most texture memory the volume may take.

    Returns
    -------
    int
        The texture's size in bytes.

    The error names the smallest whole downsample factor that fits both limits.
    """
    nbytes = texture_nbytes(volume)
    too_big = [axis for axis, n in zip("xyz", volume.shape_xyz) if n > max_3d_texture_size]
    if not too_big and nbytes <= memory_budget_bytes:
        return nbytes
    # The smallest factor that fits, among those that leave >= 2 nodes per axis.
    texel = GL_TEXEL_BYTES[volume.data.dtype.name]
    factor = next((f for f in range(2, min(volume.shape_xyz))
                   if max(-(-n // f) for n in volume.shape_xyz) <= max_3d_texture_size
                   and math.prod(-(-n // f) for n in volume.shape_xyz) * texel <= memory_budget_bytes),
                  None)
    size = "x".join(map(str, volume.shape_xyz))
    if too_big:
        why = (f"has {max(volume.shape_xyz)} nodes along {', '.join(too_big)}, more than this GPU's "
               f"GL_MAX_3D_TEXTURE_SIZE of {max_3d_texture_size}")
    else:
        why = (f"needs {nbytes / 2**20:.1f} MiB of texture memory, more than the budget of "
               f"{memory_budget_bytes / 2**20:.1f} MiB")
    fix = (f"downsample it by {factor} (Volume.downsample({factor})) or crop it" if factor
           else "crop it; downsampling alone cannot make it fit")
    if len(volume.levels) > 1:
        fix += " (or draw a coarser pyramid level: level=K, --pyramid-level K)"
    raise InputError(f"volume {volume.name!r} ({size} {volume.data.dtype.name}) {why}; {fix}")


def _voxels(volume):
    """All of ``volume.data`` as an ndarray (a lazy volume is read here, block by block, once)."""
    return np.asarray(volume.data) if volume.lazy else volume.data


def texture_data(volume, arr=None):
    """``(contiguous array, moderngl dtype)`` to upload (see the module docstring).

    ``arr`` defaults to ``volume.data`` (a memory map is read here, once).
    """
    arr = volume.data if arr is None else arr
    name = dtype_name(volume)
    if name == "uint8":
        return np.ascontiguousarray(arr, dtype=np.uint16) * np.uint16(257), "nu2"
    if name == "int16":
        return (np.asarray(arr, dtype=np.int32) + 32768).astype(np.uint16), "nu2"
    return np.ascontiguousarray(arr), TEXTURE_DTYPES[name]


def coefficient_shape(volume):
    """``(x, y, z)`` texels of the B-spline coefficient texture: the nodes plus one pad node per side."""
    return tuple(int(n) + 2 for n in volume.shape_xyz)


def coefficient_data(volume, filter):
    """The (nz + 2, ny + 2, nx + 2) float32 texels of ``filter`` ("cubic" or "bspline"), raw units.

    "cubic": the interpolating prefilter's coefficients (:func:`slicer.numeric.prefilter.prefilter_block`
    over the whole volume, nodes -1 .. n: the mirrored pad included); "bspline": the data itself,
    mirror-padded (B-spline smoothing).  The shader maps texel 0 to node -1.
    """
    # deferred: Numba (the prefilter's kernels) loads only for a cubic frame
    from slicer.numeric.prefilter import pad_mirror, prefilter_block
    if filter == "cubic":
        return prefilter_block(volume.data, (-1, -1, -1), volume.shape_xyz)
    nz, ny, nx = volume.data.shape     # read by slices: the data may be a lazy array
    return np.ascontiguousarray(pad_mirror(np.asarray(volume.data[0:nz, 0:ny, 0:nx], dtype=np.float32)))


#: Opacity clamp of :func:`depth_texels` (optical depth at most ~16.1).
ALPHA_MAX = 1.0 - 1e-7


def depth_texels(rgba, colors=None, rows=slice(None), cols=slice(None)):
    """Texels ``(C / α, -ln(1 - α))`` of a premultiplied table ``(L, n, n, 4)``, float32.

    The shader interpolates these (optical depth is linear in a segment's
    length, and in its front and back scalars within one TF interval) and
    returns ``α = 1 - exp(-D)``, ``C = (C / α) α``.  Where ``α = 0`` the mean
    colour ``C / α`` has no value but its neighbours interpolate towards it, so
    it gets its limit: ``(c_front + c_back) / 2`` from the TF's sampled
    ``colors`` (n, 3), or without them the nearest texel along the back axis
    that has one.  ``rows``, ``cols``: the front and back entries that ``rgba``
    holds when it is a box of the table (live updates).
    """
    rgba = np.asarray(rgba, dtype=np.float64)
    alpha = rgba[..., 3]
    out = np.empty(rgba.shape, np.float32)
    k = np.where(alpha[..., None] > 0, rgba[..., :3] / np.where(alpha > 0, alpha, 1.0)[..., None], 0.0)
    empty = alpha <= 0
    if np.any(empty):
        if colors is not None:
            c = np.asarray(colors, dtype=np.float64)
            limit = 0.5 * (c[rows][:, None, :] + c[cols][None, :, :])      # [front, back]
            k = np.where(empty[..., None], limit[None], k)
        else:
            k = _nearest_fill(k, empty)
    out[..., :3] = k
    out[..., 3] = -np.log1p(-np.clip(alpha, 0.0, ALPHA_MAX))
    return out


def _nearest_fill(values, empty):
    """``values (..., m, k)`` with ``empty (..., m)`` entries replaced by the nearest full one along m."""
    m = empty.shape[-1]
    idx = np.broadcast_to(np.arange(m), empty.shape)
    before = np.maximum.accumulate(np.where(empty, -1, idx), axis=-1)
    after = np.flip(np.minimum.accumulate(np.flip(np.where(empty, m, idx), -1), axis=-1), -1)
    use_after = (before < 0) | ((after < m) & (after - idx < idx - before))
    src = np.where(use_after, after, before)
    src = np.where((src < 0) | (src >= m), idx, src)           # a row with nothing stays 0
    return np.take_along_axis(values, src[..., None], axis=-2)


def back_texels(back, rgba, main_texels):
    """Texels of a back-weighted table: ``(C_back, W_back) / α`` of the main table ``rgba``.

    Where ``α = 0`` their limit as extinction goes to 0: half of the main entry
    (``C / α / 2``, ``1 / 2``).
    """
    back = np.asarray(back, dtype=np.float64)
    alpha = np.asarray(rgba, dtype=np.float64)[..., 3:4]
    # Written in place (a 256² x 32 table's temporaries took 0.75 s; this 0.16 s, same bits).
    out = np.empty(back.shape, dtype=np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):    # the masked entries are filled below
        np.divide(back, alpha, out=out, where=alpha > 0)
    empty = alpha[..., 0] <= 0
    out[..., :3][empty] = 0.5 * np.asarray(main_texels)[..., :3][empty]
    out[..., 3][empty] = 0.5
    return out


def next_nonzero(extinction):
    """``(n,)`` float32: for each sample ``i`` the first ``k >= i`` with ``extinction[k] > 0`` (n: none).

    The node split's shader skips a piece whose scalar stays in a run of zero extinction
    (``piece_empty`` in ``slab.glsl``): its table entry is exactly alpha = 0.
    """
    nonzero = np.asarray(extinction, dtype=np.float64) > 0
    n = nonzero.shape[0]
    idx = np.where(nonzero, np.arange(n), n)
    return np.ascontiguousarray(np.minimum.accumulate(idx[::-1])[::-1], dtype=np.float32)


def jitter_noise(seed, size=64):
    """``(size, size)`` float32 jitter offsets in [0, 1) from ``numpy.random.default_rng(seed)``."""
    return np.random.default_rng(seed).random((size, size), dtype=np.float32)


def linear_clamped(tex):
    """Trilinear filtering, clamped to the edge (every data texture)."""
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = False
    if hasattr(tex, "repeat_z"):
        tex.repeat_z = False


def bake_texels(tf, size, method, lengths, *, lit):
    """``(rgba, texels, back_rgba, back texels, bake_ms)`` of a TF's tables at ``lengths``.

    ``texels``: :func:`depth_texels` of the main table; lit: the back-weighted table and its
    :func:`back_texels` from one :func:`preint.table.bake_lit_arrays` call (else None, None).
    ``bake_ms`` times the TF sampling and the bake.
    """
    t0 = time.perf_counter()
    colors, extinction = tf.sample(size)
    from preint.table import bake_arrays, bake_lit_arrays    # deferred: Numba, on the first bake
    back_rgba = None
    if lit:
        rgba, back_rgba = bake_lit_arrays(colors, extinction, lengths=lengths)
    if not lit or method != "exact":    # the main table of bake_lit_arrays is the exact one
        rgba = bake_arrays(colors, extinction, lengths=lengths, method=method)
    bake_ms = 1e3 * (time.perf_counter() - t0)
    texels = depth_texels(rgba, colors)
    back = back_texels(back_rgba, rgba, texels) if lit else None
    return rgba, texels, back_rgba, back, bake_ms


class GpuResources:
    """One renderer's textures, created on first use and kept between frames.

    The volume, its stacks and its gradient are keyed by the identity of
    ``volume.data`` (modify data in place and it is not re-uploaded); tables
    and TF textures by content (TF digest, size, lengths, method) in LRU caches.
    """

    def __init__(self, ctx, *, memory_budget_bytes=2 ** 31, live_tables=False):
        self.ctx = ctx
        self.memory_budget_bytes = memory_budget_bytes
        self.live_tables = bool(live_tables)
        self.live = None               # the live exact table (see live_baked_tables)
        self.volume_data = None        # strong ref: its id cannot be reused while cached
        self.volume_tex = None
        self.gradient_tex = None
        self.coef = None               # (filter, texture, host coefficients) of the volume
        self.stacks = {}
        self.gradient_stacks = {}
        self.tables = OrderedDict()
        self.full_tables = OrderedDict()   # 2D full-slab tables (full_slab_tables)
        self.tf_textures = OrderedDict()
        self.run_textures = OrderedDict()
        self.noise = None              # (seed, texture)
        self._limits = None

    @property
    def limits(self) -> GlLimits:
        """The context's allocation limits (:class:`slicer.gl.gllimits.GlLimits`), read once."""
        if self._limits is None:
            self._limits = GlLimits.of(self.ctx)
        return self._limits

    @limits.setter
    def limits(self, value):
        self._limits = value

    def _texture_budget(self):
        cap = self.limits.max_texture_bytes
        return self.memory_budget_bytes if cap is None else min(cap, self.memory_budget_bytes)

    def release(self):
        """Free every texture held; the cache can be used again afterwards."""
        objs = [entry[0] for entry in self.tables.values()] + list(self.tf_textures.values()) + \
            [tex for pair in self.full_tables.values() for tex in pair] + \
            list(self.run_textures.values()) + \
            list(self.stacks.values()) + list(self.gradient_stacks.values()) + \
            [self.volume_tex, self.gradient_tex] + \
            ([self.coef[1]] if self.coef is not None else []) + \
            ([self.noise[1]] if self.noise is not None else [])
        if self.live is not None:
            objs += [self.live["main"], self.live["back"]]
        for obj in objs:
            if obj is not None:
                obj.release()
        self.live = None
        self.tables.clear(), self.tf_textures.clear(), self.stacks.clear(), self.gradient_stacks.clear()
        self.full_tables.clear()
        self.run_textures.clear()
        self.volume_tex = self.volume_data = self.gradient_tex = self.noise = self.coef = None

    # -- the volume -----------------------------------------------------------------
    def _same_volume(self, volume):
        if self.volume_data is not volume.data:
            for tex in [self.volume_tex, self.gradient_tex, *self.stacks.values(),
                        *self.gradient_stacks.values(), self.coef and self.coef[1]]:
                if tex is not None:
                    tex.release()
            self.volume_tex, self.gradient_tex, self.stacks, self.gradient_stacks = None, None, {}, {}
            self.coef = None
            self.volume_data = volume.data

    def check_limits(self, volume, *, stack=False):
        # A 2D stack is bound by the 2D and layer limits (checked in stack_texture), not the 3D one.
        size = max(volume.shape_xyz) if stack else self.limits.max_3d_texture_size
        check_gl_limits(volume, max_3d_texture_size=size, memory_budget_bytes=self._texture_budget())

    def volume_texture(self, volume):
        """The volume as a filtered 3D texture (cached)."""
        self._same_volume(volume)
        if self.volume_tex is None:
            self.check_limits(volume)
            data, dtype = texture_data(volume)
            tex = checked(self.ctx, f"the texture of volume {volume.name!r}",
                          lambda: self.ctx.texture3d(volume.shape_xyz, 1, data, dtype=dtype, alignment=1))
            linear_clamped(tex)
            self.volume_tex = tex
        return self.volume_tex

    def coefficient_texture(self, volume, filter):
        """``(texture, coefficients)``: the R32F B-spline coefficients of ``filter`` (cached).

        Counted in the memory budget: 4 bytes per texel of :func:`coefficient_shape` (the
        volume's own texture is not made for a cubic frame, nor the gradient texture: the
        shader differentiates the spline).  The host copy (nodes only, no pad) feeds the
        bricks' skipping ranges.
        """
        self._same_volume(volume)
        if self.coef is None or self.coef[0] != filter:
            if self.coef is not None:
                self.coef[1].release()
                self.coef = None
            shape = coefficient_shape(volume)
            check_texture(f"the {filter} B-spline coefficient texture of volume {volume.name!r} "
                          "(R32F, 4 bytes per node plus a pad node per side)", shape, 4, kind="3d",
                          limits=self.limits, budget_bytes=self._texture_budget(),
                          fix="downsample the volume (Volume.downsample), crop it or use "
                              "filter='linear' (--filter linear)")
            data = coefficient_data(volume, filter)
            tex = checked(self.ctx, f"the coefficient texture of volume {volume.name!r}",
                          lambda: self.ctx.texture3d(shape, 1, data, dtype="f4", alignment=1))
            linear_clamped(tex)
            self.coef = (filter, tex, data[1:-1, 1:-1, 1:-1])
        return self.coef[1], self.coef[2]

    def stack_texture(self, volume, axis):
        """The volume as a 2D texture array of layers perpendicular to ``axis`` (cached)."""
        self._same_volume(volume)
        tex = self.stacks.get(axis)
        if tex is None:
            self.check_limits(volume, stack=True)
            col, row = STACK_AXES[axis]
            shape = volume.shape_xyz
            size = (shape[col], shape[row], shape[axis])
            check_texture(f"the 2D stack along {'xyz'[axis]} of volume {volume.name!r}", size,
                          GL_TEXEL_BYTES[dtype_name(volume)], kind="array", limits=self.limits,
                          budget_bytes=self.memory_budget_bytes,
                          fix="downsample it (Volume.downsample), crop it or use slicing='3d'")
            zyx = {0: 2, 1: 1, 2: 0}       # data[z, y, x] -> [layer, row, column]
            arr, dtype = texture_data(volume, _voxels(volume).transpose(zyx[axis], zyx[row], zyx[col]))
            arr = np.ascontiguousarray(arr)
            tex = checked(self.ctx, f"the 2D stack of volume {volume.name!r}",
                          lambda: self.ctx.texture_array(size, 1, arr, dtype=dtype, alignment=1))
            linear_clamped(tex)
            self.stacks[axis] = tex
        return tex

    def gradient_texture(self, volume):
        """RGB32F node gradients (slicer.numeric.gradients) in the box frame, cached with the volume."""
        self._same_volume(volume)
        if self.gradient_tex is None:
            check_texture(f"the gradient texture of shading volume {volume.name!r} (RGB32F, 12 bytes "
                          "per voxel)",
                          volume.shape_xyz, 12, kind="3d", limits=self.limits,
                          budget_bytes=self.memory_budget_bytes,
                          fix="downsample the volume (Volume.downsample) or render without lighting "
                              "(no --shading)")
            grad = np.ascontiguousarray(node_gradients(_voxels(volume), volume.spacing))
            tex = checked(self.ctx, f"the gradient texture of volume {volume.name!r}",
                          lambda: self.ctx.texture3d(volume.shape_xyz, 3, grad, dtype="f4"))
            linear_clamped(tex)
            self.gradient_tex = tex
        return self.gradient_tex

    def gradient_stack(self, volume, axis):
        """RGB32F node gradients as a 2D texture array laid out like :meth:`stack_texture` (cached).

        The texels are those of :meth:`gradient_texture` (box frame x, y, z, raw units per
        world unit), only in the stack's (column, row, layer) order, so that the shader's
        two-layer interpolation gives the same trilinear gradient as the 3D texture.  One
        per stack axis, like the volume's stacks; each is checked against the memory budget.
        """
        self._same_volume(volume)
        tex = self.gradient_stacks.get(axis)
        if tex is None:
            col, row = STACK_AXES[axis]
            shape = volume.shape_xyz
            size = (shape[col], shape[row], shape[axis])
            check_texture(f"the gradient stack along {'xyz'[axis]} of shading volume {volume.name!r} "
                          "(RGB32F, 12 bytes per voxel)", size, 12, kind="array", limits=self.limits,
                          budget_bytes=self.memory_budget_bytes,
                          fix="downsample the volume (Volume.downsample), use slicing='3d' or render "
                              "without lighting (no --shading)")
            zyx = {0: 2, 1: 1, 2: 0}       # data[z, y, x] -> [layer, row, column]
            grad = node_gradients(volume.data, volume.spacing)
            grad = np.ascontiguousarray(grad.transpose(zyx[axis], zyx[row], zyx[col], 3))
            tex = checked(self.ctx, f"the gradient stack of volume {volume.name!r}",
                          lambda: self.ctx.texture_array(size, 3, grad, dtype="f4"))
            linear_clamped(tex)
            self.gradient_stacks[axis] = tex
        return tex

    def noise_texture(self, seed):
        """The jitter offsets: (64, 64) R32F uniform in [0, 1) from ``default_rng(seed)``, tiled."""
        if self.noise is None or self.noise[0] != seed:
            if self.noise is not None:
                self.noise[1].release()
            noise = jitter_noise(seed)
            tex = checked(self.ctx, "the jitter noise texture",
                          lambda: self.ctx.texture(noise.shape[::-1], 1, noise, dtype="f4"))
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.noise = (seed, tex)
        return self.noise[1]

    # -- tables and TFs -------------------------------------------------------------
    def cached_table(self, key):
        """``(texture, lengths, keep)`` of a cached table (now most recent), or None."""
        cached = self.tables.get(key)
        if cached is not None:
            self.tables.move_to_end(key)
        return cached

    def cache_table(self, key, rgba, lengths, keep=None, *, texels=None):
        """Upload an (L, n, n, 4) table as a filtered 3D texture and cache it (oldest out).

        The texels are ``texels`` or else :func:`depth_texels` of ``rgba``.  Main and
        back-weighted tables share the cache, which keeps room for both of
        ``TABLE_CACHE_SIZE`` settings; ``keep`` is held with the entry (a given table).
        """
        n_l, n, _, _ = rgba.shape
        self.check_table_size(n, n_l)
        texels = depth_texels(rgba) if texels is None else texels
        tex = checked(self.ctx, f"the {n}x{n} x {n_l} lengths pre-integration table",
                      lambda: self.ctx.texture3d((n, n, n_l), 4, texels, dtype="f4"))
        linear_clamped(tex)
        cached = (tex, lengths, keep)
        self.tables[key] = cached
        while len(self.tables) > 2 * TABLE_CACHE_SIZE:
            self.tables.popitem(last=False)[1][0].release()
        return cached

    def check_table_size(self, size, n_lengths):
        """Raise :class:`InputError` unless an (n, n, L) RGBA32F table texture fits (before baking)."""
        check_texture(f"the pre-integration table ({size}x{size} TF samples x {n_lengths} lengths, "
                      "RGBA32F)", (size, size, n_lengths), 16, kind="3d", limits=self.limits,
                      budget_bytes=None, fix=TABLE_FIX)

    def check_tf_size(self, size):
        """Raise :class:`InputError` unless the Riemann TF texture of ``size`` samples fits."""
        check_texture(f"the Riemann TF texture ({size} samples, RGBA32F)", (size, 1), 16, kind="2d",
                      limits=self.limits, budget_bytes=None,
                      fix="lower table_size (--table-size), the TF samples of the texture")

    def baked_tables(self, tf, size, method, lengths, *, lit):
        """``((main, back or None), bake_ms or None)``: the renderer's tables for a TF, baked once.

        A lit frame gets both tables from one :func:`preint.table.bake_lit_arrays` call.
        With ``live_tables`` an exact table is kept up to date in place instead
        (:meth:`live_baked_tables`).
        """
        if self.live_tables and method == "exact":
            return self.live_baked_tables(tf, size, lengths, lit=lit)
        key = ("baked", tf.digest(), size, method, len(lengths), float(lengths[-1]))
        back_key = ("back",) + key[1:] if lit else None
        main = self.cached_table(key)
        back = self.cached_table(back_key) if lit else None
        if main is not None and (back is not None or not lit):
            return (main[0], None if back is None else back[0]), None
        self.check_table_size(size, len(lengths))
        rgba, main_texels, back_rgba, back, bake_ms = bake_texels(tf, size, method, lengths, lit=lit)
        if main is None or lit:
            if main is not None:
                self.tables.pop(key)[0].release()
            main = self.cache_table(key, rgba, lengths, texels=main_texels)
        if lit:
            back = self.cache_table(back_key, back_rgba, lengths, texels=back)
        return (main[0], None if back is None else back[0]), bake_ms

    def full_slab_tables(self, tf, size, method, length, *, lit):
        """``((main, back or None), bake_ms or None)``: 2D tables baked at the one full-slab length.

        An orthographic frame's full slabs all have one length (``FramePlan.full_slab_length``):
        they read these (n, n) textures, one bilinear fetch, instead of the 3D table's
        trilinear one (``TABLE_2D_FULL`` in ``shaders/slab/table.glsl``).  The entries are a
        cold bake at ``length`` rounded to float32 (the key), so orbiting re-bakes only when
        that length changes.  Same texels as the 3D table's (:func:`depth_texels`,
        :func:`back_texels`); LRU cached like the 3D tables (main and back each).
        """
        length = float(np.float32(length))
        key = ("full", tf.digest(), size, method, length, bool(lit))
        cached = self.full_tables.get(key)
        if cached is not None:
            self.full_tables.move_to_end(key)
            return cached, None
        self.check_table_size(size, 1)
        t0 = time.perf_counter()
        _, main_texels, _, back, _ = bake_texels(tf, size, method, [length], lit=lit)
        pair = (self._full_texture(main_texels[0]), self._full_texture(back[0]) if lit else None)
        self.full_tables[key] = pair
        while len(self.full_tables) > TABLE_CACHE_SIZE:
            for tex in self.full_tables.popitem(last=False)[1]:
                if tex is not None:
                    tex.release()
        return pair, 1e3 * (time.perf_counter() - t0)

    def _full_texture(self, texels):
        n = texels.shape[0]
        tex = checked(self.ctx, f"the {n}x{n} full-slab pre-integration table",
                      lambda: self.ctx.texture((n, n), 4, np.ascontiguousarray(texels), dtype="f4"))
        linear_clamped(tex)
        return tex

    def tf_texture(self, tf, size):
        """An (n, 1) RGBA32F texture of the TF's (colour, extinction) samples (LRU cached)."""
        key = (tf.digest(), size)
        tex = self.tf_textures.get(key)
        if tex is None:
            self.check_tf_size(size)
            colors, extinction = tf.sample(size)
            texels = np.empty((size, 4), dtype=np.float32)
            texels[:, :3], texels[:, 3] = colors, extinction
            tex = checked(self.ctx, f"the {size}-sample TF texture",
                          lambda: self.ctx.texture((size, 1), 4, texels, dtype="f4"))
            linear_clamped(tex)
            self.tf_textures[key] = tex
            while len(self.tf_textures) > TABLE_CACHE_SIZE:
                self.tf_textures.popitem(last=False)[1].release()
        else:
            self.tf_textures.move_to_end(key)  # least recently used goes first, as for tables
        return tex

    def runs_texture(self, key, extinction):
        """An (n, 1) R32F texture of :func:`next_nonzero` of ``extinction`` (LRU cached by ``key``)."""
        tex = self.run_textures.get(key)
        if tex is None:
            texels = next_nonzero(extinction)
            tex = checked(self.ctx, f"the {len(texels)}-sample extinction-run texture",
                          lambda: self.ctx.texture((len(texels), 1), 1, texels, dtype="f4"))
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.run_textures[key] = tex
            while len(self.run_textures) > TABLE_CACHE_SIZE:
                self.run_textures.popitem(last=False)[1].release()
        else:
            self.run_textures.move_to_end(key)
        return tex

    # -- live tables ----------------------------------------------------------------
    def live_baked_tables(self, tf, size, lengths, *, lit):
        """``((main, back or None), bake_ms or None)`` from the one live table, updated in place.

        A new TF with the same table settings recomputes only the entries its changed
        samples reach (:class:`preint.rebake.LiveTable`) and uploads only those boxes;
        other settings bake anew.  ``self.live["update"]`` says what the last call did.
        """
        from preint.rebake import LiveTable      # deferred: Numba, for live tables only
        settings = (size, len(lengths), float(lengths[0]), float(lengths[-1]), bool(lit))
        live, digest = self.live, tf.digest()
        if live is not None and live["settings"] == settings and live["digest"] == digest:
            return (live["main"], live["back"]), None
        colors, extinction = tf.sample(size)
        t0 = time.perf_counter()
        if live is None or live["settings"] != settings:
            self._drop_live()
            table = LiveTable(colors, extinction, lengths=lengths, lit=lit)
            main_texels = depth_texels(table.rgba, colors)
            textures = [self._table_texture(main_texels)]
            if lit:
                textures.append(self._table_texture(back_texels(table.back, table.rgba, main_texels)))
            live = self.live = {"settings": settings, "table": table, "main": textures[0],
                                "back": textures[1] if lit else None}
        else:
            table = live["table"]
            update = table.update(colors, extinction)
            if update.lo is not None:
                self._write_boxes(live, update, colors)
        live["digest"], live["update"] = digest, table.last
        return (live["main"], live["back"]), 1e3 * (time.perf_counter() - t0)

    def _table_texture(self, rgba):
        n_l, n, _, _ = rgba.shape
        tex = self.ctx.texture3d((n, n, n_l), 4, rgba, dtype="f4")
        linear_clamped(tex)
        return tex

    def _write_boxes(self, live, update, colors):
        """Upload the changed boxes as texels (:func:`depth_texels`, :func:`back_texels`)."""
        from preint.rebake import changed_boxes      # deferred: Numba, for live tables only
        table = live["table"]
        n_l, n = table.rgba.shape[:2]
        for rows, cols in changed_boxes(update.lo, update.hi, n):
            viewport = (cols.start, rows.start, 0, cols.stop - cols.start, rows.stop - rows.start, n_l)
            main = table.rgba[:, rows, cols]
            texels = depth_texels(main, colors, rows, cols)
            live["main"].write(np.ascontiguousarray(texels), viewport=viewport)
            if table.back is not None:
                back = back_texels(table.back[:, rows, cols], main, texels)
                live["back"].write(np.ascontiguousarray(back), viewport=viewport)

    def _drop_live(self):
        if self.live is not None:
            for tex in (self.live["main"], self.live["back"]):
                if tex is not None:
                    tex.release()
        self.live = None
