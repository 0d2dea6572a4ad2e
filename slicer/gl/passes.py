"""The two draw passes of a frame: shader variants, uniforms, and each mode's blending and finish.

Pass 1 draws the planes (sorted, one draw) into the colour and the index
targets; the index target keeps, per pixel, the nearest plane drawn there.
Pass 2 draws the cap (the box's front faces) into colour alone, reading that
index so that its segment ends exactly where the planes begin.  The per-mode facts (define,
blending, clear values, finish) are the rows of :data:`slicer.model.compositing.MODES`;
this module resolves their GL names.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from slicer.model.compositing import DEFAULT_CLEAR, ModeView, mode

__all__ = ["BLENDS", "CLEAR", "DEFAULT_CLEAR", "Blend", "MODE_DEFINES", "shader_defines", "set_uniform",
           "full_slab_table",
           "SAMPLER_UNITS", "finish", "draw", "blend", "FINISHES"]


@dataclass(frozen=True)
class Blend:
    """Blending of the plane pass and of the cap pass, and the index-target sign."""

    planes: tuple
    cap: tuple
    index_sign: float = 1.0


def _gl(names):
    """moderngl's constants for a row's blend names (nested tuples of names kept as tuples)."""
    return getattr(moderngl, names) if isinstance(names, str) else tuple(_gl(n) for n in names)


def blend(name):
    """The :class:`Blend` of compositing mode ``name`` (its row's names as moderngl constants)."""
    row = mode(name)
    planes, cap = row.blend
    return Blend(_gl(planes), _gl(cap), row.index_sign)


#: Blending per compositing mode (a live view of the rows: :func:`blend`).
BLENDS = ModeView(lambda row: blend(row.name))
#: Clear values per mode: (colour, index).
CLEAR = ModeView(lambda row: row.clear)
#: The mode's ``#define`` in ``slab.glsl`` and the marking shaders (classifying modes: the method's).
MODE_DEFINES = ModeView(lambda row: row.define, keep=lambda row: row.define is not None)
#: Uniform arrays (of vectors or floats), written row by row (not matrices).
ARRAY_UNIFORMS = frozenset({"u_clip", "u_iso_level", "u_iso_color"})
#: Texture units of the samplers.
SAMPLER_UNITS = {"u_volume": 0, "u_table": 1, "u_tf": 1, "u_first": 2, "u_gradient": 3,
                 "u_table_back": 4, "u_noise": 5, "u_next_nonzero": 6, "u_brick_steps": 8,
                 "u_table_full": 9, "u_table_full_back": 10}
# Unit 7 is the marking passes' colour target (slicer.gl.depthmark.MARK_UNIT).


def full_slab_table(sampling, fp, *, given=False, live=False):
    """True when the frame's full slabs can read a 2D table at their one length (``TABLE_2D_FULL``).

    Pre-integrated frames whose full slabs share one length (orthographic:
    ``fp.full_slab_length``), unless every slab is cut anyway (node split), lengths vary
    per brick (adaptive), the table is ``given`` (its own lengths) or ``live`` (kept in step
    with an edited TF in place: :meth:`slicer.gl.gpu.GpuResources.live_baked_tables`).
    Cut segments keep the 3D table: the choice is per segment, and llvmpipe runs both sides
    of it (``Renderer(full_slab_table=...)`` decides whether a frame uses it).
    """
    preint = sampling.classifies and sampling.method == "preint"
    return bool(preint and fp.full_slab_length is not None and not sampling.node_split
                and sampling.adaptive is None and not given and not live)


def shader_defines(sampling, fp, *, lit, iso=0, block=False, stream=False, full_table=False):
    """``(plane defines, cap defines)``: the ``#define`` names of a frame's two slab programs.

    The one place a variant of ``shaders/slab.glsl`` is chosen.  ``sampling``: as drawn;
    ``fp``: the frame plan (:class:`slicer.planning.frameplan.FramePlan`: its projection, the
    region's half-spaces, bound groups and ``resolved`` bricks and slabs per fragment);
    ``iso``: the iso values ("iso" compositing); ``block``: a block render
    (:mod:`slicer.planning.blocks`); ``stream``: the bricks stream (:mod:`slicer.gl.streaming`).
    Bound groups draw the planes behind a depth bound (:mod:`slicer.gl.boundskip`).
    ``full_table``: the full slabs read the 2D full-slab table (:func:`full_slab_table`).
    """
    defines = _frame_defines(sampling, fp, lit=lit, iso=iso)
    defines += ("TABLE_2D_FULL",) if full_table else ()
    if fp.resolved.bricks is not None:
        # A block render's planes are owned geometrically (slicer.planning.adaptive.ownership).
        defines += ("OWNED",) if block else ()
        defines += ("BRICKS",)
    planes = defines + (("BOUND_DEPTH",) if fp.plane_groups else ())
    cap = defines + ("CAP",) + (("BLOCK",) if block else ()) + (("STREAM",) if stream else ())
    return planes, cap


def _frame_defines(sampling, fp, *, lit, iso):
    """The defines both programs share, bricks aside: slicing, projection, shading, options, mode."""
    defines = ["SLICING_3D" if sampling.slicing == "3d" else "SLICING_2D"]
    if fp.projection == "perspective":
        defines.append("PERSPECTIVE")
    if lit:
        defines.append("LIGHTING")
    clip = len(fp.region.halfspaces)
    if clip:
        defines += ["CLIP", f"CLIP_COUNT {int(clip)}"]
    if sampling.jitter:
        defines.append("JITTER")
    if sampling.node_split:
        defines.append("NODE_SPLIT")
    if sampling.cubic:
        defines.append("FILTER_CUBIC")
    if sampling.texel_exact:
        defines.append("TEXEL_EXACT")
    if iso:
        defines.append(f"ISO_COUNT {int(iso)}")
    if sampling.adaptive is not None:
        defines += ["ADAPTIVE", f"ADAPTIVE_MAX {sampling.adaptive_max}"]
    if fp.slabs_per_fragment > 1:
        defines.append(f"PACK {fp.slabs_per_fragment}")
    defines.append(sampling.mode.define or
                   ("MODE_PREINT" if sampling.method == "preint" else "MODE_RIEMANN"))
    return tuple(defines)


def set_uniform(prog, name, value):
    """Set a uniform if the compiled program kept it (unused ones are optimised away)."""
    if name not in prog:
        return
    uniform = prog[name]
    arr = np.asarray(value, dtype=np.float64)
    if name in ARRAY_UNIFORMS:
        # A uniform array of vec4 (u_clip): rows in order.
        uniform.write(np.ascontiguousarray(arr, dtype=np.float32).tobytes())
    elif arr.ndim == 2:
        # numpy is row-major, GLSL matrices column-major.
        uniform.write(np.ascontiguousarray(arr.T, dtype=np.float32).tobytes())
    elif arr.ndim == 1:
        uniform.value = tuple(float(v) for v in arr)
    elif name in SAMPLER_UNITS:
        uniform.value = int(value)
    else:
        uniform.value = float(value)


def finish(image, compositing):
    """Turn the raw target into the documented result of each compositing mode (its row's finish)."""
    return FINISHES[mode(compositing).finish](image)


def _grey(image, covered, grey):
    out = np.zeros_like(image)
    out[..., :3] = np.where(covered, grey, 0.0)[..., None]
    out[..., 3] = covered
    return out


def _scalar(image):
    """Grey = red where alpha > 0 (mip, minip: the max/min of t, alpha 1 where drawn)."""
    return _grey(image, image[..., 3] > 0, image[..., 0])


def _mean(image):
    """Grey = red / green where blue > 0 (xray: the sum of t len over the sum of len; blue: covered)."""
    grey = np.where(image[..., 1] > 0, image[..., 0] / np.maximum(image[..., 1], 1e-30), 0.0)
    return _grey(image, image[..., 2] > 0, grey)


#: The finishes of :data:`slicer.model.compositing.FINISHES`: premultiplied RGBA is the image.
FINISHES = {"rgba": lambda image: image, "scalar": _scalar, "mean": _mean}


def draw(ctx, targets, blend, vaos, counts, *, mirrored, size, hooks=None):
    """Pass 1 (planes into colour + index) then pass 2 (cap into colour, reading the index).

    ``hooks`` may replace either pass's one draw call: ``hooks["planes"](vao_planes,
    first=n_cap, blend=blend.planes)`` (early ray termination, :mod:`slicer.gl.termination`;
    streamed bricks, :mod:`slicer.gl.streaming`) and ``hooks["cap"](vao_cap, first=0,
    count=n_cap)`` (streamed bricks).
    """
    vao_planes, vao_cap = vaos
    n_cap, n_planes = counts
    ctx.viewport = (0, 0) + tuple(size)
    targets["planes"].use()
    ctx.blend_func, ctx.blend_equation = blend.planes
    hooks = hooks or {}
    planes, cap = hooks.get("planes"), hooks.get("cap")
    if n_planes and planes is not None:
        planes(vao_planes, first=n_cap, blend=blend.planes)
    elif n_planes:
        vao_planes.render(moderngl.TRIANGLES, vertices=n_planes, first=n_cap)
    targets["color_only"].use()
    targets["index"].use(SAMPLER_UNITS["u_first"])
    ctx.blend_func, ctx.blend_equation = blend.cap
    ctx.enable(moderngl.CULL_FACE)
    # A reflecting box_to_world flips the winding on screen: its front faces turn clockwise.
    ctx.front_face, ctx.cull_face = ("cw" if mirrored else "ccw"), "back"
    if cap is not None:
        cap(vao_cap, first=0, count=n_cap)
    else:
        vao_cap.render(moderngl.TRIANGLES, vertices=n_cap, first=0)
    ctx.disable(moderngl.CULL_FACE)
    ctx.front_face = "ccw"
