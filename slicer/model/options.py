"""What a frame is asked for: validated, immutable option objects (no GL).

Two groups, each a frozen dataclass checked once on construction, so that the
renderer, the CLI and the viewer share one definition of every option and rule:

* :class:`Sampling`: how rays are cut and composited (method, slicing,
  compositing, slices/rate, jitter/seed, and the :class:`Clipping`: crop box
  and clip planes).
* :class:`Classification`: how scalars become colour and opacity (transfer
  function or table, the baked table's size/method/length count, the scalar
  range, the density model, lighting).

Rules that involve both groups (e.g. lighting needs over/under)
live in :func:`check_compatible`.  Change options with
:func:`dataclasses.replace`, which validates again.  New fields (clip planes,
a crop box, the reconstruction filter, iso values) go here with a default that
keeps today's frames.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from preint.errors import InputError
from preint.table_size import MIN_AUTO_SIZE, auto_lengths, auto_table_size
from preint.tfio import load_tf
from preint.transfer import TransferFunction

from slicer.model.compositing import MODES, mode, mode_names, spoken
from slicer.model.lighting import Lighting

__all__ = ["AUTO", "is_auto", "SAMPLING_AUTO",
           "Sampling", "Classification", "Clipping", "Isosurfaces", "check_compatible", "split_options",
           "METHODS", "CROP_UNITS", "MAX_CLIP_PLANES", "SLICINGS", "COMPOSITING", "SPLITS", "FILTERS",
           "AUTO_TABLE_SIZE", "DEFAULT_LENGTH_SAMPLES", "sized_classification",
           "TABLE_METHODS", "CLASSIFYING", "MAX_ISO_VALUES", "ISO_PALETTE",
           "check_table", "MAX_SLICES", "MAX_RATE", "MAX_TABLE_SIZE", "MAX_LENGTH_SAMPLES",
           "isosurfaces", "DEFAULT_BRICK", "check_brick_size"]

#: The one "not given: the frame chooses" sentinel of every choosable option (``Sampling``'s
#: method, rate, split, bricks, termination and slabs_per_fragment, ``Classification``'s
#: table_size and length_samples), resolved once per frame by
#: :func:`slicer.planning.frameplan.resolve_options`; a value a user gives always wins.
AUTO = "auto"
#: What each ``Sampling`` field left "auto" resolves to
#: (:func:`slicer.planning.frameplan.resolve_sampling`): today the former defaults, so that
#: every frame is unchanged; the quality-target chooser (issue 25) will decide these per
#: frame there.  ``slabs_per_fragment`` resolves on its own
#: (:func:`slicer.planning.frameplan.resolve_slabs_per_fragment`: it depends on the renderer).
SAMPLING_AUTO = {"method": "preint", "rate": 1.0, "split": "none", "bricks": None, "termination": False}
METHODS = ("preint", "riemann")
SLICINGS = ("3d", "2d")
#: The compositing modes' names (:data:`slicer.model.compositing.MODES`, read live: a mode
#: registered there is one here).
COMPOSITING = mode_names()
#: Where pre-integrated segments are cut inside a slab: at the node planes the ray crosses, or not.
SPLITS = ("nodes", "none")
TABLE_METHODS = ("exact", "approx")
#: Reconstruction of the scalar between nodes (docs/filters.md): trilinear, the interpolating
#: cubic B-spline (prefiltered coefficients), or the cubic B-spline of the raw data (smoothing).
FILTERS = ("linear", "cubic", "bspline")
#: ``Classification(table_size=...)`` that sizes the table per TF (:mod:`preint.table_size`).
AUTO_TABLE_SIZE = AUTO
#: The table lengths of ``length_samples="auto"`` (fewer for big auto-sized tables).
DEFAULT_LENGTH_SAMPLES = 32
CROP_UNITS = ("voxel", "world")
#: At most this many clip planes (a crop box adds up to six more half-spaces).
MAX_CLIP_PLANES = 6
#: Compositing modes that classify with a transfer function (the others show the scalar; live).
CLASSIFYING = mode_names(lambda m: m.classifies)
#: Size caps, checked before anything is allocated.  Far above any useful frame (a slab per
#: voxel of a 4096-deep volume at rate 16 is 65536 slabs; tables of 4096 samples or 1024
#: lengths exceed every GPU's 3D texture limit), so they only stop typos and runaway values.
MAX_SLICES = 100_000
MAX_RATE = 1000.0
MAX_TABLE_SIZE = 65_536
MAX_LENGTH_SAMPLES = 4096
#: Brick edge in cells when bricking is asked for without a size (chosen by benchmarks/bench_bricks.py).
DEFAULT_BRICK = 32
#: At most this many iso values (a shader constant: the hit loop unrolls).
MAX_ISO_VALUES = 8
#: The largest adaptive slab multiple (Sampling.adaptive_max; a shader loop bound).
MAX_ADAPTIVE = 64
#: The most slabs one fragment integrates (Sampling.slabs_per_fragment): the shader loops unroll.
MAX_SLABS_PER_FRAGMENT = 16
#: What ``slabs_per_fragment="auto"`` packs (where packing applies): n = 4 took 0.52-0.65 of
#: the unpacked frame time on llvmpipe, n = 8 only 0.50-0.62 with twice the unrolled loop
#: (benchmarks/results/slabs_per_fragment.json).
AUTO_SLABS_PER_FRAGMENT = 4
#: Default surface colours (linear RGB), one per iso value in the order given: a neutral
#: ivory first (one surface), then colours that tell nested surfaces apart.
ISO_PALETTE = ((0.9, 0.88, 0.82), (0.85, 0.35, 0.25), (0.3, 0.55, 0.9), (0.4, 0.8, 0.4),
               (0.9, 0.75, 0.3), (0.7, 0.45, 0.85), (0.35, 0.8, 0.8), (0.6, 0.6, 0.6))


def is_auto(value) -> bool:
    """True for :data:`AUTO` (an option left to the frame), False for any given value (numbers too)."""
    return isinstance(value, str) and value == AUTO


def choice(value, allowed, name):
    """``value`` if it is one of ``allowed``, else :class:`InputError` naming ``name``."""
    if value not in allowed:
        raise InputError(f"{name}={value!r} is not known; choose one of {', '.join(map(repr, allowed))}")
    return value


def whole(value, name, minimum, hint="", maximum=None):
    """``int(value)`` for a whole number in ``[minimum, maximum]`` (bools refused), else :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float, np.floating)) or \
            not math.isfinite(value) or int(value) != value or value < minimum:
        raise InputError(f"{name}={value!r} must be a whole number >= {minimum}{hint}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name}={value!r} is over the limit of {maximum}{hint}; use a smaller value")
    return int(value)


def check_brick_size(value):
    """``int(value)`` for a brick edge of 2 or more cells, else :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
        raise InputError(f"bricks={value!r} must be a whole number of cells >= 2 per brick edge "
                         f"(16 to 128 are useful; {DEFAULT_BRICK} is the measured default) or None "
                         "for unbricked rendering")
    return int(value)


def _flag(value, name):
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name}={value!r} must be True or False")
    return bool(value)


def _numbers(value, count, name, hint):
    """``value`` as ``count`` finite floats (float64 array), else :class:`InputError`."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (count,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name}={value!r} must be {count} finite numbers {hint}")
    return arr


@dataclass(frozen=True)
class Clipping:
    """The visible part of the volume: its box, cut by a crop box and clip planes.

    The region drawn is the convex polyhedron *volume box ∩ crop box ∩ kept half-spaces*
    (docs/conventions.md, "Clipping").  Every ray integrates exactly its chord through it.

    Parameters
    ----------
    crop : (6,) sequence of float, optional
        ``(x0, x1, y0, y1, z0, z1)`` with ``x0 < x1`` etc.  ``crop_units="voxel"``:
        continuous node indices along the volume's own x, y, z axes (node 0 .. n-1;
        ``(0, nx-1, ...)`` is the whole box).  ``"world"``: an axis-aligned box in world
        (patient) coordinates, world units (mm); for an oriented volume it cuts the box
        obliquely.
    crop_units : {"voxel", "world"}
    planes : sequence of (4,) sequences, optional
        Up to :data:`MAX_CLIP_PLANES` planes ``(nx, ny, nz, d)`` in world coordinates:
        the part with ``n · p >= d`` is kept (the normal points into what stays).
        ``n`` need not be unit length; it is normalised (with ``d``).  Build one from a
        point and a normal with :meth:`plane`.
    """

    crop: tuple | None = None
    crop_units: str = "voxel"
    planes: tuple = ()

    def __post_init__(self):
        choice(self.crop_units, CROP_UNITS, "crop_units")
        if self.crop is not None:
            box = _numbers(self.crop, 6, "crop", "(x0, x1, y0, y1, z0, z1)")
            if np.any(box[0::2] >= box[1::2]):
                raise InputError(f"crop={tuple(box.tolist())} needs x0 < x1, y0 < y1 and z0 < z1 "
                                 f"({self.crop_units} units); swap or widen the bounds")
            object.__setattr__(self, "crop", tuple(float(v) for v in box))
        planes = list(self.planes) if self.planes is not None else []
        if len(planes) > MAX_CLIP_PLANES:
            raise InputError(f"planes has {len(planes)} clip planes; at most {MAX_CLIP_PLANES} "
                             "are supported (use crop= for a box)")
        out = []
        for i, plane in enumerate(planes):
            q = _numbers(plane, 4, f"planes[{i}]", "(nx, ny, nz, d): normal and offset, world units")
            norm = float(np.linalg.norm(q[:3]))
            if norm == 0.0:
                raise InputError(f"planes[{i}]={tuple(q.tolist())} has a zero normal; give the "
                                 "direction (nx, ny, nz) that points into the kept part")
            out.append(tuple(float(v) for v in q / norm))
        object.__setattr__(self, "planes", tuple(out))

    @staticmethod
    def plane(point, normal):
        """``(nx, ny, nz, d)`` of the plane through ``point`` keeping the side ``normal`` points to."""
        n = _numbers(normal, 3, "normal", "(nx, ny, nz)")
        p = _numbers(point, 3, "point", "(x, y, z), world units")
        return tuple(float(v) for v in n) + (float(n @ p),)

    @property
    def active(self) -> bool:
        """True when something is cut (a crop box or at least one plane)."""
        return self.crop is not None or bool(self.planes)


@dataclass(frozen=True)
class Isosurfaces:
    """Surfaces where the scalar crosses given values (``compositing="iso"``).

    Parameters
    ----------
    values : float or (K,) sequence of float
        Iso values in the data's own units (raw scalars, like a TF's domain in
        ``"data"`` units: Hounsfield units for a CT), 1 to :data:`MAX_ISO_VALUES`,
        finite and distinct.  A frame refuses values outside its scalar range
        (there is no surface there); a transfer function, if given, plays no part.
    colors : (K, 3) or (3,) sequence of float, optional
        Linear RGB in [0, 1] per value (one colour: all); default :data:`ISO_PALETTE` in order.
    opacities : float or (K,) sequence of float, optional
        Opacity in [0, 1] per value (one number: all); default 1, so the first
        surface a ray meets covers everything behind it.  Below 1, surfaces are
        composited in depth order along each ray.

    Notes
    -----
    A ray meets a surface where its scalar, linear within each slab between the
    slab's end samples, passes the value (Engel et al. 2001); the hit is shaded
    with Blinn-Phong from the gradient there (docs/isosurfaces.md).
    """

    values: object = ()
    colors: object = None
    opacities: object = None

    def __post_init__(self):
        values = np.atleast_1d(_finite_array(self.values, "iso values", "(data units)"))
        if values.ndim != 1 or not 1 <= len(values) <= MAX_ISO_VALUES:
            raise InputError(f"iso values={self.values!r} must be 1 to {MAX_ISO_VALUES} numbers "
                             "(data units); give fewer iso values")
        if len(np.unique(values)) != len(values):
            raise InputError(f"iso values={tuple(values.tolist())} repeat a value; give each "
                             "surface once")
        k = len(values)
        if self.colors is None:
            colors = np.array([ISO_PALETTE[i % len(ISO_PALETTE)] for i in range(k)])
        else:
            colors = _finite_array(self.colors, "iso colors", "(r, g, b) per value, each in [0, 1]")
            if colors.shape in ((3,), (1, 3)):          # one colour for every value
                colors = np.repeat(colors.reshape(1, 3), k, axis=0)
            if colors.shape != (k, 3) or np.any((colors < 0) | (colors > 1)):
                raise InputError(f"iso colors={self.colors!r} must be one or {k} (r, g, b) colours "
                                 "with components in [0, 1] (one per iso value)")
        opac = np.ones(k) if self.opacities is None else \
            _finite_array(self.opacities, "iso opacities", "in [0, 1]")
        opac = np.full(k, float(opac)) if opac.ndim == 0 else opac
        if opac.shape != (k,) or np.any((opac < 0) | (opac > 1)):
            raise InputError(f"iso opacities={self.opacities!r} must be one number or {k} numbers "
                             "in [0, 1], one per iso value")
        object.__setattr__(self, "values", tuple(float(v) for v in values))
        object.__setattr__(self, "colors", tuple(tuple(float(c) for c in row) for row in colors))
        object.__setattr__(self, "opacities", tuple(float(a) for a in opac))

    def __len__(self):
        return len(self.values)

    def check_range(self, lo, hi, *, source="the scalar range"):
        """Raise :class:`InputError` unless every value lies in ``[lo, hi]`` (where surfaces can be)."""
        outside = [v for v in self.values if not lo <= v <= hi]
        if outside:
            raise InputError(f"iso value(s) {', '.join(f'{v:g}' for v in outside)} lie outside "
                             f"{source} [{lo:g}, {hi:g}], so no surface can be found there; give "
                             "values in the data's units inside that range")


def _finite_array(value, name, hint):
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise InputError(f"{name}={value!r} must be finite numbers {hint}")
    return arr


def isosurfaces(value):
    """``value`` as :class:`Isosurfaces`: None, an Isosurfaces, or the iso value(s) alone."""
    if value is None or isinstance(value, Isosurfaces):
        return value
    return Isosurfaces(values=value)


@dataclass(frozen=True)
class Sampling:
    """How a frame cuts its rays into segments and composites them.

    Parameters
    ----------
    method : {"preint", "riemann"} or "auto"
        Classification of each slab: pre-integrated table or front-sample Riemann.
        "auto" (default, :data:`AUTO`): chosen per frame; today "preint".
    slicing : {"3d", "2d"}
        View-aligned planes through a 3D texture, or object-aligned 2D stacks.
    compositing : {"over", "under", "mip", "minip", "xray", "iso"}
        See :mod:`slicer.engine.renderer` for what each writes; "iso" draws the
        surfaces of ``Classification.iso`` (3D slicing).
    slices : int, optional
        Slabs across the box's depth along the plane normal; overrides ``rate``
        (given or "auto": a frame with ``slices`` ignores ``rate``).
    rate : float or "auto"
        Without ``slices``: 3d uses the spacing ``min(spacing) / rate``; 2d uses
        ``ceil(rate * (n_axis - 1))`` slabs (1.0 = the data slices).  "auto" (default):
        chosen per frame; today 1.0.
    jitter : bool
        Stochastic jittering of the segments' starts (see :mod:`slicer.engine.renderer`).
    seed : int
        Seed of the jitter noise.
    clipping : Clipping, optional
        Crop box and clip planes; None (or an empty :class:`Clipping`) draws the whole box.
    split : {"nodes", "none"} or "auto"
        "auto" (default): chosen per frame; today "none".  Pre-integration and "iso"
        only: "nodes" cuts each slab where its ray crosses a node plane (an integer
        voxel coordinate on some axis, where the trilinear scalar has a kink) and
        composites the pieces, each looked up with the table's length axis (iso: each searched for hits); "none" integrates the
        slab as one linear segment.
    bricks : int, None or "auto"
        Brick edge in cells (3D slicing): the volume is drawn as bricks on node
        planes in visibility order, with the same segments as unbricked
        (:mod:`slicer.planning.bricks`).  None: unbricked.  "auto" (default): chosen
        per frame; today None (a streamed frame then picks its edge as with None).
    skip_empty : bool
        With bricks, draw nothing for bricks whose scalars map to zero
        extinction (over/under), or sit at the range's bottom ("xray", "mip")
        or top ("minip"): the image does not change.
    termination : bool or "auto"
        "auto" (default): chosen per frame; today False.  Early ray termination
        ("over"/"under"): planes front to back, pixels whose opacity reached
        ``1 - termination_epsilon`` marked every ``termination_every`` slices and not shaded further (:mod:`slicer.gl.termination`).
    termination_epsilon : float
        In (0, 1); the most a terminated pixel may leave out (default 1/512).
    termination_every : int
        Slices drawn between two marking passes.
    streaming : bool, optional
        3D slicing: draw brick by brick from per-brick window textures (brick nodes plus
        an apron) held in a least-recently-used cache within ``Renderer.memory_budget_bytes``
        (:mod:`slicer.gl.streaming`; the same image as from one texture).  None (default):
        only when the volume or its gradient texture (a cubic frame: its coefficient
        texture) does not fit one texture (the budget, the driver's per-texture cap,
        ``GL_MAX_3D_TEXTURE_SIZE``); True: always; False: never (a volume that does not
        fit is refused).  Cubic frames stream coefficient windows, prefiltered per window
        with a halo (docs/filters.md, "Streamed and block frames").  Streamed frames are bricked
        (``bricks``, default :data:`DEFAULT_BRICK`, lowered to fit the 3D
        texture limit when not given).
    filter : {"linear", "cubic", "bspline"}
        Reconstruction of the scalar between nodes (3D slicing; docs/filters.md).
        "linear": trilinear (the texture's own filtering).  "cubic": the
        interpolating cubic B-spline (through the data at every node; its
        coefficients come from :func:`slicer.numeric.prefilter.prefilter` and go up as a
        float32 texture), evaluated with 8 trilinear fetches, gradients
        (lighting) from the same spline (central differences one node apart).
        "bspline": the cubic B-spline of the raw data without the prefilter, a
        smoothing (it does not pass through the nodes; noise and edges are softened).
    level : int, optional
        A multiscale volume's pyramid level to draw (0 finest; ``Volume.levels``).
        None: the level whose voxels project to about one pixel (:mod:`slicer.planning.lod`).
    texel_exact : bool
        ``filter="linear"``, 3D slicing: trilinear filtering in the shader (8 texel
        fetches blended with float32 weights) instead of the texture unit.  The image then
        does not depend on which texture holds the data: streamed bricks and block renders
        (:mod:`slicer.gl.streaming`, :mod:`slicer.engine.distributed`) give the in-memory frame bit
        for bit, where the texture unit's rounding of window coordinates moves them by
        1e-6..8e-5 (docs/bricks.md, "Streaming"); GPUs' 8-bit filter weights are avoided
        too.  Measured 1.4-1.6x the frame time on llvmpipe (benchmarks/bench_texel_exact.py; more on GPUs).
    adaptive : float, optional
        Adaptive per-brick slab spacing (needs ``bricks``; :mod:`slicer.planning.adaptive`): each brick
        draws every ``m``-th plane, ``m`` the largest power of two up to ``adaptive_max`` whose
        error bound stays under this tolerance, in optical depth per segment
        (``m Δ (τ_max - τ_min)`` and ``m Δ τ_max Δc`` over the brick's scalar range; "xray":
        the same with the normalised scalar for τ; "mip"/"minip": the brick's range of the
        normalised scalar; "iso": a brick holding no iso value).  None (default): uniform
        spacing, today's frames.
    adaptive_max : int
        The largest slab multiple ``m`` (a power of two, 1 to 64; default 8).
    slabs_per_fragment : int or "auto"
        Slabs integrated per fragment (1 to 16; 1 draws every plane).  "auto" (default):
        4 (``AUTO_SLABS_PER_FRAGMENT``); 1 with ``adaptive`` and with ``texel_exact`` (whose
        streamed frames are the in-memory ones bit for bit only unpacked), and with a
        ``Renderer(fragment_main=...)``; ``FramePlan.slabs_per_fragment`` is the number used
        (:func:`slicer.planning.frameplan.resolve_slabs_per_fragment`).  ``n > 1``
        draws every ``n``-th plane and each fragment integrates its ``n`` slabs one by one,
        cut where the planes not drawn lie (each slab's back sample is the next one's front):
        the same slabs and image as ``n = 1`` (to float rounding) for ``n + 1`` scalar
        fetches instead of ``2 n`` and one fragment's fixed cost (rasterisation, set-up,
        blending) instead of ``n``.  Every method and compositing mode, 3D and 2D, bricks,
        skipping, streaming (windows reach n slabs further) and termination (marked every
        ``termination_every`` slabs), block renders; not with ``adaptive``.  Measured at n = 4 on llvmpipe: 0.52-0.65
        of the frame time (MIP 0.43; split="nodes" 0.87), the image within 1e-4
        (benchmarks/bench_slabs_per_fragment.py, docs/slabs.md).

    Notes
    -----
    "auto" (:data:`AUTO`) means "not given": validation here refuses only given values
    (e.g. ``termination=True`` with a mode that does not terminate), and
    :func:`slicer.planning.frameplan.resolve_sampling` replaces every "auto" once per frame
    (the renderer, :func:`slicer.planning.frameplan.plan`, the viewer and the CLI read the
    resolved values).  Today each resolves to the former default, so frames are unchanged.
    """

    method: str = AUTO
    slicing: str = "3d"
    compositing: str = "over"
    slices: int | None = None
    rate: float | str = AUTO
    jitter: bool = False
    seed: int = 0
    clipping: Clipping | None = None
    split: str = AUTO
    bricks: int | str | None = AUTO
    skip_empty: bool = True
    termination: bool | str = AUTO
    termination_epsilon: float = 1.0 / 512.0
    termination_every: int = 16
    streaming: bool | None = None
    filter: str = "linear"
    level: int | None = None
    texel_exact: bool = False
    adaptive: float | None = None
    adaptive_max: int = 8
    slabs_per_fragment: int | str = AUTO

    def __post_init__(self):
        if not is_auto(self.method):
            choice(self.method, METHODS, "method")
        choice(self.filter, FILTERS, "filter")
        if self.filter != "linear" and self.slicing != "3d":
            raise InputError(f"filter={self.filter!r} works with slicing='3d' (2D stacks filter "
                             "bilinearly within a layer); use slicing='3d' or filter='linear'")
        if not is_auto(self.split):
            choice(self.split, SPLITS, "split")
        choice(self.slicing, SLICINGS, "slicing")
        choice(self.compositing, COMPOSITING, "compositing")
        if self.slices is not None:
            object.__setattr__(self, "slices",
                               whole(self.slices, "slices", 1, " (slabs across the volume's depth)",
                                     MAX_SLICES))
        self._check_rate()
        object.__setattr__(self, "jitter", _flag(self.jitter, "jitter"))
        object.__setattr__(self, "seed", whole(self.seed, "seed", 0, " (the jitter noise seed)"))
        if self.clipping is not None and not isinstance(self.clipping, Clipping):
            raise InputError(f"clipping must be a slicer.Clipping or None, got "
                             f"{type(self.clipping).__name__}; build one with Clipping(crop=..., planes=...)")
        if self.bricks is not None and not is_auto(self.bricks):
            object.__setattr__(self, "bricks", check_brick_size(self.bricks))
            if self.slicing != "3d":
                raise InputError("bricks work with slicing='3d' (2D stacks stay unbricked); "
                                 "drop bricks= or use slicing='3d'")
        object.__setattr__(self, "skip_empty", _flag(self.skip_empty, "skip_empty"))
        if self.level is not None:
            object.__setattr__(self, "level", whole(self.level, "level", 0, " (a pyramid level, 0 finest)"))
        self._check_termination()
        self._check_streaming()
        self._check_texel_exact()
        self._check_adaptive()
        self._check_slabs_per_fragment()
        self._check_mode()

    def _check_rate(self):
        # Given with slices, a rate is checked and kept but not drawn (slices wins).
        rate = self.rate
        if is_auto(rate):
            return
        if isinstance(rate, (bool, np.bool_)) or \
                not isinstance(rate, (int, float, np.integer, np.floating)) or \
                not math.isfinite(rate) or rate <= 0:
            raise InputError(f"rate={rate!r} must be a finite number > 0 (slabs per voxel)")
        if rate > MAX_RATE:
            raise InputError(f"rate={rate!r} is over the limit of {MAX_RATE:g} slabs per voxel; "
                             "use a smaller rate (or slices=N)")
        object.__setattr__(self, "rate", float(rate))

    def _check_slabs_per_fragment(self):
        if is_auto(self.slabs_per_fragment):
            return
        n = whole(self.slabs_per_fragment, "slabs_per_fragment", 1,
                  ' (slabs integrated per fragment; 1 draws every plane; or "auto")', MAX_SLABS_PER_FRAGMENT)
        object.__setattr__(self, "slabs_per_fragment", n)
        if n > 1 and self.adaptive is not None:
            raise InputError(f"slabs_per_fragment={n} does not combine with adaptive={self.adaptive:g} "
                             "(adaptive bricks choose their own planes); drop one of them")

    def _check_texel_exact(self):
        object.__setattr__(self, "texel_exact", _flag(self.texel_exact, "texel_exact"))
        if self.texel_exact and (self.slicing != "3d" or self.filter != "linear"):
            raise InputError(f"texel_exact=True works with slicing='3d' and filter='linear' (got "
                             f"slicing={self.slicing!r}, filter={self.filter!r}): the cubic filters "
                             "and 2D stacks filter on their own; drop texel_exact or change them")

    def _check_adaptive(self):
        m = self.adaptive_max
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, (int, np.integer)) or \
                not 1 <= m <= MAX_ADAPTIVE or m & (m - 1):
            raise InputError(f"adaptive_max={m!r} must be a power of two from 1 to {MAX_ADAPTIVE} "
                             "(the most planes a brick may step over; default 8)")
        object.__setattr__(self, "adaptive_max", int(m))
        tol = self.adaptive
        if tol is None:
            return
        if isinstance(tol, (bool, np.bool_)) or not isinstance(tol, (int, float, np.integer, np.floating)) \
                or not math.isfinite(tol) or tol <= 0:
            raise InputError(f"adaptive={tol!r} must be a finite tolerance > 0 (optical depth per "
                             "segment, e.g. 0.01) or None for uniform spacing")
        object.__setattr__(self, "adaptive", float(tol))
        unbricked = self.bricks is None or is_auto(self.bricks)     # "auto" resolves to None today
        refused = [(unbricked, "bricks=None", "it spaces planes per brick; give bricks=N"),
                   (self.jitter, "jitter=True", "drop jitter"),
                   (self.streaming is True, "streaming=True", "drop streaming"),
                   (self.cubic, f"filter={self.filter!r}", "use filter='linear'"),
                   (self.split == "nodes", "split='nodes'", "use split='none'")]
        for bad, what, fix in refused:
            if bad:
                raise InputError(f"adaptive={tol:g} does not combine with {what} (docs/bricks.md, "
                                 f"\"Adaptive per-brick spacing\"); {fix} or drop adaptive")

    def _check_streaming(self):
        if self.streaming is None:
            return
        if not isinstance(self.streaming, (bool, np.bool_)):
            raise InputError(f"streaming={self.streaming!r} must be True, False or None (stream only "
                             "when the volume does not fit one texture)")
        object.__setattr__(self, "streaming", bool(self.streaming))
        if self.streaming and self.slicing != "3d":
            raise InputError("streaming=True works with slicing='3d' (2D stacks are not bricked); "
                             "drop streaming or use slicing='3d'")

    def _check_termination(self):
        if not is_auto(self.termination):       # "auto" is not given: refused only as True below
            object.__setattr__(self, "termination", _flag(self.termination, "termination"))
        eps = self.termination_epsilon
        if isinstance(eps, (bool, np.bool_)) or not isinstance(eps, (int, float, np.floating)) or \
                not 0 < eps < 1:
            raise InputError(f"termination_epsilon={eps!r} must be a number in (0, 1) (the opacity "
                             "left out at a terminated pixel; default 1/512)")
        object.__setattr__(self, "termination_epsilon", float(eps))
        object.__setattr__(self, "termination_every",
                           whole(self.termination_every, "termination_every", 1,
                                 " (slices between two marking passes)"))
        if self.termination is True and self.mode.termination is None:
            modes = _modes_with(lambda m: m.termination is not None)
            raise InputError(f"termination works with compositing {modes}, not "
                             f"{self.compositing!r}; drop termination or change compositing")

    def _check_mode(self):
        """Refuse what the compositing mode's row says its shader and plan do not do."""
        m = self.mode
        given_bricks = self.bricks is not None and not is_auto(self.bricks)
        refused = [(not m.bricks and given_bricks, f"bricks={self.bricks!r}", "drop bricks"),
                   (not m.bricks and self.streaming is True, "streaming=True", "drop streaming"),
                   (not m.pack and self.slabs_per_fragment not in (AUTO, 1),
                    f"slabs_per_fragment={self.slabs_per_fragment!r}", "use slabs_per_fragment=1"),
                   (m.adaptive is None and self.adaptive is not None, f"adaptive={self.adaptive!r}",
                    "drop adaptive")]
        for bad, what, fix in refused:
            if bad:
                raise InputError(f"compositing={m.name!r} does not combine with {what}; {fix} or "
                                 "change compositing")

    @property
    def mode(self):
        """The compositing mode's row (:class:`slicer.model.compositing.Mode`)."""
        return mode(self.compositing)

    @property
    def classifies(self) -> bool:
        """True for "over"/"under" (a transfer function classifies the scalar)."""
        return self.mode.classifies

    @property
    def cubic(self) -> bool:
        """True where the scalar is a cubic B-spline ("cubic" or "bspline")."""
        return self.filter != "linear"

    def value(self, name):
        """Field ``name``, or where it is "auto" its value without a frame (:data:`SAMPLING_AUTO`)."""
        value = getattr(self, name)
        return SAMPLING_AUTO[name] if is_auto(value) else value

    @property
    def splits(self) -> bool:
        """True where ``split`` applies: pre-integrated over/under (table pieces), or iso (hit pieces).

        Like :attr:`node_split`, read with "auto" as :meth:`value` reads it.
        """
        pieces = self.mode.pieces
        return pieces == "hits" or pieces == "table" and self.value("method") == "preint"

    @property
    def node_split(self) -> bool:
        """True where segments are cut at node planes (split="nodes": pre-integrated over/under, or iso)."""
        return self.value("split") == "nodes" and self.splits


@dataclass(frozen=True)
class Classification:
    """How scalars become colour and extinction.

    Parameters
    ----------
    tf : preint.transfer.TransferFunction, optional
        None only for "mip", "minip" and "xray".
    table : preint.table.PreintTable, optional
        A table to use instead of baking; its domain is the scalar range.
    table_size, table_method, length_samples
        Size ``n``, method ("exact" or "approx") and length count ``L`` of the
        table the renderer bakes.  ``table_size="auto"`` (default): chosen per TF from
        its narrowest feature, 256 for smooth TFs up to 1024 for narrow peaks
        (:mod:`preint.table_size`; ``FrameInfo.table.size_rule`` says why).
        ``length_samples="auto"`` (default): :data:`DEFAULT_LENGTH_SAMPLES` (32), fewer
        for an auto-sized table where ``n² L`` would pass 2²³ texels; a number is kept
        as given.  The Riemann TF texture has ``table_size`` samples too.
    scalar_range : None, "data" or (lo, hi)
        The scalars the TF spans (:meth:`slicer.model.volume.Volume.resolve_range`).
    density : bool
        Extinction times the normalised scalar (:func:`slicer.model.lighting.density_tf`).
    lighting : slicer.model.lighting.Lighting, optional
        Blinn-Phong shading (docs/lighting.md); None: unshaded ("iso": the
        default :class:`~slicer.model.lighting.Lighting`, surfaces are always shaded).
    iso : Isosurfaces, float or sequence of float, optional
        The surfaces of ``compositing="iso"`` (values alone: default colours and
        opacities); None otherwise.
    """

    tf: object = None
    table: object = None
    table_size: int | str = AUTO
    table_method: str = "exact"
    length_samples: int | str = AUTO
    scalar_range: object = None
    density: bool = False
    lighting: object = None
    iso: object = None

    def __post_init__(self):
        object.__setattr__(self, "tf", _transfer_function(self.tf))
        object.__setattr__(self, "iso", isosurfaces(self.iso))
        choice(self.table_method, TABLE_METHODS, "table_method")
        if self.table_size != AUTO_TABLE_SIZE:
            object.__setattr__(self, "table_size",
                               whole(self.table_size, "table_size", 2,
                                     " (TF samples of the table) or 'auto'", MAX_TABLE_SIZE))
        if not is_auto(self.length_samples):
            object.__setattr__(self, "length_samples",
                               whole(self.length_samples, "length_samples", 2,
                                     " (lengths in the 3D table) or 'auto'", MAX_LENGTH_SAMPLES))
        object.__setattr__(self, "density", bool(self.density))
        if self.lighting is not None:
            if not isinstance(self.lighting, Lighting):
                raise InputError(f"lighting must be a slicer.model.lighting.Lighting or None, got "
                                 f"{type(self.lighting).__name__}; build one with Lighting(...)")
        if self.table is not None:
            if self.lighting is not None:
                raise InputError("lighting cannot be combined with table= (the back-weighted table "
                                 "is baked from the TF); omit table=")
            if self.density:
                raise InputError("density=True cannot be combined with table= (it changes the TF "
                                 "before baking); omit table= or density")
            if self.scalar_range is not None:
                raise InputError("scalar_range cannot be combined with table= (the table's domain is "
                                 "the scalar range); pass one of them")
            check_table(self.table, self.tf)


def sized_classification(cls):
    """``(cls with a whole table_size, the rule or None)``: ``table_size="auto"`` resolved.

    The size follows the TF (:func:`preint.table_size.auto_table_size`); a frame with no
    TF to size, or a given table, keeps :data:`preint.table_size.MIN_AUTO_SIZE`.  Live
    tables (the viewer, notebooks) size the same way, so that they show what an offscreen
    render of the same TF shows: edits re-bake in place while the size stays (the sizes are
    coarse: 256, 512, 1024) and bake anew when a peak narrows past a size.
    """
    auto_l = is_auto(cls.length_samples)
    if cls.table_size != AUTO_TABLE_SIZE:
        return (replace(cls, length_samples=DEFAULT_LENGTH_SAMPLES) if auto_l else cls), None
    if cls.tf is None or cls.table is not None:
        n, why = MIN_AUTO_SIZE, "auto: no TF to size"
    else:
        n, why = auto_table_size(cls.tf)
    lengths = auto_lengths(n, DEFAULT_LENGTH_SAMPLES) if auto_l else cls.length_samples
    return replace(cls, table_size=n, length_samples=lengths), why


def _transfer_function(tf):
    """``tf`` as a TransferFunction: None, a TransferFunction, or a preset name / file path."""
    if tf is None or isinstance(tf, TransferFunction):
        return tf
    if isinstance(tf, (str, bytes)) or hasattr(tf, "__fspath__"):
        return load_tf(tf.decode() if isinstance(tf, bytes) else tf)
    raise InputError(f"tf must be a preint TransferFunction, a preset name (e.g. 'ramp') or a TF file "
                     f"path, got {type(tf).__name__}; load one with preint.tfio.load_tf")


def check_table(table, tf=None, *, where="table"):
    """Raise :class:`InputError` unless ``table`` is a valid PreintTable made from ``tf`` (if given).

    Values: finite, alpha in [0, 1], colour within what the table's method allows
    (:func:`preint.table.check_values`).  A TF given with the table must be the one it was
    baked from (the ``tf_sha256`` the bake records in the table's metadata); otherwise the
    frame's report would name a TF that was not used.
    """
    from preint.table import PreintTable           # deferred: preint.table imports Numba

    if not isinstance(table, PreintTable):
        raise InputError(f"table must be a preint.table.PreintTable, got {type(table).__name__}; "
                         "load one with PreintTable.load(path) or bake one with preint.table.bake(tf)")
    _check_values(table.rgba, method=table.method, where=where)
    if tf is not None:
        baked_from = table.metadata.get("tf_sha256")
        if baked_from is None:
            raise InputError(f"{where} does not record the TF it was baked from, so tf "
                             f"{tf.name or tf.source!r} cannot be checked against it; drop tf "
                             "(--tf: the table alone defines the classification) or re-bake the table")
        if baked_from != tf.digest():
            raise InputError(f"{where} was baked from TF {table.metadata.get('tf_name') or '?'!r}, "
                             f"not from tf {tf.name or tf.source!r} (their digests differ); drop tf "
                             "(--tf) or re-bake the table from it")


def _check_values(rgba, *, method, where):
    try:
        # deferred: preint.table imports Numba; its table validator, where present
        from preint.table import check_values
    except ImportError:
        check_values = _check_values_here
    check_values(rgba, method=method, where=where)


def _check_values_here(rgba, *, method, where):
    """Slicer-side fallback of :func:`preint.table.check_values` (older preint)."""
    rgba = np.asarray(rgba)
    alpha, colour = rgba[..., 3], rgba[..., :3]
    bad = [(not np.isfinite(rgba).all(), "has entries that are not finite (NaN or infinite)"),
           (bool(((alpha < 0) | (alpha > 1)).any()), "has alpha outside [0, 1]"),
           (bool((colour < 0).any()), "has negative premultiplied colour"),
           (method == "exact" and bool((colour > alpha[..., None] + 1e-6).any()),
            "has premultiplied colour above its alpha (values up to 255: an 8-bit table?)")]
    for is_bad, what in bad:
        if is_bad:
            raise InputError(f"{where} {what}; re-bake the table with preint")


def check_compatible(classification, sampling):
    """Raise :class:`InputError` where the two option groups cannot make one frame."""
    c, s = classification, sampling
    if c.table is not None and s.method not in ("preint", AUTO):     # "auto" resolves to "preint"
        raise InputError(f"table= is a pre-integration table and method={s.method!r} would ignore "
                         "it; use method='preint' or omit table=")
    if c.tf is None and c.table is None and s.classifies:
        grey = spoken([m.name for m in MODES.values() if m.grey], "or", quote=True)
        raise InputError(f"compositing={s.compositing!r} needs a transfer function (tf); "
                         f"pass one, or use compositing {grey}")
    if s.mode.iso:
        _check_iso(c, s)
    elif c.iso is not None:
        raise InputError(f"iso= draws surfaces only with compositing='iso', not {s.compositing!r}; "
                         "use compositing='iso' (--compositing iso) or drop iso")
    elif c.lighting is not None and s.mode.lighting is None:
        modes = _modes_with(lambda m: m.lighting == "optional")
        raise InputError(f"lighting works with compositing {modes}, not {s.compositing!r}; "
                         "drop lighting or change compositing")


def _modes_with(keep):
    """``'over'/'under'``: the modes whose row passes ``keep`` (for messages)."""
    return "/".join(repr(m.name) for m in MODES.values() if keep(m))


def _check_iso(c, s):
    name = s.compositing
    if c.iso is None:
        raise InputError(f"compositing={name!r} needs iso values: pass iso=VALUE(S) or "
                         "iso=Isosurfaces(values=..., colors=..., opacities=...) (--iso V)")
    if s.slicing != "3d":
        raise InputError(f"compositing={name!r} needs slicing='3d' (its surfaces are shaded from the "
                         "3D gradient texture); use slicing='3d'")
    if c.table is not None:
        raise InputError(f"compositing={name!r} uses no pre-integration table; omit table=")


_SAMPLING_NAMES = frozenset(f.name for f in fields(Sampling))
_CLASSIFICATION_NAMES = frozenset(f.name for f in fields(Classification)) - {"tf"}


def split_options(tf, **options):
    """``(Classification, Sampling)`` from the keyword options of :func:`slicer.render`.

    Sampling is validated first, then classification, so an error names the
    first bad option as the keyword call always did.
    """
    unknown = set(options) - _SAMPLING_NAMES - _CLASSIFICATION_NAMES
    if unknown:
        known = ", ".join(sorted(_SAMPLING_NAMES | _CLASSIFICATION_NAMES))
        raise InputError(f"unknown render option(s) {', '.join(sorted(unknown))}; known: {known}")
    sampling = Sampling(**{k: v for k, v in options.items() if k in _SAMPLING_NAMES})
    classification = Classification(tf=tf, **{k: v for k, v in options.items()
                                               if k in _CLASSIFICATION_NAMES})
    return classification, sampling
