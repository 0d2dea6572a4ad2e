"""GPU texture-slicing renderer: pre-integrated or Riemann slabs, six compositing modes.

What a frame computes (docs/conventions.md, "What a render computes"): for each
pixel the emission-absorption integral over its ray's piece inside the volume's
box.  Geometry:

* **Planes.**  3D slicing ("3d"): ``slices`` planes perpendicular to the view
  direction at depths ``d_k = d_min + (k + 1/2) Δ``, ``Δ = (d_max - d_min)/slices``
  over the box's 8 corners (half offsets keep planes off the box's faces).  2D stacks ("2d"): planes perpendicular to the volume axis most
  parallel to the view direction (to the box centre in perspective) at
  ``d_k = d_min + k Δ``, ``k = 1 .. slices-1`` (the cap covers the front face); by default at the data slices
  (``slices = n_axis - 1``), otherwise equally spaced with the two adjacent
  layers interpolated.
* **Segments.**  A plane fragment at ``p`` integrates from ``p`` along its
  pixel ray to the next plane (``ℓ = Δ / cos``), clipped at the box exit.  A
  *cap* (the box's front faces) integrates from the ray's entry to the first
  plane behind it.  Every pixel therefore integrates exactly ``[entry, exit]``
  at any slice count.
* **Lengths.**  Pre-integration uses a 3D table over ``L = length_samples``
  lengths ``linspace(ℓmax/L, ℓmax, L)`` where ``ℓmax`` bounds this frame's
  segments.  Orthographic 3D slicing: ``ℓmax = Δ`` exactly, so every full slab
  hits the last node (exact).  Otherwise (perspective, 2D stacks, or a box thinner
  than ``Δ`` along the rays) ``ℓmax = min(Δ / min cos, longest chord)`` rounded up
  to a ``2^(1/8)`` grid so that nearby views share a cached table.  Between nodes
  the table is interpolated in optical depth ``-ln(1 - α)`` and mean colour
  ``C / α`` (the optical depth of a linear-scalar segment is exactly linear in
  its length); below the first node the optical depth is scaled by
  ``ℓ / lengths[0]`` (exact in α, first order in colour).
* **Node-plane split** (``Sampling(split="nodes")``; the default "auto" is "none" today, cheaper per
  error on llvmpipe in most scenarios, docs/fidelity.md): each segment is cut where its ray crosses a node plane
  (an integer voxel coordinate on some axis, box frame: where the trilinear
  scalar has a kink) and at ``ℓmax``; each piece is looked up with the table's
  length axis and the pieces are composited "over" (``integrate_pieces`` in
  the shader); pieces whose scalar stays in zero extinction skip the table
  (exact).  ``split="none"``: one linear segment per slab.  A given 2D
  table (one length) turns the split off.
* **rate** (no ``slices``): 3D slicing uses the fixed spacing
  ``Δ = min(spacing) / rate`` and ``ceil(depth / Δ)`` planes centred in the
  depth range, so rotating keeps ``Δ`` and the table; ``slices=N`` divides the
  depth into exactly N slabs.
* **Riemann** classifies the front point only, with opacity corrected for the
  segment length: ``α = 1 - exp(-τ ℓ)``, colour ``c α``; same slabs and cap.

Where things live: the options (:mod:`slicer.model.options`), the GL-free plan of a frame
(:mod:`slicer.planning.frameplan`: planes, segments, lengths, projection, all in the volume's box
frame, so oriented volumes need nothing else), textures and caches (:mod:`slicer.gl.gpu`),
shader variants, uniforms and blending (:mod:`slicer.gl.passes`), the shader
(``shaders/slab.glsl``, whose ``segment_cut`` is the one place a segment's start, end and
pieces are decided).  This module ties them together per frame.

Two passes per frame: the planes (one draw, sorted), writing colour and, into an
index target, the nearest plane drawn at each pixel; then the cap, which reads
that index so that its segment ends exactly where the rasterised planes begin
(no tolerance: nothing skipped or counted twice where a pixel centre lies on a
polygon's edge).

Compositing: "over" draws the planes back to front with ``(ONE,
ONE_MINUS_SRC_ALPHA)``, "under" front to back with ``(ONE_MINUS_DST_ALPHA, ONE)``;
the cap, the nearest segment, goes last with "over" blending in both; both return
premultiplied RGBA.  "mip"/"minip" return the max/min of the normalised scalar
``t`` over every segment's two ends as grey, ``α = 1`` where the box covers the
pixel.  "xray" returns the length-weighted mean of ``t`` along the ray inside
the box (segments integrated by the trapezoid rule, exact for the linear
scalar of a segment) as grey, ``α = 1`` where covered.  "iso" returns the
shaded surfaces of ``Classification.iso`` as premultiplied RGBA: a segment
whose end scalars bracket an iso value has a hit at the linearly interpolated
position, shaded there; a segment's hits are composited front to back, the
segments back to front with "over" (docs/isosurfaces.md).
"""
from __future__ import annotations

import dataclasses
import functools
import threading
import time
import weakref

import moderngl
import numpy as np

from preint.errors import InputError

from slicer.planning.adaptive import adaptive_lengths
from slicer.planning.blocks import plan_block
from slicer.gl.boundskip import BoundSkipper
from slicer.planning.bricks import DEFAULT_BRICK, BrickCache, plan_bricks
from slicer.gl.context import create_context
from slicer.gl.termination import Terminator, chunk_vertices, chunks
from slicer.model.camera import Camera
from slicer.model.frame import Frame, FrameInfo, LightingInfo, StreamInfo, TableInfo
from slicer.model.lighting import Lighting, density_tf
from slicer.model.volume import Volume
from slicer.gl.glsl import compile_program, program_sources
from slicer.gl.gllimits import check_image, checked, collect
from slicer.gl.gpu import GpuResources, coefficient_shape, value_offset, value_scale
from slicer.planning.lod import level_volume
from slicer.model.options import (COMPOSITING, METHODS, SLICINGS, TABLE_METHODS, Classification, Sampling,
                      check_compatible, choice, split_options)
from slicer.gl.passes import SAMPLER_UNITS, blend, draw, finish, full_slab_table, set_uniform, shader_defines
from slicer.planning.frameplan import (longest_chord, plan as plan_frame, resolve_options, resolve_sampling,
                                       table_lengths)
from slicer.gl.streaming import (GRADIENT_TEXEL_BYTES, MAX_STREAM_BRICKS, CoefficientArray, StreamDraw,
                        WindowCache, streaming_reason, window_apron)

__all__ = ["Renderer", "render", "METHODS", "SLICINGS", "COMPOSITING", "TARGET_FORMATS",
           "TABLE_METHODS"]

TARGET_FORMATS = ("f4", "f2")
#: What a block render reads (Renderer.render(block_texture=...)).
BLOCK_TEXTURES = ("window", "volume")
# Length axis description reported in FrameInfo.table and documented above.
_LENGTH_NOTE = ("3D table, length axis L = {L} nodes linspace(lmax/L, lmax); interpolated in "
                "optical depth and mean colour, optical depth scaled below lengths[0]; {exact}")


class Renderer:
    """Texture-slicing volume renderer owning its GL resources across frames.

    Parameters
    ----------
    ctx : moderngl.Context, optional
        The context to draw with; by default a headless one from
        :func:`slicer.gl.context.create_context` (released with the renderer).
    target_format : {"f4", "f2"}
        Render target RGBA32F (default) or RGBA16F.  Float targets keep
        hundreds of slices from banding.
    fragment_main : str, optional
        GLSL replacing the ``main()`` of ``shaders/slab.glsl``'s fragment
        shader (instruments such as the fill-rate ceiling of
        ``benchmarks/bench_render.py``); the rest of the shader (uniforms,
        ``value_at``, ``segment_cut``...) stays, for every mode.  None: the shader's own, or
        the compositing mode's (:attr:`slicer.model.compositing.Mode.fragment_main`).
    live_tables : bool
        Keep one exact table in step with an edited TF (viewers): a new TF
        recomputes and uploads only the entries its changed samples reach
        (:class:`preint.rebake.LiveTable`, the same numbers as a fresh bake),
        at the cost of keeping the table's elementary segments in memory
        (``64 L n²`` bytes unlit, twice that lit: 134/268 MiB at 256² x 32).
    count_fragments : bool
        Count the fragments each frame shades (a samples-passed occlusion query around
        both passes, ``FrameInfo.fragments``; benchmarks).  Read it from the frame: the
        renderer makes its context current only during ``render``, so a caller's own
        query around ``render()`` ends with no context current and reads 0.
    full_slab_table : bool
        Orthographic pre-integrated frames read their full slabs from a 2D table baked at
        the frame's one full-slab length (one bilinear fetch; exact), cut segments from the
        3D table (:func:`slicer.gl.passes.full_slab_table`).  Off by default: the choice is
        per segment and llvmpipe runs both sides of it, 1.2x the frame time of the 3D table
        alone (``benchmarks/bench_full_slab_table.py``).

    Notes
    -----
    Programs, the vertex buffer and the textures (:class:`slicer.gl.gpu.GpuResources`:
    the volume per data array, identity-checked, 2D stacks, TF textures, up to
    four baked table settings) are cached between frames.  Release with
    :meth:`release` or use the renderer as a context manager.

    A renderer dropped without :meth:`release` leaks nothing: its context runs
    moderngl's ``gc_mode="context_gc"`` (set here on a context whose mode is None), so
    dropped GL objects are queued and freed at the next frame start, with the context
    current; a context the renderer made is released when it is collected on its own
    thread.  A GL context belongs to the thread that made it: use one Renderer per
    thread (another thread's call is an :class:`InputError`).
    """

    def __init__(self, *, ctx=None, target_format="f4", fragment_main=None, live_tables=False,
                 count_fragments=False, full_slab_table=False):
        choice(target_format, TARGET_FORMATS, "target_format")
        self.count_fragments = bool(count_fragments)
        self.full_slab_table = bool(full_slab_table)
        self._owns_ctx = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self._thread = threading.get_ident()
        if self.ctx.gc_mode is None:
            self.ctx.gc_mode = "context_gc"
        _collect_dropped()
        self._finalizer = (weakref.finalize(self, _drop_context, self.ctx, self._thread)
                           if self._owns_ctx else None)
        self.target_format = target_format
        self.fragment_main = fragment_main
        self.resources = GpuResources(self.ctx, live_tables=live_tables)
        self.last_info = None
        self._programs = {}
        self._mains = {}               # the fragment main() each program was compiled with
        self._fbo = None
        self._vbo = None
        self._vaos = {}
        self._bricks = BrickCache()
        self._windows = None           # slicer.gl.streaming.WindowCache: streamed bricks, block windows
        self._stream = None            # this frame's StreamDraw, or None
        self._lazy_coef = None         # CoefficientArray: cubic brick ranges of windowed frames
        self._terminator = None
        self._bound_skipper = None
        self._steps_texture = None     # adaptive frames: per-brick slab multiples (u_brick_steps)
        self._released = False

    @property
    def programs(self):
        """The compiled programs by their ``#define`` tuple (a copy; kept between frames)."""
        return dict(self._programs)

    @property
    def vertex_buffer(self):
        """The proxy-geometry buffer (grown, never shrunk, between frames), or None."""
        return self._vbo

    @property
    def memory_budget_bytes(self):
        """The most texture memory one volume (or its gradient) may take (bytes, default 2 GiB).

        A volume over it streams (``Sampling(streaming=None)``, :mod:`slicer.gl.streaming`):
        its brick windows are then held in an LRU cache of at most this many bytes.
        """
        return self.resources.memory_budget_bytes

    @memory_budget_bytes.setter
    def memory_budget_bytes(self, value):
        self.resources.memory_budget_bytes = value

    # -- lifetime ----------------------------------------------------------------
    def release(self):
        """Free every GL object (and the context if the renderer made it); idempotent."""
        if self._released:
            return
        self._check_thread("release")
        with self.ctx:          # this context current, whatever was made since (see render)
            self._release_objects()
        if self._owns_ctx:
            self._finalizer.detach()
            self.ctx.release()
        self._released = True

    def _release_objects(self):
        if self._fbo is not None and not self._owns_ctx:
            # moderngl re-binds the last used framebuffer after creating one, which fails
            # if that one was deleted: leave the shared context on the default framebuffer.
            self.ctx.detect_framebuffer(0).use()
            _release_targets(self._fbo)
        for obj in list(self._programs.values()) + list(self._vaos.values()) + [self._vbo]:
            if obj is not None:
                obj.release()
        self.resources.release()
        if self._windows is not None:
            self._windows.release()
            self._windows = None
        for helper in (self._terminator, self._bound_skipper, self._steps_texture):
            if helper is not None:
                helper.release()
        self._terminator = self._bound_skipper = self._steps_texture = None
        self._programs.clear(), self._mains.clear(), self._vaos.clear()
        self._fbo = self._vbo = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    # -- frame -------------------------------------------------------------------
    def render(self, volume, camera, classification, sampling=Sampling(), *, read=True,
               block=None, block_texture="window", brick_steps=None, **keywords) -> Frame:
        """Render one frame.

        Parameters
        ----------
        volume : slicer.model.volume.Volume
            Oriented volumes (``volume.affine``) are drawn where they lie in the world.
        camera : slicer.model.camera.Camera
            Image size, view and projection; the eye may be inside the box (drawing
            starts at the near plane, :func:`slicer.planning.clipping.near_depth` in front of it).
        classification : slicer.model.options.Classification
            TF or table, table settings, scalar range, density, lighting.  A
            transfer function (or None) stands for ``Classification(tf=...)``.
        sampling : slicer.model.options.Sampling
            Method, slicing, compositing, slices/rate, jitter.
        keywords
            Refused with a message naming :func:`slicer.render`, the keyword form.
        read : bool
            Read the image back into ``Frame.image`` (False: leave it in
            ``Frame.texture`` only, for display without a read-back; the
            texture holds the raw target, which is the image for "over"/"under").
        block : slicer.planning.blocks.Block or (b_lo, b_hi), optional
            Render only the bricks ``b_lo .. b_hi`` (x, y, z, inclusive; needs
            ``sampling.bricks``) and their part of the cap: ``Frame.image`` is the
            raw float target, for :func:`slicer.planning.blocks.composite` (:mod:`slicer.planning.blocks`).
        block_texture : {"window", "volume"}
            A block reads a window texture of its nodes plus apron, or the whole
            volume's (bit-identical texture coordinates; see :mod:`slicer.planning.blocks`).
        brick_steps : (B,) int, optional
            An adaptive frame (``sampling.adaptive``): each brick's slab multiple (powers of
            two up to ``adaptive_max``; brick ``b = ix + nx (iy + ny iz)``) in place of the
            spacing rule, for tests and experiments (:mod:`slicer.planning.adaptive`).

        Returns
        -------
        Frame
            ``image``: (H, W, 4) float32 premultiplied RGBA over transparent black,
            row 0 at the top; ``info``: :class:`slicer.model.frame.FrameInfo`.
        """
        self._check_call(keywords)
        check_scene(volume, camera)
        if not isinstance(classification, Classification):
            classification = Classification(tf=classification)
        if not isinstance(sampling, Sampling):
            raise InputError(f"sampling must be a slicer.Sampling, got {type(sampling).__name__}")
        volume, level = level_volume(volume, camera, sampling.level)    # slicer.planning.lod
        # Make this renderer's context current for the frame: another context made in
        # this thread since (a CLI call, slicer.render) would otherwise get the calls.
        with self.ctx:
            collect(self.ctx)       # GL objects dropped since the last frame (context_gc)
            choice(block_texture, BLOCK_TEXTURES, "block_texture")
            frame = self._frame(volume, camera, classification, sampling, read,
                                (block, block_texture == "window"), brick_steps)
        if level is not None:
            frame.info = self.last_info = dataclasses.replace(frame.info, level=level)
        return frame

    def _check_call(self, keywords):
        """Refuse keywords (option objects only), a released renderer and another thread."""
        if keywords:
            raise InputError(f"Renderer.render takes option objects (Classification, Sampling), not "
                             f"keywords ({', '.join(sorted(keywords))}); build them, or call "
                             "slicer.render(volume, camera, tf, renderer=renderer, **options)")
        if self._released:
            raise InputError("this Renderer was released; create a new Renderer to render again")
        self._check_thread("render")

    def _check_thread(self, what):
        if threading.get_ident() != self._thread:
            raise InputError(f"this Renderer was created in another thread and cannot {what} here: "
                             "a GL context belongs to the thread that made it; create one Renderer "
                             "per thread")

    def _frame(self, volume, camera, cls, sampling, read, block=(None, False), steps=None):
        t_start = time.perf_counter()
        block, windowed = block
        check_compatible(cls, sampling)
        # Every "auto" the options decide, once (the plan carries them; a given main packs no slabs);
        # the rest of the frame reads the resolved Sampling, never an "auto".
        sampling = resolve_sampling(sampling)
        cls, resolved = resolve_options(cls, sampling, custom_main=self.fragment_main is not None)
        sampling = _effective_sampling(cls, sampling)
        _check_block(block, sampling)
        cls = _iso_classification(cls, sampling)
        res = self.resources
        self._check_sizes(camera, cls, sampling)
        tf, (lo, hi), range_source = resolve_classification(volume, cls, sampling)
        iso = _checked_iso(cls, sampling, (lo, hi), range_source)
        drawn = _drawn_sampling(sampling)
        fp = plan_frame(volume, camera, drawn, cls, resolved=resolved)
        lit = cls.lighting is not None
        brick_info, bricks, block_uniforms, window = None, None, {}, None
        fp = self._stream_bricks(volume, fp, drawn, lit) if block is None else fp
        reason = fp.resolved.streaming
        if fp.resolved.bricks is not None:
            extinction = _extinction(tf, cls, sampling)
            coef = self._range_coefficients(volume, sampling, reason is not None or windowed)
            if block is None:
                visible = (extinction, None if iso is None else iso.values, _samples(tf, cls, drawn), steps)
                bricks = plan_bricks(self._bricks, volume, fp, drawn, (lo, hi), visible,
                                     coefficients=coef, kept_only=reason is not None)
                fp, brick_info = _adaptive_lengths(bricks.fp, volume, camera), bricks.info
            else:
                fp, brick_info, block_uniforms, window = plan_block(self._bricks, volume, fp, drawn,
                                                                    (lo, hi), (extinction, coef), block)
        defines = shader_defines(drawn, fp, lit=lit, iso=0 if iso is None else len(iso),
                                 block=block is not None, stream=reason is not None,
                                 full_table=self._full_table(drawn, fp, cls))
        main = self.fragment_main if self.fragment_main is not None else drawn.mode.fragment_main
        progs = tuple(self._program(d, main) for d in defines)
        self._stream = None if reason is None else self._stream_draw(volume, fp, bricks, drawn, progs, camera, lit)
        uniforms, table_info = self._bind(volume, camera, fp, tf, cls, drawn, (lo, hi),
                                          window if windowed else None)
        uniforms.update(self._bind_steps(fp, brick_info))
        for prog in progs:
            for name, value in {**uniforms, **block_uniforms}.items():
                set_uniform(prog, name, value)
        set_uniform(progs[1], "u_first", SAMPLER_UNITS["u_first"])
        gpu_ms, fragments = self._draw(fp, progs, drawn, camera)
        image = self._read(camera, None if block is not None else sampling.compositing) if read else None
        if table_info is not None and table_info.source == "baked":
            table_info.size_rule = fp.resolved.size_rule
        info = self._info(fp, cls, sampling, camera, (lo, hi), range_source, table_info, brick_info)
        info.gpu_time_ms, info.wall_time_ms = gpu_ms, 1e3 * (time.perf_counter() - t_start)
        info.fragments = fragments
        info.streaming = None if reason is None else self._stream_info(reason)
        self.last_info = info
        return Frame(image=image, info=info, texture=self._fbo["color"])

    def _range_coefficients(self, volume, sampling, windowed):
        """The B-spline coefficients whose brick ranges a cubic frame skips on (else None).

        In memory: the coefficient texture's host copy.  Streamed frames and block renders
        never prefilter the whole volume: "cubic" reads a :class:`~slicer.gl.streaming.CoefficientArray`
        (prefiltered per z window of the ranges, with its halo), "bspline" the data themselves.
        """
        if not sampling.cubic:
            return None
        if not windowed:
            return self.resources.coefficient_texture(volume, sampling.filter)[1]
        if sampling.filter == "bspline":
            return volume.data
        if self._lazy_coef is None or self._lazy_coef.data is not volume.data:
            self._lazy_coef = CoefficientArray(volume.data)
        return self._lazy_coef

    def _read(self, camera, compositing):
        """The colour target as an image, row 0 at the top (``compositing`` None: the raw target)."""
        # Read into the result and flip it in place: one image-sized buffer, not three
        # (bytes, view, flipped copy: an 8192^2 frame is 1 GiB each).
        raw = np.empty((camera.height, camera.width, 4), dtype=np.float32)
        self._fbo["color_only"].read_into(raw, components=4, dtype="f4")
        raw = _flip_rows(raw)
        return raw if compositing is None else finish(raw, compositing)

    def _bind_steps(self, fp, brick_info):
        """An adaptive frame's per-brick slab multiples as the ``u_brick_steps`` texture; its uniforms."""
        if fp.brick_steps is None:
            return {}
        counts = brick_info.grid
        data = np.ascontiguousarray(fp.brick_steps, dtype=np.float32)     # b = ix + nx (iy + ny iz)
        tex = self._steps_texture
        if tex is None or tex.size != tuple(counts):
            if tex is not None:
                tex.release()
            tex = self._steps_texture = checked(self.ctx, "the brick steps texture",
                                                lambda: self.ctx.texture3d(tuple(counts), 1, dtype="f4"))
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.write(data.tobytes())
        tex.use(SAMPLER_UNITS["u_brick_steps"])
        return {"u_brick_counts": counts, "u_brick_cells": float(brick_info.size)}

    def _check_sizes(self, camera, cls, sampling):
        """Refuse an image, TF texture or table this GL cannot hold, before any work."""
        res = self.resources
        check_image(camera.width, camera.height, limits=res.limits)
        if sampling.classifies and sampling.method == "riemann":
            res.check_tf_size(cls.table_size)
        elif sampling.classifies and cls.table is None:
            res.check_table_size(cls.table_size, cls.length_samples)

    def _info(self, fp, cls, sampling, camera, scalar_range, range_source, table_info, brick_info):
        iso = sampling.mode.iso
        light = None
        if cls.lighting is not None:
            li = cls.lighting
            light = LightingInfo(li.ambient, li.diffuse, li.specular, li.shininess, li.light,
                                 tuple(li.direction(camera).tolist()))
        return FrameInfo(
            method=sampling.method if sampling.classifies else None, slicing=sampling.slicing,
            compositing=sampling.compositing, slices=fp.slices, planes=fp.planes,
            slab_spacing=fp.delta, max_slab_length=fp.max_len, plane_normal=tuple(fp.normal.tolist()),
            first_plane_depth=fp.d0, stack_axis="xyz"[fp.axis] if fp.axis is not None else None,
            scalar_range=scalar_range, scalar_range_source=range_source, table=table_info,
            triangles=fp.triangles, lighting=light, density=cls.density,
            jitter=sampling.seed if sampling.jitter else None,
            image_size=(camera.height, camera.width), target_format=self.target_format,
            split=sampling.split if sampling.splits else None,
            bricks=brick_info, filter=sampling.filter, iso=cls.iso.values if iso else None,
            texel_exact=sampling.texel_exact, slabs_per_fragment=fp.slabs_per_fragment)

    def _bind(self, volume, camera, fp, tf, cls, sampling, scalar_range, window=None):
        """Bind this frame's textures; return its uniforms and the table's info.

        ``window``: ``(lo, hi)`` nodes (x, y, z, inclusive) of a block render's
        window (:meth:`window_cache`, :mod:`slicer.gl.streaming`), else the whole volume.
        """
        lo, hi = scalar_range
        res = self.resources
        lit = cls.lighting is not None
        (k_scale, k_offset), win, gradient = self._bind_volume(volume, fp, sampling, lit, window)
        view = fp.view
        uniforms = {
            "u_mvp": fp.mvp, **_pixel_rays(camera, view), "u_eye": view.eye, "u_view_dir": view.view_direction,
            "u_normal": fp.normal, "u_d0": fp.d0, "u_delta": fp.delta,
            "u_box_min": volume.box_min, "u_box_max": volume.box_max, "u_spacing": volume.spacing,
            "u_shape": volume.shape_xyz, "u_coef_shape": coefficient_shape(volume),
            "u_coef_shift": (0.0, 0.0, 0.0), **win,
            "u_value_scale": k_scale / (hi - lo), "u_value_offset": (k_offset - lo) / (hi - lo),
            "u_table_n": float(cls.table_size), "u_index_sign": sampling.mode.index_sign,
            **SAMPLER_UNITS,
        }
        if sampling.slicing == "2d":
            uniforms.update(u_perm=fp.perm, u_stack_shape=fp.stack_shape)
        if len(fp.region.halfspaces):
            uniforms.update(u_clip=fp.region.halfspaces)
        if sampling.jitter:
            res.noise_texture(sampling.seed).use(SAMPLER_UNITS["u_noise"])
        if sampling.mode.iso:
            uniforms.update(iso_uniforms(cls.iso, lo, hi))
        table_info = None
        if sampling.classifies and sampling.method == "preint":
            main, back, lengths, table_info = self._table_textures(tf, cls, fp, lit)
            main.use(SAMPLER_UNITS["u_table"])
            if back is not None:
                back.use(SAMPLER_UNITS["u_table_back"])
            uniforms.update(u_table_n=float(table_info.size), u_len0=float(lengths[0]),
                            u_len1=float(lengths[-1]), u_nlen=float(len(lengths)))
            if self._full_table(sampling, fp, cls):
                uniforms.update(u_full_len=self._bind_full_table(tf, cls, fp, lit, table_info))
            if sampling.node_split:
                self._runs_texture(tf, cls).use(SAMPLER_UNITS["u_next_nonzero"])
        elif sampling.classifies:
            res.tf_texture(tf, cls.table_size).use(SAMPLER_UNITS["u_tf"])
        if lit:
            li = cls.lighting
            if gradient is not None:
                gradient.use(SAMPLER_UNITS["u_gradient"])
            uniforms.update(u_light=view.to_box(li.direction(camera)),
                            u_shade=(li.ambient, li.diffuse, li.specular, li.shininess),
                            u_g_floor=li.gradient_floor(volume.spacing, lo, hi))
        return uniforms, table_info

    def _bind_volume(self, volume, fp, sampling, lit, window):
        """Bind the scalar texture; return its value mapping, window and gradient texture.

        ``((k_scale, k_offset), window uniforms, gradient texture or None)``.  Cubic
        coefficients (whole texture or windows) are float32 in raw units: scale 1, offset 0.
        """
        res = self.resources
        k = (1.0, 0.0) if sampling.cubic else (value_scale(volume), value_offset(volume))
        win = {"u_win_lo": (0.0, 0.0, 0.0), "u_win_shape": volume.shape_xyz}
        gradient = None
        if window is not None:
            block = self.window_cache().window(volume, *window, gradient=lit, filter=sampling.filter)
            block.volume.use(SAMPLER_UNITS["u_volume"])
            win, gradient = block.uniforms, block.gradient
        elif self._stream is not None:
            pass                       # windows are bound brick by brick (slicer.gl.streaming)
        elif sampling.cubic:
            res.coefficient_texture(volume, sampling.filter)[0].use(SAMPLER_UNITS["u_volume"])
        elif sampling.slicing == "3d":
            res.volume_texture(volume).use(SAMPLER_UNITS["u_volume"])
        else:
            res.stack_texture(volume, fp.axis).use(SAMPLER_UNITS["u_volume"])
        if lit and window is None and not sampling.cubic and self._stream is None:
            # A cubic frame differentiates the spline; streamed windows carry their gradients.
            gradient = (res.gradient_texture(volume) if sampling.slicing == "3d"
                        else res.gradient_stack(volume, fp.axis))
        return k, win, gradient

    def _runs_texture(self, tf, cls):
        """The node split's zero-extinction runs: of the TF's samples, or a given table's diagonal."""
        if cls.table is not None:
            rgba = np.asarray(cls.table.rgba)
            diagonal = rgba[-1, np.arange(rgba.shape[1]), np.arange(rgba.shape[1]), 3]
            diagonal = np.ascontiguousarray(diagonal, dtype=np.float64)
            return self.resources.runs_texture(("given", diagonal.tobytes()), diagonal)
        return self.resources.runs_texture(("tf", tf.digest(), cls.table_size),
                                           tf.sample(cls.table_size)[1])

    def _full_table(self, sampling, fp, cls):
        """Whether this frame's full slabs read the 2D full-slab table (:func:`full_slab_table`)."""
        live = self.resources.live_tables and cls.table_method == "exact"
        return self.full_slab_table and full_slab_table(sampling, fp, given=cls.table is not None, live=live)

    def _bind_full_table(self, tf, cls, fp, lit, table_info):
        """Bind the 2D table(s) at the frame's full-slab length; return that length (float32)."""
        (main, back), bake_ms = self.resources.full_slab_tables(
            tf, cls.table_size, cls.table_method, fp.full_slab_length, lit=lit)
        main.use(SAMPLER_UNITS["u_table_full"])
        if back is not None:
            back.use(SAMPLER_UNITS["u_table_full_back"])
        table_info.full_slab_length = float(np.float32(fp.full_slab_length))
        if bake_ms is not None:
            table_info.cached = False
            table_info.bake_ms = (table_info.bake_ms or 0.0) + bake_ms
        return table_info.full_slab_length

    def _table_textures(self, tf, cls, fp, lit):
        """``(main texture, back texture or None, lengths, TableInfo)`` of this frame's table."""
        if cls.table is not None:
            return self._given_table(cls.table, fp)
        lengths = table_lengths(fp.max_len, cls.length_samples)
        (main, back), bake_ms = self.resources.baked_tables(tf, cls.table_size, cls.table_method,
                                                            lengths, lit=lit)
        info = TableInfo(source="baked", size=cls.table_size, lengths=cls.length_samples,
                         length_range=(float(lengths[0]), float(lengths[-1])),
                         length_handling=_length_note(len(lengths), fp.exact_lengths),
                         method=cls.table_method, cached=bake_ms is None, bake_ms=bake_ms)
        live = self.resources.live
        if bake_ms is not None and live is not None and live["main"] is main:
            info.updated_fraction = live["update"].fraction
        return main, back, lengths, info

    def _given_table(self, table, fp):
        needed = fp.needed_len
        rgba = np.asarray(table.rgba, dtype=np.float32)
        lengths = np.atleast_1d(np.asarray(table.lengths, dtype=np.float64))
        n_len = len(lengths)
        if n_len == 1:
            # Only full slabs of one length (orthographic) can use a 2D table; shorter
            # pieces at the entry/exit are then first order.
            full = fp.full_slab_length
            if full is None or abs(lengths[0] - full) > 1e-6 * full:
                what = ("vary per pixel (perspective)" if full is None else f"are {full:g} long")
                raise InputError(
                    f"table= is a 2D table for length {lengths[0]:g} but this frame's slabs "
                    f"{what}; pass a 3D table (length_range up to {needed:g}) or omit table=")
        elif lengths[-1] < needed * (1 - 1e-6):
            raise InputError(
                f"table= covers lengths up to {lengths[-1]:g} but this frame's segments are up to "
                f"{needed:g} long; bake with a longer length range or omit table=")
        exact = n_len > 1 and fp.exact_lengths and abs(lengths[-1] - needed) <= 1e-6 * needed
        key = ("given", id(table), rgba.shape, float(lengths[0]), float(lengths[-1]))
        cached = self.resources.cached_table(key)
        info = TableInfo(source="given", size=int(rgba.shape[1]), lengths=n_len,
                         length_range=(float(lengths[0]), float(lengths[-1])),
                         length_handling=_length_note(n_len, exact), cached=cached is not None)
        if cached is None:
            t0 = time.perf_counter()
            # A given table is keyed by id(): keep it alive so that the id is not reused.
            cached = self.resources.cache_table(key, rgba, lengths, table)
            info.bake_ms = 1e3 * (time.perf_counter() - t0)
        return cached[0], None, lengths, info

    def _draw(self, fp, progs, sampling, camera):
        """Clear, draw both passes; ``(GPU ms, fragments)`` (None without the query or the count)."""
        ctx = self.ctx
        mode = sampling.mode
        vbo = self._vertex_buffer(fp.vertices)
        cols = fp.vertices.shape[1]
        vaos = (self._vao(progs[0], vbo, cols), self._vao(progs[1], vbo, cols))
        targets = self._framebuffer(camera.width, camera.height)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        color_clear, index_clear = mode.clear
        targets["color_only"].clear(*color_clear)
        targets["index_only"].clear(*index_clear)
        ctx.enable(moderngl.BLEND)
        query = self._query()
        args = (ctx, targets, blend(mode.name), vaos, (fp.n_cap, fp.n_planes))
        kw = dict(mirrored=fp.view.mirrored, size=(camera.width, camera.height))
        if sampling.termination:
            if self._terminator is None:
                self._terminator = Terminator(ctx)
            kw["hooks"] = {"planes": functools.partial(
                self._terminator.draw_planes, parts=chunks(fp.n_planes, fp.planes, sampling.termination_every),
                color=targets["color"], index=targets["index"], epsilon=sampling.termination_epsilon)}
        if fp.plane_groups:
            if self._bound_skipper is None:
                self._bound_skipper = BoundSkipper(ctx)
            kw["hooks"] = {"planes": functools.partial(
                self._bound_skipper.draw_planes, groups=fp.plane_groups, color=targets["color"],
                index=targets["index"], bound=mode.bound, program=progs[0])}
        if self._stream is not None and sampling.termination:
            # Streamed bricks front to back, marked between groups of about K slices' vertices.
            per = chunk_vertices(fp.n_planes, fp.planes, sampling.termination_every)
            kw["hooks"] = {"planes": functools.partial(
                self._terminator.draw_planes, parts=self._stream.parts(per), render=self._stream.render_part,
                color=targets["color"], index=targets["index"], epsilon=sampling.termination_epsilon),
                "cap": self._stream.cap}
        elif self._stream is not None:
            kw["hooks"] = {"planes": self._stream.planes, "cap": self._stream.cap}
        if query is not None:
            with query:
                draw(*args, **kw)
        else:
            draw(*args, **kw)
        ctx.disable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.blend_equation = moderngl.FUNC_ADD
        if query is None:
            return None, None
        # moderngl reads the time query's 32-bit result: a frame over 2^32 ns (4.29 s, big
        # frames on a software rasteriser) saturates there, and its GPU time is unknown.
        elapsed = query.elapsed
        return (None if elapsed >= TIMER_SATURATED else elapsed / 1e6), \
            (query.samples if self.count_fragments else None)

    # -- streamed bricks (slicer.gl.streaming) -----------------------------------------
    def _stream_bricks(self, volume, fp, drawn, lit):
        """``fp`` with its ``resolved`` streaming (why it streams, or None: one texture) and, for a
        streamed frame, brick edge (given, or the largest whose windows fit): decided here once."""
        reason = streaming_reason(self.resources, volume, drawn, lit=lit)
        if reason is None:
            return fp
        if drawn.adaptive is not None:
            raise InputError(f"this frame streams bricks ({reason}) and adaptive={drawn.adaptive:g} does "
                             "not combine with streaming yet; drop adaptive, or use a smaller volume "
                             "(Volume.downsample) or a larger Renderer.memory_budget_bytes")
        if not drawn.mode.bricks:       # as Sampling refuses bricks= for such a mode
            raise InputError(f"this frame streams bricks ({reason}) and compositing={drawn.compositing!r} "
                             "is not drawn in bricks; use a smaller volume (Volume.downsample) or a "
                             "larger Renderer.memory_budget_bytes, or change compositing")
        if fp.resolved.bricks is not None:
            return _streamed(fp, fp.resolved.bricks, reason)
        aprons = np.asarray(window_apron(fp.full_slab, volume.spacing, jitter=drawn.jitter,
                                         slabs_per_fragment=fp.slabs_per_fragment))
        nodes, cells = np.array(volume.shape_xyz), np.array(volume.shape_xyz) - 1
        max3d = self.resources.limits.max_3d_texture_size
        cap = self.memory_budget_bytes / 8      # windows of at most an eighth of the budget

        texel = 2 + GRADIENT_TEXEL_BYTES        # the widest window texel: 16-bit scalar + gradient

        def fits(edge):
            window = np.minimum(edge + 1 + 2 * aprons, nodes)
            return window.max() <= max3d and np.prod(window.astype(float)) * texel <= cap
        size = DEFAULT_BRICK
        while size > 2 and not fits(size):
            size //= 2
        # The apron grows with the slab: a few slices through a large volume need windows
        # nearly the volume's size, which no brick edge brings under the budget.
        if not fits(size) or np.prod(-(-cells // size)) > MAX_STREAM_BRICKS:
            raise InputError(
                f"this frame streams bricks ({reason}) but its slabs of {fp.full_slab:.4g} world "
                f"units{f' x {fp.slabs_per_fragment} per fragment' if fp.slabs_per_fragment > 1 else ''} "
                f"need an apron of {int(aprons.max())} nodes around every brick window "
                f"(GL_MAX_3D_TEXTURE_SIZE {max3d}, a window at most {cap / 2**20:.4g} MiB, at most {MAX_STREAM_BRICKS} "
                "bricks); use more slices (e.g. --rate 1), or downsample the volume, or raise "
                "Renderer.memory_budget_bytes")
        return _streamed(fp, size, reason)

    def _stream_draw(self, volume, fp, bricks, drawn, progs, camera, lit):
        """This frame's :class:`slicer.gl.streaming.StreamDraw` of its :class:`~slicer.planning.bricks.BrickPlan`
        (the window cache made on first use)."""
        windows = self.window_cache()
        windows.reset_counters()
        empty_t = drawn.mode.empty_scalar
        frame = {"fp": fp, "sampling": drawn, "lit": lit,
                 "size": (camera.width, camera.height), "empty_t": empty_t}
        return StreamDraw(windows, volume, bricks, progs, frame)

    def window_cache(self):
        """The :class:`slicer.gl.streaming.WindowCache` of streamed bricks and block windows.

        Made on first use; kept at the current :attr:`memory_budget_bytes` and GL limits.
        """
        if self._windows is None:
            self._windows = WindowCache(self.ctx, self.memory_budget_bytes, limits=self.resources.limits)
        self._windows.set_budget(self.memory_budget_bytes)
        self._windows.limits = self.resources.limits
        return self._windows

    def brick_grid(self, volume, size):
        """The :class:`slicer.planning.bricks.BrickGrid` of ``volume`` at brick edge ``size``, as frames use it.

        Cached with the renderer's brick ranges (per data array): a block render's caller
        (:mod:`slicer.engine.distributed`) reads the same grid its frame was planned on.
        """
        return self._bricks.grid(volume, size)

    def _stream_info(self, reason):
        w = self._windows
        return StreamInfo(reason=reason, budget_bytes=w.budget_bytes, cached_bytes=w.nbytes,
                          peak_bytes=w.peak_bytes, uploads=w.uploads, uploaded_bytes=w.uploaded_bytes,
                          hits=w.hits, apron=self._stream.apron, finishes=w.finishes)

    # -- GL objects ---------------------------------------------------------------
    def _program(self, defines, main=None):
        """The slab program of ``defines``, its fragment ``main()`` replaced by ``main`` (if given)."""
        prog = self._programs.get(defines)
        if prog is not None and self._mains.get(defines) != main:
            # A mode registered again under its define with another main (tests, experiments).
            self._programs.pop(defines).release()
            prog = None
        if prog is None:
            vertex, fragment = program_sources("slab", defines)
            if main is not None:
                fragment = replace_main(fragment, main)
            prog = compile_program(self.ctx, vertex, fragment)
            self._programs[defines], self._mains[defines] = prog, main
        return prog

    def _vertex_buffer(self, vertices):
        data = np.ascontiguousarray(vertices, dtype=np.float32).tobytes()
        if self._vbo is None or self._vbo.size < len(data):
            if self._vbo is not None:
                for key in [k for k in self._vaos if k[1] == self._vbo.glo]:
                    self._vaos.pop(key).release()
                self._vbo.release()
            self._vbo = self.ctx.buffer(reserve=max(len(data), 1 << 16), dynamic=True)
        self._vbo.write(data)
        return self._vbo

    def _vao(self, prog, vbo, cols=3):
        """The vertex array of ``prog`` over ``vbo``: positions, and (5 columns, adaptive) brick ids and steps."""
        key = (prog.glo, vbo.glo, cols)
        vao = self._vaos.get(key)
        if vao is None:
            # Attributes the compiled program dropped (unused) are skipped over.
            names = ("in_brick", "in_steps")[:cols - 3]
            fmt = " ".join(["3f"] + ["1f" if name in prog else "4x" for name in names])
            vao = self.ctx.vertex_array(prog, [(vbo, fmt, "in_pos", *[n for n in names if n in prog])])
            self._vaos[key] = vao
        return vao

    def _framebuffer(self, width, height):
        """Colour (RGBA32F/16F) and index (RGBA32F) targets, and framebuffers over them."""
        if self._fbo is None or self._fbo["size"] != (width, height):
            old = self._fbo
            ctx, size = self.ctx, f"the {width}x{height} render target"
            color = checked(ctx, size, lambda: ctx.texture((width, height), 4, dtype=self.target_format))
            color.filter = (moderngl.NEAREST, moderngl.NEAREST)   # shown pixel for pixel (viewer)
            index = checked(ctx, size, lambda: ctx.texture((width, height), 4, dtype="f4"))
            index.filter = (moderngl.NEAREST, moderngl.NEAREST)
            try:
                planes = ctx.framebuffer(color_attachments=[color, index])
            except Exception as exc:   # moderngl: "the framebuffer is not complete"
                color.release(), index.release()
                raise InputError(f"the GPU cannot draw into {size} ({str(exc).strip() or 'refused'}); "
                                 "render a smaller image") from None
            self._fbo = {"size": (width, height), "color": color, "index": index, "planes": planes,
                         "color_only": self.ctx.framebuffer(color_attachments=[color]),
                         "index_only": self.ctx.framebuffer(color_attachments=[index])}
            if old is not None:
                planes.use()
                _release_targets(old)
        return self._fbo

    def _query(self):
        try:
            return self.ctx.query(time=True, samples=self.count_fragments)
        except Exception:   # timer queries are optional in some drivers
            return None


#: The time query's result (ns) where moderngl's 32-bit read saturates.
TIMER_SATURATED = 2 ** 32 - 1


def replace_main(fragment, main):
    """``fragment`` with its last ``void main() { ... }`` (to the closing ``#endif``) replaced by ``main``."""
    start = fragment.rindex("void main() {")
    end = fragment.rindex("#endif")
    return fragment[:start] + main.rstrip() + "\n\n" + fragment[end:]


def _check_block(block, sampling):
    """Refuse a block render that cannot be composited exactly (see :mod:`slicer.planning.blocks`)."""
    if block is None:
        return
    if sampling.bricks is None or sampling.slicing != "3d":
        raise InputError("block= needs a bricked 3D-slicing frame (Sampling(bricks=N), slicing='3d'): "
                         "a block is a box of bricks")
    if sampling.termination:
        raise InputError("block= does not combine with termination=True: a block cannot see the "
                         "opacity of the blocks in front of it; render blocks with termination=False")
    if sampling.adaptive is not None:
        raise InputError(f"block= does not combine with adaptive={sampling.adaptive:g} yet (a block's "
                         "cap would need the other blocks' slab multiples); render blocks with "
                         "adaptive=None")


def _streamed(fp, bricks, reason):
    """``fp`` resolved to stream (``reason``) in bricks of ``bricks`` cells."""
    return dataclasses.replace(fp, resolved=dataclasses.replace(fp.resolved, bricks=bricks, streaming=reason))


def _effective_sampling(cls, sampling):
    """``sampling``, with the node split off for a given 2D table (one length: no pieces)."""
    if sampling.node_split and cls.table is not None and np.size(cls.table.lengths) == 1:
        return dataclasses.replace(sampling, split="none")
    return sampling


def _iso_classification(cls, sampling):
    """``cls``, shaded with the default :class:`~slicer.model.lighting.Lighting` for "iso" without lighting."""
    if sampling.mode.lighting == "always" and cls.lighting is None:
        return dataclasses.replace(cls, lighting=Lighting())
    return cls


def _checked_iso(cls, sampling, scalar_range, range_source):
    """The frame's :class:`~slicer.model.options.Isosurfaces` ("iso"), checked against its range; else None."""
    if not sampling.mode.iso:
        return None
    cls.iso.check_range(*scalar_range, source=f"the {range_source}")
    return cls.iso


def iso_uniforms(iso, lo, hi):
    """``u_iso_level`` (normalised, ascending) and ``u_iso_color`` (K, 4) of :class:`Isosurfaces` ``iso``."""
    order = np.argsort(iso.values)
    levels = (np.asarray(iso.values, np.float64)[order] - lo) / (hi - lo)
    colors = np.column_stack([np.asarray(iso.colors, np.float64), iso.opacities])[order]
    return {"u_iso_level": levels, "u_iso_color": colors}


def resolve_classification(volume, cls, sampling):
    """``(tf, (lo, hi), range source)``: the TF after the density model, and the scalar range."""
    tf = cls.tf
    if cls.density and sampling.classifies:
        tf = density_tf(tf, cls.table_size)
    if cls.table is not None and sampling.classifies and sampling.method == "preint":
        (lo, hi), source = tuple(float(v) for v in cls.table.domain), "table domain"
    elif sampling.mode.iso:
        # Iso values are in data units: the TF (if any) plays no part.
        (lo, hi), source = volume.resolve_range("data" if cls.scalar_range is None else cls.scalar_range, None)
    elif tf is None and cls.scalar_range is None:
        (lo, hi), source = volume.resolve_range("data", None)
    else:
        (lo, hi), source = volume.resolve_range(cls.scalar_range, None if tf is None else tf.domain,
                                                domain_units=getattr(tf, "domain_units", "data"))
    return tf, (float(lo), float(hi)), source


def _pixel_rays(camera, view):
    """``u_ray0/_dx/_dy``: pixel rays affine in ``gl_FragCoord`` (box frame; see ``plane_point``)."""
    right, up, back = (np.asarray(v, np.float64) for v in view.basis)
    w, h = camera.width, camera.height
    if camera.projection == "orthographic":
        half_h = camera.view_height / 2
        half_w = half_h * camera.aspect
        eye = np.asarray(view.eye, np.float64)
        centre = eye - (eye @ back) * back          # the eye's ray, nearest the box centre
        base = centre - half_w * right - half_h * up
        return {"u_ray0": base, "u_ray_dx": 2 * half_w / w * right, "u_ray_dy": 2 * half_h / h * up}
    t = np.tan(np.radians(camera.fov) / 2)
    base = -back - t * camera.aspect * right - t * up
    return {"u_ray0": base, "u_ray_dx": 2 * t * camera.aspect / w * right, "u_ray_dy": 2 * t / h * up}


def _samples(tf, cls, sampling):
    """The TF's sampled ``(colours, extinction)`` for the adaptive spacing rule (None: not needed)."""
    if sampling.adaptive is None or sampling.mode.adaptive != "extinction" or cls.table is not None:
        return None
    return tf.sample(cls.table_size)


def _adaptive_lengths(fp, volume, camera):
    """An adaptive frame's plan with the table's length range over its longest segment."""
    if fp.brick_steps is None:
        return fp
    return adaptive_lengths(fp, int(fp.brick_steps.max()), longest_chord(volume, camera, fp.view))


def _drawn_sampling(sampling):
    """The sampling the planes are drawn with: "over" with termination goes front to back ("under")."""
    drawn_as = sampling.mode.termination
    if sampling.termination and drawn_as != sampling.compositing:
        return dataclasses.replace(sampling, compositing=drawn_as)
    return sampling


def _extinction(tf, cls, sampling):
    """The sampled extinction the frame's table/TF texture is made of (None: not classifying, or a given table)."""
    if not sampling.classifies or cls.table is not None:
        return None
    return tf.sample(cls.table_size)[1]


def _length_note(n_lengths, exact):
    return _LENGTH_NOTE.format(
        L=n_lengths, exact="orthographic 3D full slabs exact" if exact
        else "lmax rounded up to a 2^(1/8) grid (no segment sits exactly on a node)")


def _flip_rows(image, block=64):
    """``image`` upside down, in place (GL's bottom row first -> row 0 at the top)."""
    h = image.shape[0]
    for top in range(0, h // 2, block):
        n = min(block, h // 2 - top)
        upper = image[top:top + n].copy()
        image[top:top + n] = image[h - top - n:h - top][::-1]
        image[h - top - n:h - top] = upper[::-1]
    return image


def check_scene(volume, camera):
    """Raise :class:`InputError` unless ``volume`` is a Volume and ``camera`` a Camera."""
    if not isinstance(volume, Volume):
        raise InputError(f"volume must be a slicer.Volume, got {type(volume).__name__}; wrap an array "
                         "with slicer.Volume(data, spacing=...) or read a file with slicer.load_volume")
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a slicer.Camera, got {type(camera).__name__}; make one with "
                         "slicer.Camera.fit(volume.extent, width=..., height=...)")


_dropped_contexts = []          # (context, thread) of collected renderers, released on their thread


def _drop_context(ctx, thread):
    """Release a collected renderer's own context; on another thread, later on its own."""
    if threading.get_ident() == thread:
        ctx.release()
    else:
        _dropped_contexts.append((ctx, thread))


def _collect_dropped():
    here = threading.get_ident()
    for item in [item for item in _dropped_contexts if item[1] == here]:
        _dropped_contexts.remove(item)
        item[0].release()


def _release_targets(targets):
    for key in ("planes", "color_only", "index_only", "color", "index"):
        targets[key].release()


def render(volume, camera, tf, *, renderer=None, ctx=None, target_format="f4", **options) -> Frame:
    """Render one frame from keyword options (see :class:`slicer.Sampling`, :class:`slicer.Classification`).

    ``renderer=`` draws with that renderer (kept between calls: caches); else a
    temporary :class:`Renderer` on ``ctx`` with ``target_format`` is made and
    released.  Every other keyword is a field of :class:`~slicer.model.options.Sampling`
    or :class:`~slicer.model.options.Classification` (e.g. ``method="riemann"``, ``slices=64``,
    ``lighting=Lighting()``).
    """
    classification, sampling = split_options(tf, **options)
    if renderer is not None:
        return renderer.render(volume, camera, classification, sampling)
    with Renderer(ctx=ctx, target_format=target_format) as temporary:
        return temporary.render(volume, camera, classification, sampling)
