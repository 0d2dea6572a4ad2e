"""GPU texture-slicing renderer: pre-integrated or Riemann slabs, five compositing modes.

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
  the table is linear in length; below the first node its entry is scaled by
  ``ℓ / lengths[0]`` (first order, exact as ℓ → 0).
* **rate** (no ``slices``): 3D slicing uses the fixed spacing
  ``Δ = min(spacing) / rate`` and ``ceil(depth / Δ)`` planes centred in the
  depth range, so rotating keeps ``Δ`` and the table; ``slices=N`` divides the
  depth into exactly N slabs.
* **Riemann** classifies the front point only, with opacity corrected for the
  segment length: ``α = 1 - exp(-τ ℓ)``, colour ``c α``; same slabs and cap.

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
scalar of a segment) as grey, ``α = 1`` where covered.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict

import moderngl
import numpy as np

from preint.errors import InputError

from .context import create_context
from .glsl import program_sources
from .proxy import box_corners, box_triangles, depth_range, fan_triangles, slice_polygons

__all__ = ["Renderer", "render", "METHODS", "SLICINGS", "COMPOSITING", "TARGET_FORMATS"]

METHODS = ("preint", "riemann")
SLICINGS = ("3d", "2d")
COMPOSITING = ("over", "under", "mip", "minip", "xray")
TARGET_FORMATS = ("f4", "f2")
TABLE_METHODS = ("exact", "approx")

# Volume dtype -> moderngl texture dtype (GL internal format); uint8 is widened, see _texture_data.
# int16 is shifted into uint16 (never R16_SNORM: llvmpipe stores its negative texels as 0).
_TEXTURE_DTYPES = {"uint8": "nu2", "uint16": "nu2", "int16": "nu2", "float32": "f4"}
# Layer axis -> (column axis, row axis) of a 2D stack; layers are slices perpendicular to it.
_STACK_AXES = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
_MODE_DEFINES = {"mip": "MODE_MIP", "minip": "MODE_MINIP", "xray": "MODE_XRAY"}
_TABLE_CACHE_SIZE = 4
_SAMPLERS = ("u_volume", "u_table", "u_tf", "u_first", "u_gradient", "u_table_back", "u_noise")
# Length axis description reported in last_info and documented above.
_LENGTH_NOTE = ("3D table, length axis L = {L} nodes linspace(lmax/L, lmax); linear in length, "
                "first-order scaled below lengths[0]; {exact}")


def _choice(value, allowed, name):
    if value not in allowed:
        raise InputError(f"{name}={value!r} is not known; choose one of {', '.join(map(repr, allowed))}")
    return value


def _whole(value, name, minimum, hint=""):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or \
            not math.isfinite(value) or int(value) != value or value < minimum:
        raise InputError(f"{name}={value!r} must be a whole number >= {minimum}{hint}")
    return int(value)


class Renderer:
    """Texture-slicing volume renderer owning its GL resources across frames.

    Parameters
    ----------
    ctx : moderngl.Context, optional
        The context to draw with; by default a headless one from
        :func:`slicer.context.create_context` (released with the renderer).
    target_format : {"f4", "f2"}
        Render target RGBA32F (default) or RGBA16F.  Float targets keep
        hundreds of slices from banding.

    Notes
    -----
    Programs, the vertex buffer, the volume texture (per volume data array,
    identity-checked: modify data in place and it is not re-uploaded), 2D stacks,
    TF textures and up to four baked tables are cached between frames.
    Release with :meth:`release` or use the renderer as a context manager.
    """

    def __init__(self, *, ctx=None, target_format="f4"):
        _choice(target_format, TARGET_FORMATS, "target_format")
        self._owns_ctx = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self.target_format = target_format
        self.memory_budget_bytes = 2 ** 31
        self.last_info = {}
        self._programs = {}
        self._fbo = None
        self._vbo = None
        self._vaos = {}
        self._volume_data = None        # strong ref: its id cannot be reused while cached
        self._volume_tex = None
        self._grad_tex = None
        self._stacks = {}
        self._tables = OrderedDict()
        self._tf_textures = OrderedDict()
        self._noise = None              # (seed, texture)
        self._released = False

    # -- lifetime ----------------------------------------------------------------
    def release(self):
        """Free every GL object (and the context if the renderer made it); idempotent."""
        if self._released:
            return
        with self.ctx:          # this context current, whatever was made since (see render)
            self._release_objects()
        if self._owns_ctx:
            self.ctx.release()
        self._released = True

    def _release_objects(self):
        objs = list(self._programs.values()) + list(self._vaos.values()) + \
            [entry[0] for entry in self._tables.values()] + list(self._tf_textures.values()) + \
            list(self._stacks.values()) + [self._vbo, self._volume_tex, self._grad_tex] + \
            ([self._noise[1]] if self._noise is not None else [])
        if self._fbo is not None and not self._owns_ctx:
            # moderngl re-binds the last used framebuffer after creating one, which fails
            # if that one was deleted: leave the shared context on the default framebuffer.
            self.ctx.detect_framebuffer(0).use()
            _release_targets(self._fbo)
        for obj in objs:
            if obj is not None:
                obj.release()
        self._programs.clear(), self._vaos.clear(), self._tables.clear()
        self._tf_textures.clear(), self._stacks.clear()
        self._fbo = self._vbo = self._volume_tex = self._volume_data = self._grad_tex = None
        self._noise = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    # -- frame -------------------------------------------------------------------
    def render(self, volume, camera, tf, *, method="preint", slicing="3d", compositing="over",
               slices=None, rate=1.0, table=None, table_size=256, table_method="exact",
               scalar_range=None, length_samples=32, lighting=None, density=False,
               jitter=False, seed=0, _fetch_only=False):
        """Render one frame.

        Parameters
        ----------
        volume : slicer.volume.Volume
        camera : slicer.camera.Camera
            Image size, view and projection; its eye must lie outside the box.
        tf : preint.transfer.TransferFunction or None
            None only for "mip", "minip" and "xray" (then the scalar range is
            ``scalar_range`` or the data range).
        method : {"preint", "riemann"}
            Classification of each slab.
        slicing : {"3d", "2d"}
            View-aligned planes through a 3D texture, or object-aligned 2D stacks.
        compositing : {"over", "under", "mip", "minip", "xray"}
            See the module docstring for what each writes.
        slices : int, optional
            Number of slabs across the box's depth along the plane normal (3d:
            the view direction; 2d: the stack axis).  Overrides ``rate``.
        rate : float
            Without ``slices``: 3d uses the spacing ``min(spacing) / rate`` (slabs
            per voxel of the finest spacing; ``ceil(depth * rate / min(spacing))``
            slabs); 2d uses ``ceil(rate * (n_axis - 1))`` slabs (1.0 = the data slices).
        table : preint.table.PreintTable, optional
            A table to use instead of baking; its domain is the scalar range.
            A 3D table must reach this frame's longest slab; a 2D table must
            have exactly that length (partial slabs are then first order).
        table_size, table_method, length_samples
            Size ``n``, method ("exact" or "approx") and length count ``L`` of
            the table the renderer bakes (cached by TF digest, n, lengths, method).
        scalar_range : None, "data" or (lo, hi)
            The scalars the TF spans (see :meth:`slicer.volume.Volume.resolve_range`).
        lighting : slicer.lighting.Lighting, optional
            Blinn-Phong shading from node gradients ("over"/"under", 3D slicing;
            docs/lighting.md).  Riemann shades each slab's front sample;
            pre-integration interpolates the lighting linearly between front and
            back sample with a second, back-weighted table.  None: unshaded.
        density : bool
            The density model: extinction times the normalised scalar, applied at
            the TF samples (:func:`slicer.lighting.density_tf`); not with ``table=``.
        jitter : bool
            Stochastic jittering: each pixel's segments start ``j Δ`` (along the
            plane normal) behind their planes, ``j ∈ [0, 1)`` from a tiled 64×64
            noise texture ``numpy.random.default_rng(seed)``; the cap moves with
            them, so every ray still integrates ``[entry, exit]`` exactly once.
        seed : int
            Seed of the jitter noise (same seed, same image).
        _fetch_only : bool
            Benchmarks only: the same geometry and texture fetches as ``method``, none of
            its arithmetic (the fill-rate ceiling of ``benchmarks/bench_render.py``); the
            image is meaningless.

        Returns
        -------
        (H, W, 4) float32 ndarray
            Premultiplied RGBA over transparent black, row 0 at the top.
        """
        if self._released:
            raise InputError("this Renderer was released; create a new Renderer to render again")
        # Make this renderer's context current for the frame: another context made in
        # this thread since (a CLI call, slicer.renderer.render) would otherwise get the calls.
        with self.ctx:
            return self._frame(volume, camera, tf, method=method, slicing=slicing,
                               compositing=compositing, slices=slices, rate=rate, table=table,
                               table_size=table_size, table_method=table_method,
                               scalar_range=scalar_range, length_samples=length_samples,
                               lighting=lighting, density=density, jitter=jitter, seed=seed,
                               _fetch_only=_fetch_only)

    def _frame(self, volume, camera, tf, *, method, slicing, compositing, slices, rate, table,
               table_size, table_method, scalar_range, length_samples, lighting, density, jitter,
               seed, _fetch_only):
        t_start = time.perf_counter()
        _choice(method, METHODS, "method")
        _choice(slicing, SLICINGS, "slicing")
        _choice(compositing, COMPOSITING, "compositing")
        _choice(table_method, TABLE_METHODS, "table_method")
        if slices is not None:
            slices = _whole(slices, "slices", 1, " (slabs across the volume's depth)")
        if isinstance(rate, (bool, np.bool_)) or not isinstance(rate, (int, float, np.integer, np.floating)) \
                or not math.isfinite(rate) or rate <= 0:
            raise InputError(f"rate={rate!r} must be a finite number > 0 (slabs per voxel)")
        table_size = _whole(table_size, "table_size", 2, " (TF samples of the table)")
        length_samples = _whole(length_samples, "length_samples", 2, " (lengths in the 3D table)")
        classify = compositing in ("over", "under")
        if table is not None and method != "preint":
            raise InputError(f"table= is a pre-integration table and method={method!r} would ignore "
                             "it; use method='preint' or omit table=")
        if tf is None and classify:
            raise InputError(f"compositing={compositing!r} needs a transfer function (tf); "
                             "pass one, or use compositing 'mip', 'minip' or 'xray'")
        if lighting is not None:
            from .lighting import Lighting
            if not isinstance(lighting, Lighting):
                raise InputError(f"lighting must be a slicer.lighting.Lighting or None, got "
                                 f"{type(lighting).__name__}; build one with Lighting(...)")
            if not classify or slicing != "3d":
                raise InputError(f"lighting works with compositing 'over'/'under' and slicing '3d', "
                                 f"not {compositing!r}/{slicing!r}; drop lighting or change them")
            if table is not None and method == "preint":
                raise InputError("lighting cannot be combined with table= (the back-weighted table "
                                 "is baked from the TF); omit table=")
        if density and classify:
            if table is not None and method == "preint":
                raise InputError("density=True cannot be combined with table= (it changes the TF "
                                 "before baking); omit table= or density")
            from .lighting import density_tf
            tf = density_tf(tf, table_size)
        lit = lighting is not None and not _fetch_only
        if not isinstance(jitter, (bool, np.bool_)):
            raise InputError(f"jitter={jitter!r} must be True or False")
        seed = _whole(seed, "seed", 0, " (the jitter noise seed)")

        # Scalar range.
        if table is not None and classify and method == "preint":
            if scalar_range is not None:
                raise InputError("scalar_range cannot be combined with table= (the table's domain is "
                                 "the scalar range); pass one of them")
            lo, hi = (float(v) for v in table.domain)
            range_source = "table domain"
        elif tf is None and scalar_range is None:
            (lo, hi), range_source = volume.resolve_range("data", None)
        else:
            (lo, hi), range_source = volume.resolve_range(scalar_range, None if tf is None else tf.domain,
                                                          domain_units=getattr(tf, "domain_units", "data"))

        geom = self._geometry(volume, camera, slicing, slices, rate)
        k_scale, k_offset = float(volume.gl_value_scale), float(volume.gl_value_offset)
        ctx = self.ctx
        # Planes far to near for "over" (cap last), near to far for "under" (cap first).
        order = np.arange(geom["planes"])
        if compositing != "under":
            order = order[::-1]
        verts, counts = slice_polygons(volume.box_min, volume.box_max, geom["normal"], geom["depths"])
        plane_tris = fan_triangles(verts, counts, order)
        cap_tris = box_triangles(volume.box_min, volume.box_max)
        vbo = self._vertex_buffer(np.concatenate([cap_tris, plane_tris]))
        n_cap, n_planes = len(cap_tris), len(plane_tris)

        defines = ["SLICING_3D" if slicing == "3d" else "SLICING_2D"]
        if camera.projection == "perspective":
            defines.append("PERSPECTIVE")
        if lit:
            defines.append("LIGHTING")
        if jitter:
            defines.append("JITTER")
        if _fetch_only:
            defines += ["MODE_FETCH", "FETCH_PREINT" if method == "preint" else "FETCH_RIEMANN"]
        else:
            defines.append(_MODE_DEFINES.get(compositing) or
                           ("MODE_PREINT" if method == "preint" else "MODE_RIEMANN"))
        prog_planes = self._program(tuple(defines))
        prog_cap = self._program(tuple(defines + ["CAP"]))

        # Textures: unit 0 volume, unit 1 table or TF.
        info_table = None
        if slicing == "3d":
            self._volume_texture(volume).use(0)
        else:
            self._stack_texture(volume, geom["axis"]).use(0)
        if classify and method == "preint":
            table_tex, lengths, info_table = self._table_texture(tf, table, table_size, table_method,
                                                                 length_samples, geom)
            table_tex.use(1)
            if lit:
                self._back_table_texture(tf, table_size, lengths, info_table).use(4)
        elif classify:
            self._tf_texture(tf, table_size).use(1)

        mvp = geom["projection"] @ camera.view_matrix()
        uniforms = {
            "u_mvp": mvp, "u_eye": camera.eye, "u_view_dir": camera.view_direction,
            "u_normal": geom["normal"], "u_d0": geom["d0"], "u_delta": geom["delta"],
            "u_box_min": volume.box_min,
            "u_box_max": volume.box_max, "u_spacing": volume.spacing,
            "u_shape": volume.shape_xyz,
            "u_value_scale": k_scale / (hi - lo), "u_value_offset": (k_offset - lo) / (hi - lo),
            "u_volume": 0, "u_table": 1, "u_tf": 1, "u_table_n": float(table_size),
        }
        if slicing == "2d":
            uniforms.update(u_perm=geom["perm"], u_stack_shape=geom["stack_shape"])
        if jitter:
            self._noise_texture(seed).use(5)
            uniforms.update(u_noise=5)
        if lit:
            self._gradient_texture(volume).use(3)
            uniforms.update(u_gradient=3, u_table_back=4, u_light=lighting.direction(camera),
                            u_shade=(lighting.ambient, lighting.diffuse, lighting.specular,
                                     lighting.shininess),
                            u_g_floor=lighting.gradient_floor(volume.spacing, lo, hi))
        if info_table is not None:
            uniforms.update(u_table_n=float(info_table["size"]), u_len0=float(lengths[0]),
                            u_len1=float(lengths[-1]), u_nlen=float(len(lengths)))
        for prog in (prog_planes, prog_cap):
            for name, value in uniforms.items():
                _set_uniform(prog, name, value)

        # Draw.  Pass 1: planes into (colour, index); the index target keeps, per pixel,
        # the nearest plane drawn there.  Pass 2: the cap (front faces) into colour alone,
        # reading that index so that its segment ends exactly where the planes begin.
        _set_uniform(prog_planes, "u_index_sign", -1.0 if compositing == "mip" else 1.0)
        _set_uniform(prog_cap, "u_index_sign", -1.0 if compositing == "mip" else 1.0)
        _set_uniform(prog_cap, "u_first", 2)
        targets = self._framebuffer(camera.width, camera.height)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        targets["color_only"].clear(*((1.0, 1.0, 1.0, 0.0) if compositing == "minip" else (0.0,) * 4))
        index_clear = {"mip": -1e9, "minip": 1e9}.get(compositing, 0.0)
        targets["index_only"].clear(index_clear, index_clear, index_clear, 0.0)
        ctx.enable(moderngl.BLEND)
        # "xray" adds through (ONE, ONE_MINUS_SRC_ALPHA) with colour alpha 0, so that
        # the index target (alpha 1) keeps the last plane drawn, as in "over".
        if compositing in ("over", "xray"):
            plane_blend = (moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA), moderngl.FUNC_ADD
        elif compositing == "under":
            plane_blend = ((moderngl.ONE_MINUS_DST_ALPHA, moderngl.ONE,
                            moderngl.ONE_MINUS_DST_ALPHA, moderngl.ONE), moderngl.FUNC_ADD)
        elif compositing == "mip":
            plane_blend = (moderngl.ONE, moderngl.ONE), (moderngl.MAX, moderngl.MAX)
        else:
            plane_blend = (moderngl.ONE, moderngl.ONE), (moderngl.MIN, moderngl.MAX)
        # The cap is the nearest segment: "under" puts it in front with "over" blending.
        cap_blend = (((moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA), moderngl.FUNC_ADD)
                     if compositing == "under" else plane_blend)
        vao_planes, vao_cap = self._vao(prog_planes, vbo), self._vao(prog_cap, vbo)
        query = self._query()

        def draw():
            ctx.viewport = (0, 0, camera.width, camera.height)
            targets["planes"].use()
            ctx.blend_func, ctx.blend_equation = plane_blend
            if n_planes:
                vao_planes.render(moderngl.TRIANGLES, vertices=n_planes, first=n_cap)
            targets["color_only"].use()
            targets["index"].use(2)
            ctx.blend_func, ctx.blend_equation = cap_blend
            ctx.enable(moderngl.CULL_FACE)
            ctx.front_face, ctx.cull_face = "ccw", "back"
            vao_cap.render(moderngl.TRIANGLES, vertices=n_cap, first=0)
            ctx.disable(moderngl.CULL_FACE)

        if query is not None:
            with query:
                draw()
        else:
            draw()
        raw = np.frombuffer(targets["color_only"].read(components=4, dtype="f4"), dtype=np.float32)
        image = raw.reshape(camera.height, camera.width, 4)[::-1].copy()
        ctx.disable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.blend_equation = moderngl.FUNC_ADD
        image = _finish(image, compositing)

        self.last_info = {
            "method": method if classify else None, "slicing": slicing, "compositing": compositing,
            "slices": geom["slices"], "planes": geom["planes"], "slab_spacing": geom["delta"],
            "max_slab_length": geom["max_len"], "plane_normal": tuple(geom["normal"].tolist()),
            "first_plane_depth": geom["d0"],
            "stack_axis": "xyz"[geom["axis"]] if slicing == "2d" else None,
            "scalar_range": (lo, hi), "scalar_range_source": range_source,
            "table": info_table, "triangles": (n_cap + n_planes) // 3,
            "lighting": None if lighting is None else {
                "ambient": lighting.ambient, "diffuse": lighting.diffuse,
                "specular": lighting.specular, "shininess": lighting.shininess,
                "light": lighting.light, "light_world": tuple(lighting.direction(camera).tolist())},
            "density": bool(density), "jitter": seed if jitter else None,
            "image_size": (camera.height, camera.width), "target_format": self.target_format,
            "gpu_time_ms": None if query is None else query.elapsed / 1e6,
            "wall_time_ms": 1e3 * (time.perf_counter() - t_start),
        }
        return image

    # -- geometry ----------------------------------------------------------------
    def _geometry(self, volume, camera, slicing, slices, rate):
        box_min, box_max = volume.box_min, volume.box_max
        corners = box_corners(box_min, box_max)
        eye = camera.eye
        if np.all(eye > box_min) and np.all(eye < box_max):
            raise InputError(f"the camera's eye {tuple(np.round(eye, 4).tolist())} is inside volume "
                             f"{volume.name!r}; increase the camera distance")
        view_dir = camera.view_direction
        extent = volume.extent
        geom = {"axis": None}
        if slicing == "3d":
            normal = view_dir
            d_min, d_max = depth_range(box_min, box_max, normal)
            depth = d_max - d_min
            if slices:
                n, delta = slices, depth / slices
            else:
                # A view-independent spacing: turning the view keeps the table (cached).
                delta = min(volume.spacing) / rate
                n = max(1, math.ceil(depth / delta - 1e-9))
            # Centred, so the outer planes stay inside the faces (half offsets when n Δ = depth).
            d0 = 0.5 * (d_min + d_max) - 0.5 * (n - 1) * delta
            planes = n
        else:
            towards = view_dir if camera.projection == "orthographic" else -eye
            axis = int(np.argmax(np.abs(towards)))
            normal = np.zeros(3)
            normal[axis] = 1.0 if towards[axis] >= 0 else -1.0
            n_axis = volume.shape_xyz[axis]
            n = slices or max(1, math.ceil(rate * (n_axis - 1) - 1e-9))
            delta = extent[axis] / n
            # Planes on the data slices strictly inside the box: the front-face slab is the
            # cap's, so no plane ever lies in a face (no coplanar hand-off to decide).
            d0 = -0.5 * extent[axis] + delta
            planes = n - 1
            col, row = _STACK_AXES[axis]
            perm = np.zeros((3, 3))
            perm[0, col] = perm[1, row] = perm[2, axis] = 1.0
            shape = volume.shape_xyz
            geom.update(axis=axis, perm=perm, stack_shape=(shape[col], shape[row], shape[axis]))
        if camera.projection == "orthographic":
            # 3D: the normal is the view direction (exactly 1, so Δ keys the table cache).
            min_cos = 1.0 if slicing == "3d" else float(view_dir @ normal)
        else:
            # Angle to the normal is quasi-convex: its max over the box is at a corner.
            dirs = corners - eye
            min_cos = float(np.min(dirs @ normal / np.linalg.norm(dirs, axis=1)))
            if min_cos <= 1e-6:
                raise InputError("the perspective camera sees the volume's box at more than 90 degrees "
                                 "from the slice normal; increase the camera distance")
        # Near/far from the box corners' view depths, with margin.
        depth_v = (corners - eye) @ view_dir
        span = float(depth_v.max() - depth_v.min())
        near, far = depth_v.min() - 0.01 * span, depth_v.max() + 0.01 * span
        if camera.projection == "perspective":
            near = max(near, 1e-4 * span)
        elif near <= 0:
            raise InputError(f"the orthographic camera's eye is too close to volume {volume.name!r} "
                             "(the box reaches behind it); increase the camera distance")
        full_slab = float(delta / min_cos)
        needed = min(full_slab, self._longest_chord(volume, camera))   # no segment is longer
        exact = slicing == "3d" and camera.projection == "orthographic" and full_slab == needed
        # Otherwise round up to a 2^(1/8) grid so that nearby views share a table.
        max_len = needed if exact else 2.0 ** (math.ceil(8 * math.log2(needed) - 1e-9) / 8)
        geom.update(normal=np.asarray(normal, np.float64), d0=float(d0), delta=float(delta),
                    slices=int(n), planes=int(planes), depths=d0 + delta * np.arange(planes),
                    max_len=max_len, exact_lengths=exact, needed_len=needed,
                    full_slab=full_slab if camera.projection == "orthographic" else None,
                    projection=camera.projection_matrix(float(near), float(far)))
        return geom

    @staticmethod
    def _longest_chord(volume, camera):
        """An upper bound of any pixel ray's length inside the box (no segment is longer).

        Orthographic: ``min_i e_i / |r_i|`` (exact: the chord through the centre).
        Perspective: a ray ``r`` has chord ``<= e_i / |r_i|`` for each axis, and over
        rays towards the box ``|r_i| >= δ_i / D`` with ``δ_i`` the eye's distance to
        the box's slab along axis ``i`` and ``D`` its farthest corner distance.
        """
        extent = volume.extent
        if camera.projection == "orthographic":
            r = np.abs(camera.view_direction)
        else:
            eye = camera.eye
            gap = np.maximum(np.maximum(volume.box_min - eye, eye - volume.box_max), 0.0)
            far = float(np.max(np.linalg.norm(box_corners(volume.box_min, volume.box_max) - eye, axis=1)))
            r = gap / far
        with np.errstate(divide="ignore", invalid="ignore"):
            bounds = np.where(r > 0, extent / np.where(r > 0, r, 1.0), np.inf)
        return float(min(np.min(bounds), np.linalg.norm(extent)))

    # -- GL resources -----------------------------------------------------------
    def _program(self, defines):
        prog = self._programs.get(defines)
        if prog is None:
            vertex, fragment = program_sources("slab", defines)
            prog = self.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
            self._programs[defines] = prog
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

    def _vao(self, prog, vbo):
        key = (prog.glo, vbo.glo)
        vao = self._vaos.get(key)
        if vao is None:
            vao = self.ctx.vertex_array(prog, [(vbo, "3f", "in_pos")])
            self._vaos[key] = vao
        return vao

    def _framebuffer(self, width, height):
        """Colour (RGBA32F/16F) and index (RGBA32F) targets, and framebuffers over them."""
        if self._fbo is None or self._fbo["size"] != (width, height):
            old = self._fbo
            color = self.ctx.texture((width, height), 4, dtype=self.target_format)
            index = self.ctx.texture((width, height), 4, dtype="f4")
            index.filter = (moderngl.NEAREST, moderngl.NEAREST)
            planes = self.ctx.framebuffer(color_attachments=[color, index])
            self._fbo = {"size": (width, height), "color": color, "index": index, "planes": planes,
                         "color_only": self.ctx.framebuffer(color_attachments=[color]),
                         "index_only": self.ctx.framebuffer(color_attachments=[index])}
            if old is not None:
                planes.use()
                _release_targets(old)
        return self._fbo

    def _query(self):
        try:
            return self.ctx.query(time=True)
        except Exception:   # timer queries are optional in some drivers
            return None

    def _check_limits(self, volume, *, stack=False):
        from .volume import check_gl_limits
        # A 2D stack is bound by the 2D and layer limits (checked in _stack_texture), not the 3D one.
        size = max(volume.shape_xyz) if stack else int(self.ctx.info["GL_MAX_3D_TEXTURE_SIZE"])
        check_gl_limits(volume, max_3d_texture_size=size, memory_budget_bytes=self.memory_budget_bytes)

    def _same_volume(self, volume):
        if self._volume_data is not volume.data:
            for tex in [self._volume_tex, self._grad_tex, *self._stacks.values()]:
                if tex is not None:
                    tex.release()
            self._volume_tex, self._grad_tex, self._stacks = None, None, {}
            self._volume_data = volume.data

    def _volume_texture(self, volume):
        self._same_volume(volume)
        if self._volume_tex is None:
            self._check_limits(volume)
            data, dtype = _texture_data(volume)
            tex = self.ctx.texture3d(volume.shape_xyz, 1, data, dtype=dtype, alignment=1)
            _linear_clamped(tex)
            self._volume_tex = tex
        return self._volume_tex

    def _noise_texture(self, seed):
        """The jitter offsets: (64, 64) R32F uniform in [0, 1) from ``default_rng(seed)``, tiled."""
        if self._noise is None or self._noise[0] != seed:
            if self._noise is not None:
                self._noise[1].release()
            noise = jitter_noise(seed)
            tex = self.ctx.texture(noise.shape[::-1], 1, noise, dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._noise = (seed, tex)
        return self._noise[1]

    def _gradient_texture(self, volume):
        """RGB32F node gradients (slicer.gradients), cached with the volume texture."""
        self._same_volume(volume)
        if self._grad_tex is None:
            from .gradients import node_gradients
            nbytes = 12 * int(np.prod(volume.shape_xyz))
            if nbytes > self.memory_budget_bytes:
                raise InputError(f"shading volume {volume.name!r} needs a {nbytes / 2**20:.0f} MiB gradient "
                                 f"texture (12 bytes per voxel), over the renderer's memory budget of "
                                 f"{self.memory_budget_bytes / 2**20:.0f} MiB; downsample the volume or "
                                 "render without lighting")
            grad = node_gradients(volume.data, volume.spacing)
            tex = self.ctx.texture3d(volume.shape_xyz, 3, np.ascontiguousarray(grad), dtype="f4")
            _linear_clamped(tex)
            self._grad_tex = tex
        return self._grad_tex

    def _back_table_texture(self, tf, size, lengths, info):
        """The back-weighted table (preint.lighting) for the main table's TF and lengths."""
        key = ("back", tf.digest(), size, len(lengths), float(lengths[0]), float(lengths[-1]))
        cached = self._tables.get(key)
        if cached is None:
            from preint.lighting import bake_back_weighted
            t0 = time.perf_counter()
            colors, extinction = tf.sample(size)
            back = bake_back_weighted(colors, extinction, lengths=lengths)
            info["back_bake_ms"] = 1e3 * (time.perf_counter() - t0)
            cached = self._cache_table(key, back, lengths, None)
        else:
            self._tables.move_to_end(key)
        return cached[0]

    def _stack_texture(self, volume, axis):
        self._same_volume(volume)
        tex = self._stacks.get(axis)
        if tex is None:
            self._check_limits(volume, stack=True)
            col, row = _STACK_AXES[axis]
            shape = volume.shape_xyz
            limit = int(self.ctx.info["GL_MAX_TEXTURE_SIZE"])
            layers = int(self.ctx.info["GL_MAX_ARRAY_TEXTURE_LAYERS"])
            if max(shape[col], shape[row]) > limit or shape[axis] > layers:
                raise InputError(f"volume {volume.name!r} is too large for a 2D stack along "
                                 f"{'xyz'[axis]} on this GPU (limits {limit} texels, {layers} layers); "
                                 "downsample it or use slicing='3d'")
            # data[z, y, x] -> [layer, row, column].
            zyx = {0: 2, 1: 1, 2: 0}
            arr, dtype = _texture_data(volume, volume.data.transpose(zyx[axis], zyx[row], zyx[col]))
            tex = self.ctx.texture_array((shape[col], shape[row], shape[axis]), 1,
                                         np.ascontiguousarray(arr), dtype=dtype, alignment=1)
            _linear_clamped(tex)
            self._stacks[axis] = tex
        return tex

    def _table_texture(self, tf, table, size, method, length_samples, geom):
        max_len, exact, needed = geom["max_len"], geom["exact_lengths"], geom["needed_len"]
        if table is not None:
            rgba = np.asarray(table.rgba, dtype=np.float32)
            lengths = np.atleast_1d(np.asarray(table.lengths, dtype=np.float64))
            n_len = len(lengths)
            if n_len == 1:
                # Only full slabs of one length (orthographic) can use a 2D table; shorter
                # pieces at the entry/exit are then first order.
                full = geom["full_slab"]
                if full is None or abs(lengths[0] - full) > 1e-6 * full:
                    what = ("vary per pixel (perspective)" if full is None else f"are {full:g} long")
                    raise InputError(
                        f"table= is a 2D table for length {lengths[0]:g} but this frame's slabs "
                        f"{what}; pass a 3D table (length_range up to {needed:g}) or omit table=")
            elif lengths[-1] < needed * (1 - 1e-6):
                raise InputError(
                    f"table= covers lengths up to {lengths[-1]:g} but this frame's segments are up to "
                    f"{needed:g} long; bake with a longer length range or omit table=")
            exact = n_len > 1 and exact and abs(lengths[-1] - needed) <= 1e-6 * needed
            key = ("given", id(table), rgba.shape, float(lengths[0]), float(lengths[-1]))
            info = {"source": "given", "size": int(rgba.shape[1]), "lengths": n_len,
                    "length_range": (float(lengths[0]), float(lengths[-1]))}
        else:
            lengths = np.linspace(max_len / length_samples, max_len, length_samples)
            key = ("baked", tf.digest(), size, method, length_samples, max_len)
            info = {"source": "baked", "size": size, "lengths": length_samples, "method": method,
                    "length_range": (float(lengths[0]), float(lengths[-1]))}
            rgba = None
        info["length_handling"] = _LENGTH_NOTE.format(
            L=len(lengths), exact="orthographic 3D full slabs exact" if exact
            else "lmax rounded up to a 2^(1/8) grid (no segment sits exactly on a node)")
        cached = self._tables.get(key)
        info["cached"] = cached is not None
        if cached is None:
            t0 = time.perf_counter()
            if rgba is None:
                from preint.table import bake_arrays
                colors, extinction = tf.sample(size)
                rgba = np.asarray(bake_arrays(colors, extinction, lengths=lengths, method=method),
                                  dtype=np.float32)
            info["bake_ms"] = 1e3 * (time.perf_counter() - t0)
            # A given table is keyed by id(): keep it alive so that the id is not reused.
            cached = self._cache_table(key, rgba, lengths, table)
        else:
            self._tables.move_to_end(key)
        return cached[0], cached[1], info

    def _cache_table(self, key, rgba, lengths, keep):
        """Upload an (L, n, n, 4) table as a filtered 3D texture and cache it (oldest out).

        Main and back-weighted tables share the cache, which keeps room for both of
        ``_TABLE_CACHE_SIZE`` settings; ``keep`` is held with the entry (a given table).
        """
        n_l, n, _, _ = rgba.shape
        tex = self.ctx.texture3d((n, n, n_l), 4, np.ascontiguousarray(rgba), dtype="f4")
        _linear_clamped(tex)
        cached = (tex, lengths, keep)
        self._tables[key] = cached
        while len(self._tables) > 2 * _TABLE_CACHE_SIZE:
            self._tables.popitem(last=False)[1][0].release()
        return cached

    def _tf_texture(self, tf, size):
        key = (tf.digest(), size)
        tex = self._tf_textures.get(key)
        if tex is None:
            colors, extinction = tf.sample(size)
            texels = np.empty((size, 4), dtype=np.float32)
            texels[:, :3], texels[:, 3] = colors, extinction
            tex = self.ctx.texture((size, 1), 4, texels, dtype="f4")
            _linear_clamped(tex)
            self._tf_textures[key] = tex
            while len(self._tf_textures) > _TABLE_CACHE_SIZE:
                self._tf_textures.popitem(last=False)[1].release()
        else:
            self._tf_textures.move_to_end(key)  # least recently used goes first, as for tables
        return tex


def jitter_noise(seed, size=64):
    """``(size, size)`` float32 jitter offsets in [0, 1) from ``numpy.random.default_rng(seed)``."""
    return np.random.default_rng(seed).random((size, size), dtype=np.float32)


def _texture_data(volume, arr=None):
    """``(array, moderngl dtype)`` to upload; raw = fetched * ``gl_value_scale`` + ``gl_value_offset``.

    uint8 goes up as R16 UNORM (``q * 257``, the same normalised value ``q/255``):
    drivers may filter R8 at 8 bits (llvmpipe does), which quantises the
    interpolated scalar to 1/255 and terraces pre-integrated images.  int16 goes
    up as R16 UNORM of ``v + 32768``.
    """
    arr = volume.data if arr is None else arr
    name = arr.dtype.name
    if name not in _TEXTURE_DTYPES:
        raise InputError(f"volume {volume.name!r} has dtype {name}; convert it to uint8, uint16, "
                         "int16 or float32")
    if name == "uint8":
        return arr.astype(np.uint16) * np.uint16(257), "nu2"
    if name == "int16":
        return (arr.astype(np.int32) + 32768).astype(np.uint16), "nu2"
    return np.ascontiguousarray(arr), _TEXTURE_DTYPES[name]


def _release_targets(targets):
    for key in ("planes", "color_only", "index_only", "color", "index"):
        targets[key].release()


def _linear_clamped(tex):
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = False
    if hasattr(tex, "repeat_z"):
        tex.repeat_z = False


def _set_uniform(prog, name, value):
    """Set a uniform if the compiled program kept it (unused ones are optimised away)."""
    if name not in prog:
        return
    uniform = prog[name]
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 2:
        # numpy is row-major, GLSL matrices column-major.
        uniform.write(np.ascontiguousarray(arr.T, dtype=np.float32).tobytes())
    elif arr.ndim == 1:
        uniform.value = tuple(float(v) for v in arr)
    elif name in _SAMPLERS:
        uniform.value = int(value)
    else:
        uniform.value = float(value)


def _finish(image, compositing):
    """Turn the raw target into the documented result of each compositing mode."""
    if compositing in ("over", "under"):
        return image
    covered = image[..., 3] > 0 if compositing != "xray" else image[..., 2] > 0
    out = np.zeros_like(image)
    if compositing == "xray":
        grey = np.where(image[..., 1] > 0, image[..., 0] / np.maximum(image[..., 1], 1e-30), 0.0)
    else:
        grey = image[..., 0]
    out[..., :3] = np.where(covered, grey, 0.0)[..., None]
    out[..., 3] = covered
    return out


def render(volume, camera, tf, **options):
    """Render one frame with a temporary :class:`Renderer` (see :meth:`Renderer.render`).

    ``ctx=`` and ``target_format=`` go to the renderer; every other keyword to
    :meth:`Renderer.render`.  For many frames keep a :class:`Renderer` instead.
    """
    ctx = options.pop("ctx", None)
    target_format = options.pop("target_format", "f4")
    with Renderer(ctx=ctx, target_format=target_format) as renderer:
        return renderer.render(volume, camera, tf, **options)
