"""What a frame returns: :class:`Frame` (the image) and its typed :class:`FrameInfo`."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

__all__ = ["Frame", "FrameInfo", "TableInfo", "LightingInfo", "BrickInfo", "StreamInfo"]


class _Record:
    """Read access by key as well (``info["slices"]``) and a plain-dict copy for JSON and reports."""

    def __getitem__(self, key):
        try:
            return getattr(self, key)
        except AttributeError:
            raise KeyError(key) from None

    def get(self, key, default=None):
        value = getattr(self, key, default)
        return default if value is None else value

    def __contains__(self, key):
        return getattr(self, key, None) is not None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class TableInfo(_Record):
    """The pre-integration table a frame used.

    ``source`` is "baked" or "given"; ``size`` n; ``lengths`` L;
    ``length_range`` (first, last) node; ``method`` of a baked table;
    ``cached`` whether it came from the cache; ``bake_ms``/``back_bake_ms``
    the bake times when it was baked for this frame (None otherwise);
    ``updated_fraction`` the share of a live table's entries this frame
    recomputed and uploaded (``Renderer(live_tables=True)``; None otherwise);
    ``size_rule`` why a ``table_size="auto"`` table has its size (None for a given size);
    ``full_slab_length`` the length (float32) of the 2D table the full slabs read
    (``TABLE_2D_FULL``: orthographic frames), None where every slab reads the length axis.
    """

    source: str
    size: int
    lengths: int
    length_range: tuple
    length_handling: str = ""
    method: str | None = None
    cached: bool = False
    bake_ms: float | None = None
    back_bake_ms: float | None = None
    updated_fraction: float | None = None
    size_rule: str | None = None
    full_slab_length: float | None = None


@dataclass(frozen=True)
class LightingInfo(_Record):
    """The shading a frame used: Blinn-Phong factors, the light as given and as a world vector."""

    ambient: float
    diffuse: float
    specular: float
    shininess: float
    light: object
    light_world: tuple


@dataclass
class BrickInfo(_Record):
    """A bricked frame (:mod:`slicer.planning.bricks`): brick edge, grid, and what was drawn.

    ``skipped`` counts bricks skipped as empty (``skip_empty``); ``skip_rule``
    says which rule applied (or why none did); ``update_ms`` is the time of
    the emptiness test this frame, ``ranges_ms`` of computing brick ranges
    (0 when cached); ``outside`` counts bricks wholly outside the visible region
    (crop box, clip planes, near plane), which draw nothing and are not in ``drawn``;
    ``groups`` the plane draws of a bound-skipping "mip"/"minip" frame (``groups - 1``
    full-screen marking passes between them, :mod:`slicer.gl.boundskip`), else 0.
    ``steps``: adaptive frames (``Sampling(adaptive=...)``, :mod:`slicer.planning.adaptive`), the
    histogram ``{m: bricks}`` of the drawn bricks' slab multiples; None for uniform spacing;
    ``steps_ms`` the time of the spacing rule (ranges per ``m`` included when not cached).
    """

    size: int
    grid: tuple
    total: int
    drawn: int
    skipped: int
    skip_rule: str
    apron: tuple
    update_ms: float = 0.0
    ranges_ms: float = 0.0
    geometry_ms: float = 0.0
    outside: int = 0
    groups: int = 0
    steps: dict | None = None
    steps_ms: float = 0.0


@dataclass
class StreamInfo(_Record):
    """A streamed frame (:mod:`slicer.gl.streaming`): why, the budget, and what went up.

    ``reason`` says why the frame streamed; ``budget_bytes`` is the window cache's budget
    (``Renderer.memory_budget_bytes``), ``cached_bytes`` what its windows hold after the
    frame and ``peak_bytes`` the most they held during it (never over the budget);
    ``uploads``/``uploaded_bytes`` the windows (and their texel bytes) uploaded this frame,
    ``hits`` those found in the cache; ``apron`` the window's nodes beyond a brick per axis;
    ``finishes`` the ``ctx.finish()`` calls that let the driver free evicted windows (bytes in
    the driver's memory, counting evicted windows until then: ``slicer.gl.streaming.WindowCache``).
    """

    reason: str
    budget_bytes: int
    cached_bytes: int
    peak_bytes: int
    uploads: int
    uploaded_bytes: int
    hits: int
    apron: tuple
    finishes: int = 0


@dataclass
class FrameInfo(_Record):
    """How a frame was made.  Geometry (``plane_normal``, ``first_plane_depth``) is in the box frame.

    ``method`` is None for the scalar modes (mip, minip, xray); ``jitter`` is
    the seed or None; ``gpu_time_ms`` None where timer queries are missing or the frame took
    over 4.29 s (the query's 32 bits saturate);
    ``split`` the node-plane split used by pre-integration and "iso" ("none" with a
    given 2D table: its one length cannot integrate shorter pieces), else None;
    ``iso`` the iso values of an "iso" frame (data units), else None;
    ``fragments`` the samples that passed the depth test in the frame's passes
    (an occlusion query: shaded fragments), counted only by a
    ``Renderer(count_fragments=True)``, else None.
    ``distributed`` the :class:`slicer.engine.distributed.DistributedInfo` of a frame
    rendered on Dask (:func:`slicer.engine.distributed.render`), else None.
    ``filter`` the scalar's reconstruction ("linear", "cubic", "bspline");
    ``texel_exact`` whether trilinear filtering ran in the shader (``Sampling.texel_exact``);
    ``slabs_per_fragment`` the slabs each fragment integrated (``Sampling.slabs_per_fragment``:
    every that many planes drawn).
    """

    method: str | None
    slicing: str
    compositing: str
    slices: int
    planes: int
    slab_spacing: float
    max_slab_length: float
    plane_normal: tuple
    first_plane_depth: float
    stack_axis: str | None
    scalar_range: tuple
    scalar_range_source: str
    table: TableInfo | None
    triangles: int
    lighting: LightingInfo | None
    density: bool
    jitter: int | None
    image_size: tuple
    target_format: str
    gpu_time_ms: float | None = None
    wall_time_ms: float = 0.0
    split: str | None = None      # "nodes" / "none" for pre-integration and iso, else None
    bricks: BrickInfo | None = None
    iso: tuple | None = None      # the iso values (data units) of an "iso" frame, else None
    streaming: StreamInfo | None = None
    fragments: int | None = None
    filter: str = "linear"
    level: int | None = None      # the pyramid level drawn (slicer.planning.lod), None: a single-level volume
    distributed: object = None    # slicer.engine.distributed.DistributedInfo of a frame rendered on Dask
    texel_exact: bool = False
    slabs_per_fragment: int = 1


@dataclass
class Frame:
    """One rendered frame.

    Attributes
    ----------
    image : (H, W, 4) float32 ndarray or None
        Premultiplied RGBA over transparent black, row 0 at the top (None when
        the frame was left on the GPU only, ``read=False``).
    info : FrameInfo
    texture : moderngl.Texture or None
        The renderer's float colour target holding the raw result ("over"/"under":
        the image itself, GL row order, bottom row first); valid until the
        renderer's next frame.  For display without read-back.
    """

    image: object
    info: FrameInfo
    texture: object = field(default=None, repr=False)
