"""The GL-free plan of a frame: planes, segments, lengths and projection (numpy only).

Everything is computed in the volume's *box frame* (``Volume.box_to_world``:
axis-aligned, centred on the box): the camera's eye, view direction and light
are taken there by the inverse rigid map (lengths and angles are kept), and the
proxy geometry is rasterised with ``MVP = P · V_world · box_to_world`` so that
the picture is the world camera's view, reflections included.  For unoriented
volumes the box frame is the world.

Segment cuts (the one mechanism, mirrored by ``segment_cut`` in
``shaders/slab.glsl``): a plane fragment's segment starts at its plane (or
``j Δ`` behind it with jitter) and ends at the next plane or the box exit,
whichever comes first; the cap's (entry) segment starts at the box entry and
ends at the first plane drawn at its pixel (or the exit).  A segment longer
than the table's last length node (only the jittered cap: up to ``2 ℓmax``) is
split into :attr:`FramePlan.cap_pieces` equal pieces, each looked up with the
table's length axis and composited with "over".  Brick faces and node planes
are further cuts of the same kind: each ends or splits a segment; they go into
:func:`segment_cuts` and the shader's ``segment_cut``.

Clipping (:mod:`slicer.planning.clipping`): the crop box, the clip planes and the near plane
(the eye may be inside the volume) make the visible region a convex polyhedron.
The slice polygons are cut to it (:func:`slicer.planning.proxy.clip_polygons`), the cap is
its front-facing boundary (:func:`slicer.planning.proxy.convex_polyhedron`), and every
segment ends at ``min(next plane, exit of the region)``: a slab cut by a plane is a
shorter segment, looked up with the table's length axis like any other.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from preint.errors import InputError

from slicer.planning.clipping import Region, frustum_halfspaces, region
from slicer.planning.proxy import (box_corners, box_triangles, clip_polygons, convex_polyhedron, depth_range,
                    face_triangles, fan_triangles, slice_polygons)
from slicer.model.options import AUTO_SLABS_PER_FRAGMENT, MAX_SLICES, SAMPLING_AUTO, is_auto, sized_classification

__all__ = ["FramePlan", "BoxView", "ResolvedOptions", "plan", "box_view", "longest_chord", "table_lengths",
           "segment_cuts", "resolve_options", "resolve_sampling", "resolve_slabs_per_fragment", "STACK_AXES"]

#: Layer axis -> (column axis, row axis) of a 2D stack; layers are slices perpendicular to it.
STACK_AXES = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


@dataclass(frozen=True)
class BoxView:
    """The camera seen from the box frame.

    ``eye``, ``view_direction`` and ``basis`` (right, up, back) are the world
    camera's, mapped by the inverse of ``box_to_world``; ``mirrored`` is True
    when that map reflects (screen winding flips).
    """

    eye: np.ndarray
    view_direction: np.ndarray
    basis: tuple
    box_to_world: np.ndarray
    mirrored: bool

    def to_box(self, vectors):
        """World direction vectors ``(..., 3)`` in the box frame (rotation only)."""
        return np.asarray(vectors, dtype=np.float64) @ self.box_to_world[:3, :3]

    def points_to_box(self, points):
        """World points ``(..., 3)`` in the box frame."""
        return (np.asarray(points, dtype=np.float64) - self.box_to_world[:3, 3]) @ self.box_to_world[:3, :3]


def box_view(volume, camera) -> BoxView:
    """The camera's eye, view direction and basis in ``volume``'s box frame."""
    m = volume.box_to_world
    if not volume.oriented:     # the identity: keep today's numbers bit for bit
        return BoxView(camera.eye, camera.view_direction, camera.basis(), m, False)
    rot = m[:3, :3]
    view = BoxView(None, None, None, m, bool(np.linalg.det(rot) < 0))
    basis = tuple(view.to_box(v) for v in camera.basis())
    return BoxView(view.points_to_box(camera.eye), view.to_box(camera.view_direction), basis, m,
                   view.mirrored)


@dataclass(frozen=True)
class ResolvedOptions:
    """What a frame's "auto" options came to, each decided once; the plan carries it.

    :func:`resolve_options` decides what the options alone decide, the renderer the
    streaming and a streamed frame's brick edge (GL limits and budget) before any brick is
    planned; every later step (passes, bricks, blocks, streaming, ``FrameInfo``) reads
    :attr:`FramePlan.resolved`.

    Attributes
    ----------
    method, rate, split, termination
        ``Sampling``'s, "auto" resolved (:func:`resolve_sampling`): the values the frame used
        (``rate`` is not drawn where ``Sampling.slices`` is given).
    slabs_per_fragment : int
        ``Sampling.slabs_per_fragment``, "auto" resolved (:func:`resolve_slabs_per_fragment`).
    table_size, length_samples : int or None
        ``Classification``'s, "auto" sized per TF (:func:`slicer.model.options.sized_classification`);
        None when planned without a classification.
    size_rule : str or None
        Why an auto-sized table has its size (``TableInfo.size_rule``); None for a given size.
    bricks : int or None
        The brick edge drawn: ``Sampling.bricks``, or for a streamed frame without one the
        largest edge whose windows fit; None: unbricked.
    streaming : str or None
        Why the frame streams (``Sampling.streaming`` True, or None and the volume does not
        fit one texture); None: drawn from one texture.
    """

    slabs_per_fragment: int = 1
    table_size: int | None = None
    length_samples: int | None = None
    size_rule: str | None = None
    bricks: int | None = None
    streaming: str | None = None
    method: str = SAMPLING_AUTO["method"]
    rate: float = SAMPLING_AUTO["rate"]
    split: str = SAMPLING_AUTO["split"]
    termination: bool = SAMPLING_AUTO["termination"]


def resolve_sampling(sampling):
    """``sampling`` with every "auto" field replaced by its value (:data:`~slicer.model.options.SAMPLING_AUTO`).

    The rule, per field: a given value always wins; "auto" takes ``SAMPLING_AUTO``
    (today the former defaults: method "preint", rate 1.0, split "none", bricks None,
    termination False).  ``rate`` resolves even where ``slices`` is given, and is then
    not drawn: ``slices`` wins over a rate, given or not.  ``slabs_per_fragment`` stays
    as given (:func:`resolve_slabs_per_fragment`).  A Sampling without "auto" comes back
    as it is (the same object), so resolving twice is resolving once.
    """
    chosen = {name: value for name, value in SAMPLING_AUTO.items() if is_auto(getattr(sampling, name))}
    return replace(sampling, **chosen) if chosen else sampling


def resolve_slabs_per_fragment(sampling, *, custom_main=False) -> int:
    """The slabs each fragment integrates: ``Sampling.slabs_per_fragment``, "auto" resolved.

    "auto": :data:`~slicer.model.options.AUTO_SLABS_PER_FRAGMENT` where packing applies; 1
    with ``adaptive`` (bricks choose their own planes), ``texel_exact`` (streamed frames are
    the in-memory ones bit for bit only unpacked), a mode that does not pack, and
    ``custom_main`` (a ``Renderer(fragment_main=...)``: a given main integrates one slab).
    """
    if not is_auto(sampling.slabs_per_fragment):
        return sampling.slabs_per_fragment
    one = sampling.adaptive is not None or sampling.texel_exact or not sampling.mode.pack or custom_main
    return 1 if one else AUTO_SLABS_PER_FRAGMENT


def resolve_options(classification, sampling, *, custom_main=False):
    """``(classification sized, ResolvedOptions)``: every "auto" the options decide, once per frame.

    ``sampling``'s "auto" fields are resolved by :func:`resolve_sampling` (the frame then
    reads that resolved Sampling).  ``classification`` None: no table sizes (``(None, ...)``).
    ``custom_main``: the renderer replaces the shader's ``main``
    (:func:`resolve_slabs_per_fragment`).  Streaming and a streamed frame's brick edge are
    the renderer's (``replace`` of :attr:`FramePlan.resolved`).
    """
    s = resolve_sampling(sampling)
    sized, rule = (None, None) if classification is None else sized_classification(classification)
    return sized, ResolvedOptions(
        slabs_per_fragment=resolve_slabs_per_fragment(s, custom_main=custom_main),
        table_size=None if sized is None else sized.table_size,
        length_samples=None if sized is None else sized.length_samples, size_rule=rule,
        bricks=s.bricks, method=s.method, rate=s.rate, split=s.split, termination=s.termination)


@dataclass(frozen=True)
class FramePlan:
    """Geometry of one frame (box frame; see the module docstring).

    Attributes
    ----------
    view : BoxView
    slicing, projection : str
    normal : (3,) float64
        Unit plane normal, pointing away from the eye.
    d0, delta : float
        Planes ``dot(normal, p) = d0 + k delta``, ``k = 0 .. planes-1``.
    slices, planes : int
        Slabs across the depth, and the planes drawn (2d: ``slices - 1``).
    depths : (planes,) float64
    axis : int or None
        The stack axis (2d).
    perm : (3, 3) float64 or None
        Voxel index (x, y, z) -> (column, row, layer) of the stack (2d).
    stack_shape : tuple or None
        (columns, rows, layers) of the stack (2d).
    full_slab : float
        ``delta / min cos``: the longest full slab.
    needed_len : float
        No segment is longer (``min(full_slab, longest chord)``).
    max_len : float
        The table's last length node ``ℓmax`` (``needed_len`` rounded up to a
        ``2^(1/8)`` grid unless ``exact_lengths``).
    exact_lengths : bool
        Orthographic 3D full slabs sit exactly on the last node.
    cap_pieces : int
        Equal pieces the cap's segment is split into (2 with jitter and
        pre-integration, else 1).
    projection_matrix, mvp : (4, 4) float64
        ``P`` and ``P · V_world · box_to_world``.
    vertices : (V, 3) float32
        The cap's vertices (the faces of the visible region, culled to the front ones when
        drawn: 36 for the whole box), then the planes' fans in drawing order.
    n_cap, n_planes : int
        Vertex counts of the two parts of ``vertices``.
    region : slicer.planning.clipping.Region
        The visible region's half-spaces (crop box, clip planes, near plane); the
        shader's ``u_clip``.  No half-spaces: the whole box (today's frames).
    polygon_cut : (K', 4) float64 or None
        The half-spaces the slice polygons were cut by: the region's, plus the
        perspective view pyramid's sides when the eye is inside (geometry only);
        None when unclipped.  Bricks cut their polygons by the same ones.
    resolved : ResolvedOptions
        The frame's options with every "auto" decided (method, rate, split, termination,
        slabs per fragment, table size, bricks, streaming).
    brick_steps : (B,) int or None
        Adaptive frames (:mod:`slicer.planning.adaptive`): each brick's slab multiple; the vertices
        then carry the brick drawing them and its multiple as a 4th and 5th column.
    pixel_size : float
        The world size of a pixel: orthographic, everywhere; perspective, at the drawn
        region's farthest point along the view direction (its largest footprint).
    plane_groups : tuple of (first, count, bound)
        Bricked "mip"/"minip": the plane vertices (from ``n_cap``) drawn in groups, each with
        the bound of its values, for the depth test against the running result
        (:mod:`slicer.gl.boundskip`).  Empty: one draw.
    """

    view: BoxView
    slicing: str
    projection: str
    normal: np.ndarray
    d0: float
    delta: float
    slices: int
    planes: int
    depths: np.ndarray
    axis: int | None
    perm: np.ndarray | None
    stack_shape: tuple | None
    full_slab: float
    needed_len: float
    max_len: float
    exact_lengths: bool
    cap_pieces: int
    projection_matrix: np.ndarray
    mvp: np.ndarray
    vertices: np.ndarray
    n_cap: int
    n_planes: int
    region: Region = Region(np.zeros((0, 4)), None, False)
    polygon_cut: np.ndarray | None = None
    plane_groups: tuple = ()
    pixel_size: float = 0.0
    brick_steps: np.ndarray | None = None
    resolved: ResolvedOptions = ResolvedOptions()

    @property
    def slabs_per_fragment(self) -> int:
        """Slabs per fragment (``resolved``): planes ``k = 0 mod n`` are drawn (``depths``
        holds them all), each fragment's segment ``n`` slabs long."""
        return self.resolved.slabs_per_fragment

    @property
    def drawn_planes(self) -> int:
        """Planes drawn: ``k = 0 mod n`` of the ``planes``, ``n`` :attr:`slabs_per_fragment`."""
        return -(-self.planes // self.slabs_per_fragment)

    @property
    def clipped(self) -> bool:
        """True when the region is cut (crop box, clip planes or near plane)."""
        return self.region.clipped

    @property
    def triangles(self) -> int:
        return (self.n_cap + self.n_planes) // 3

    @property
    def full_slab_length(self):
        """The one full-slab length of an orthographic frame, None in perspective (varies per pixel)."""
        return self.full_slab if self.projection == "orthographic" else None


def longest_chord(volume, camera, view=None) -> float:
    """An upper bound of any pixel ray's length inside the box (no segment is longer).

    Orthographic: ``min_i e_i / |r_i|`` (exact: the chord through the centre).
    Perspective: a ray ``r`` has chord ``<= e_i / |r_i|`` for each axis, and over
    rays towards the box ``|r_i| >= δ_i / D`` with ``δ_i`` the eye's distance to
    the box's slab along axis ``i`` and ``D`` its farthest corner distance.
    """
    view = box_view(volume, camera) if view is None else view
    extent = volume.extent
    if camera.projection == "orthographic":
        r = np.abs(view.view_direction)
    else:
        eye = view.eye
        gap = np.maximum(np.maximum(volume.box_min - eye, eye - volume.box_max), 0.0)
        far = float(np.max(np.linalg.norm(box_corners(volume.box_min, volume.box_max) - eye, axis=1)))
        r = gap / far
    with np.errstate(divide="ignore", invalid="ignore"):
        bounds = np.where(r > 0, extent / np.where(r > 0, r, 1.0), np.inf)
    return float(min(np.min(bounds), np.linalg.norm(extent)))


def table_lengths(max_len, length_samples):
    """The baked table's length nodes ``linspace(ℓmax / L, ℓmax, L)``, float64."""
    return np.linspace(max_len / length_samples, max_len, length_samples)


def segment_cuts(sampling, slabs_per_fragment=None):
    """The cuts that end or split a segment, in the order the shader applies them.

    Today: ``"next plane"`` (plane fragments), ``"first plane"`` (the cap),
    ``"box exit"`` (all), ``"clip exit"`` (all, when clipping is asked for: the
    exit of the crop box and clip planes; the near plane adds it by itself);
    pre-integrated with ``split="nodes"``: ``"node planes"`` and
    ``"last length node"`` (pieces inside the segment, ``integrate_pieces`` in
    the shader), else ``"equal pieces"`` (a jittered pre-integrated cap); with several
    slabs per fragment, ``"skipped planes"`` (``packed_color``: the planes not drawn cut
    every segment, the jittered cap included, which then needs no equal pieces).
    Brick faces join this list.  ``slabs_per_fragment``: the frame's (None: resolved from
    ``sampling``, :func:`resolve_slabs_per_fragment`); its "auto"s are resolved (:func:`resolve_sampling`).
    """
    sampling = resolve_sampling(sampling)
    n = resolve_slabs_per_fragment(sampling) if slabs_per_fragment is None else slabs_per_fragment
    cuts = ["next plane", "first plane", "box exit"]
    if sampling.clipping is not None and sampling.clipping.active:
        cuts.append("clip exit")
    if n > 1:
        cuts.append("skipped planes")
    if sampling.node_split:
        # Pieces at the node planes, and at the table's last length node (no piece leaves it;
        # iso has no table).
        cuts += ["node planes"] + (["last length node"] if sampling.mode.pieces == "table" else [])
    elif sampling.jitter and sampling.method == "preint" and sampling.classifies and n == 1:
        cuts.append("equal pieces")
    return tuple(cuts)


def _check_slab_count(n, sampling, volume):
    """Refuse a frame of more than MAX_SLICES slabs (from ``rate``; ``slices`` is capped itself)."""
    if n > MAX_SLICES:
        raise InputError(f"rate={sampling.rate:g} with volume {volume.name!r}'s smallest spacing "
                         f"{min(volume.spacing):g} (--spacing) gives more than {MAX_SLICES} slabs, the "
                         "limit; lower the rate, give slices=N (--slices), or fix the spacing")


def _planes_3d(volume, view, sampling):
    normal = view.view_direction
    d_min, d_max = depth_range(volume.box_min, volume.box_max, normal)
    depth = d_max - d_min
    if sampling.slices:
        n, delta = sampling.slices, depth / sampling.slices
    else:
        # A view-independent spacing: turning the view keeps the table (cached).
        delta = min(volume.spacing) / sampling.rate
        n = max(1, math.ceil(min(depth / delta, 2.0 * MAX_SLICES) - 1e-9))
        _check_slab_count(n, sampling, volume)
    # Centred, so the outer planes stay inside the faces (half offsets when n Δ = depth).
    d0 = 0.5 * (d_min + d_max) - 0.5 * (n - 1) * delta
    return dict(normal=normal, d0=d0, delta=delta, slices=n, planes=n, axis=None, perm=None,
                stack_shape=None)


def _planes_2d(volume, view, camera, sampling, inside=False):
    # Towards the box centre in perspective, unless the eye is inside (then: where it looks).
    towards = view.view_direction if camera.projection == "orthographic" or inside else -view.eye
    axis = int(np.argmax(np.abs(towards)))
    normal = np.zeros(3)
    normal[axis] = 1.0 if towards[axis] >= 0 else -1.0
    extent = volume.extent
    n = sampling.slices or max(1, math.ceil(sampling.rate * (volume.shape_xyz[axis] - 1) - 1e-9))
    _check_slab_count(n, sampling, volume)
    delta = extent[axis] / n
    # Planes on the data slices strictly inside the box: the front-face slab is the
    # cap's, so no plane ever lies in a face (no coplanar hand-off to decide).
    d0 = -0.5 * extent[axis] + delta
    col, row = STACK_AXES[axis]
    perm = np.zeros((3, 3))
    perm[0, col] = perm[1, row] = perm[2, axis] = 1.0
    shape = volume.shape_xyz
    return dict(normal=normal, d0=d0, delta=delta, slices=n, planes=n - 1, axis=axis, perm=perm,
                stack_shape=(shape[col], shape[row], shape[axis]))


def _min_cos(points, view, camera, slicing, normal):
    """The least cosine between a ray and the normal over the drawn region (``points``: its corners)."""
    if camera.projection == "orthographic":
        # 3D: the normal is the view direction (exactly 1, so Δ keys the table cache).
        return 1.0 if slicing == "3d" else float(view.view_direction @ normal)
    if len(points) == 0:
        return 1.0
    # Angle to the normal is quasi-convex: its max over the region is at a corner.
    dirs = points - view.eye
    min_cos = float(np.min(dirs @ normal / np.linalg.norm(dirs, axis=1)))
    if min_cos <= 1e-6:
        raise InputError("the perspective camera sees the volume's box at more than 90 degrees "
                         "from the slice normal; increase the camera distance")
    return min_cos


def _projection(points, view, camera):
    """``P`` with near/far from the drawn region's view depths (1 % margin).

    Every drawn point lies at least the near depth in front of the eye (the near
    plane cuts the rest away), so GL's own near plane never clips the geometry.
    """
    depth_v = (points - view.eye) @ view.view_direction
    if len(depth_v) == 0:       # nothing drawn: any valid matrix
        depth_v = np.array([1.0, 2.0])
    d_min = float(depth_v.min())
    span = float(depth_v.max() - d_min)
    near, far = d_min - 0.01 * span, depth_v.max() + 0.01 * span
    if camera.projection == "perspective" or near <= 0:
        near = max(near, min(1e-4 * span, 0.5 * d_min))
    return camera.projection_matrix(float(near), float(max(far, 2.0 * near)))


def _pixel_size(points, view, camera):
    """World size of a pixel (perspective: at the farthest of ``points`` along the view)."""
    if camera.projection == "orthographic":
        return float(camera.view_height / camera.height)
    far = float(np.max((points - view.eye) @ view.view_direction)) if len(points) else 0.0
    return 2.0 * math.tan(math.radians(camera.fov) / 2) * max(far, 0.0) / camera.height


def _geometry(volume, view, camera, reg):
    """``(points, cap triangles, half-spaces for the slice polygons)`` of the drawn region.

    Unclipped: the box's corners and faces (today's frames, bit for bit).  With the
    eye inside a perspective view the region is also cut to the view pyramid, so
    that the angle bound of the table's lengths only sees what is drawn.
    """
    if not reg.clipped:
        return box_corners(volume.box_min, volume.box_max), box_triangles(volume.box_min, volume.box_max), None
    spaces = reg.halfspaces
    if reg.empty:
        return np.zeros((0, 3)), np.zeros((0, 3), np.float32), np.array([[0.0, 0.0, 0.0, -1.0]])
    frustum = ()
    if reg.near is not None and camera.projection == "perspective":
        spaces = np.concatenate([spaces, frustum_halfspaces(view, camera)])
        frustum = tuple(range(6 + len(reg.halfspaces), 6 + len(spaces)))
    points, faces = convex_polyhedron(volume.box_min, volume.box_max, spaces)
    return points, face_triangles(points, faces, skip=frustum), spaces


def plan(volume, camera, sampling, classification=None, *, resolved=None) -> FramePlan:
    """Plan one frame of ``volume`` seen by ``camera`` (no GL; see the module docstring).

    Parameters
    ----------
    volume : slicer.model.volume.Volume
    camera : slicer.model.camera.Camera
        Its eye may lie inside the box: drawing starts at the near plane
        (:func:`slicer.planning.clipping.near_depth` in front of the eye).
    sampling : slicer.model.options.Sampling
        Its ``clipping`` (crop box, clip planes) cuts the region drawn; its "auto"s are
        resolved without a device (:func:`resolve_sampling`).
    classification : slicer.model.options.Classification, optional
        Sizes the table of ``resolved`` when that is not given.
    resolved : ResolvedOptions, optional
        The frame's "auto"s decided (the renderer's); None: :func:`resolve_options`.

    Returns
    -------
    FramePlan
    """
    sampling = resolve_sampling(sampling)
    if resolved is None:
        resolved = resolve_options(classification, sampling)[1]
    view = box_view(volume, camera)
    box_min, box_max = volume.box_min, volume.box_max
    reg = region(volume, view, camera, sampling.clipping)
    p = (_planes_3d(volume, view, sampling) if sampling.slicing == "3d"
         else _planes_2d(volume, view, camera, sampling, inside=reg.near is not None))
    normal = np.asarray(p["normal"], np.float64)
    points, cap_tris, cut = _geometry(volume, view, camera, reg)
    min_cos = _min_cos(points, view, camera, sampling.slicing, normal)
    proj = _projection(points, view, camera)
    full_slab = float(p["delta"] / min_cos)
    needed = min(full_slab, longest_chord(volume, camera, view))   # no segment is longer
    exact = sampling.slicing == "3d" and camera.projection == "orthographic" and full_slab == needed
    # Otherwise round up to a 2^(1/8) grid so that nearby views share a table.
    max_len = needed if exact else 2.0 ** (math.ceil(8 * math.log2(needed) - 1e-9) / 8)
    depths = p["d0"] + p["delta"] * np.arange(p["planes"])
    n = resolved.slabs_per_fragment
    drawn = depths[::n]                    # planes k = 0 mod n (each fragment: n slabs)
    order = np.arange(len(drawn))
    if sampling.mode.back_to_front:
        order = order[::-1]
    verts, counts = slice_polygons(box_min, box_max, normal, drawn)
    if cut is not None:
        verts, counts = clip_polygons(verts, counts, cut)
    plane_tris = fan_triangles(verts, counts, order)
    mvp = proj @ camera.view_matrix()
    if volume.oriented:
        mvp = mvp @ view.box_to_world
    return FramePlan(
        view=view, slicing=sampling.slicing, projection=camera.projection, normal=normal,
        d0=float(p["d0"]), delta=float(p["delta"]), slices=int(p["slices"]), planes=int(p["planes"]),
        depths=depths, axis=p["axis"], perm=p["perm"], stack_shape=p["stack_shape"],
        full_slab=full_slab, needed_len=float(needed), max_len=float(max_len), exact_lengths=exact,
        cap_pieces=2 if "equal pieces" in segment_cuts(sampling, n) else 1,
        projection_matrix=proj, mvp=mvp, vertices=np.concatenate([cap_tris, plane_tris]),
        n_cap=len(cap_tris), n_planes=len(plane_tris), region=reg, polygon_cut=cut,
        pixel_size=_pixel_size(points, view, camera), resolved=resolved)
