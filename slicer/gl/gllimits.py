"""GL limits: what a context can allocate, checked before allocating, and the GL error after.

An oversize ``ctx.texture3d`` returns normally on Mesa llvmpipe; only the GL error state says
``GL_OUT_OF_MEMORY`` and the frame then samples garbage.  So every texture and render target
is checked against the context's limits (:class:`GlLimits`) before it is made, and the GL error
state is read after every allocation and upload (:func:`checked`).  Tables and TF textures
that do not fit stop with one sentence naming the size, the limit and the fix: a smaller
table would silently lose accuracy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from preint.errors import InputError

__all__ = ["GlLimits", "LLVMPIPE_MAX_TEXTURE_BYTES", "check_texture", "check_image", "checked", "collect"]

#: llvmpipe refuses any one texture over 1.75 GiB (Mesa's LP_MAX_TEXTURE_SIZE on 64-bit hosts).
LLVMPIPE_MAX_TEXTURE_BYTES = 7 * 2 ** 28


@dataclass(frozen=True)
class GlLimits:
    """The allocation limits of one GL context (texels per axis, layers, bytes).

    ``max_texture_bytes`` is the largest single texture the driver accepts (llvmpipe:
    :data:`LLVMPIPE_MAX_TEXTURE_BYTES`; None where the driver states no such limit).
    """

    max_texture_size: int
    max_3d_texture_size: int
    max_array_texture_layers: int
    max_renderbuffer_size: int
    max_viewport: tuple
    max_texture_bytes: int | None = None

    @classmethod
    def of(cls, ctx) -> "GlLimits":
        """The limits ``ctx`` reports."""
        info = ctx.info
        viewport = tuple(int(v) for v in info.get("GL_MAX_VIEWPORT_DIMS", (0, 0)))
        llvmpipe = "llvmpipe" in str(info.get("GL_RENDERER", "")).lower()
        return cls(max_texture_size=int(info["GL_MAX_TEXTURE_SIZE"]),
                   max_3d_texture_size=int(info["GL_MAX_3D_TEXTURE_SIZE"]),
                   max_array_texture_layers=int(info["GL_MAX_ARRAY_TEXTURE_LAYERS"]),
                   max_renderbuffer_size=int(info.get("GL_MAX_RENDERBUFFER_SIZE",
                                                      info["GL_MAX_TEXTURE_SIZE"])),
                   max_viewport=viewport,
                   max_texture_bytes=LLVMPIPE_MAX_TEXTURE_BYTES if llvmpipe else None)


def _mib(nbytes):
    return f"{nbytes / 2 ** 20:.1f} MiB"


def check_texture(what, shape, texel_bytes, *, kind, limits, budget_bytes, fix):
    """Raise :class:`InputError` unless a texture of ``shape`` texels fits ``limits``.

    Parameters
    ----------
    what : str
        What the texture holds, for the message (e.g. "the pre-integration table").
    shape : tuple of int
        Texels per axis: (w, h) for "2d", (w, h, d) for "3d", (w, h, layers) for "array".
    texel_bytes : int
    kind : {"2d", "3d", "array"}
    limits : GlLimits
    budget_bytes : int or None
        The renderer's memory budget for one texture (volumes, gradients); None: only the
        driver's limits.
    fix : str
        How to make it fit (the end of the message).

    Returns
    -------
    int
        The texture's size in bytes.
    """
    side = limits.max_3d_texture_size if kind == "3d" else limits.max_texture_size
    side_name = "GL_MAX_3D_TEXTURE_SIZE" if kind == "3d" else "GL_MAX_TEXTURE_SIZE"
    axes = shape if kind != "array" else shape[:2]
    size = "x".join(map(str, shape))
    nbytes = math.prod(int(n) for n in shape) * int(texel_bytes)
    why = None
    if max(axes) > side:
        why = f"{max(axes)} texels along an axis, more than this GPU's {side_name} of {side}"
    elif kind == "array" and shape[2] > limits.max_array_texture_layers:
        why = (f"{shape[2]} layers, more than this GPU's GL_MAX_ARRAY_TEXTURE_LAYERS of "
               f"{limits.max_array_texture_layers}")
    elif limits.max_texture_bytes is not None and nbytes > limits.max_texture_bytes:
        why = f"more than the {_mib(limits.max_texture_bytes)} this driver allows for one texture"
    elif budget_bytes is not None and nbytes > budget_bytes:
        why = f"more than the renderer's memory budget of {_mib(budget_bytes)}"
    if why is not None:
        raise InputError(f"{what} needs a {size} texture of {_mib(nbytes)}: {why}; {fix}")
    return nbytes


def check_image(width, height, *, limits, budget_bytes=None, texel_bytes=16):
    """Raise :class:`InputError` unless a ``width`` x ``height`` render target fits ``limits``.

    The renderer draws into two targets of ``texel_bytes`` per pixel (colour and plane
    index); each must fit the texture, renderbuffer and viewport limits and the budget.
    """
    side = min(limits.max_texture_size, limits.max_renderbuffer_size,
               *(limits.max_viewport or (limits.max_texture_size,)))
    nbytes = int(width) * int(height) * int(texel_bytes)
    caps = [v for v in (budget_bytes, limits.max_texture_bytes) if v is not None]
    per_texture = min(caps) if caps else None
    if max(width, height) > side:
        why = (f"this GPU's largest render target is {side} pixels a side (texture, renderbuffer "
               "and viewport limits)")
    elif per_texture is not None and nbytes > per_texture:
        why = (f"its float render target needs {_mib(nbytes)}, more than the {_mib(per_texture)} "
               "one texture may take")
    else:
        return nbytes
    raise InputError(f"image size {width}x{height} is too large: {why}; render a smaller image "
                     "(--size W H, Camera width/height)")


def checked(ctx, what, make):
    """``make()``, then :class:`InputError` (the object released) if GL reports an error.

    The error state is read (and so cleared) first, so that an earlier call's error is not
    blamed on this allocation.
    """
    ctx.error                      # noqa: B018 - reading clears the GL error flag
    obj = make()
    error = ctx.error
    if error != "GL_NO_ERROR":
        obj.release()
        raise InputError(f"the GPU refused {what} ({error}); use a smaller volume, image or table, "
                         "or a GPU with more memory")
    return obj


def collect(ctx):
    """Free the GL objects dropped under ``gc_mode="context_gc"``; call with ``ctx`` current.

    Like ``ctx.gc()``, but skips objects released before they were dropped (moderngl 5.13
    queues their placeholder, which has no ``release``).  Returns the count freed.
    """
    count, objects = 0, ctx.objects
    while objects:
        release = getattr(objects.popleft(), "release", None)
        if release is not None:
            release()
            count += 1
    return count
