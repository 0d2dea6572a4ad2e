"""Image output: linear premultiplied RGBA renders to PNG, ``.npy``, GIF and APNG files.

Renders are float ``(H, W, 4)`` premultiplied (associated) linear RGBA over transparent black,
row 0 at the top (see ``docs/conventions.md``).  Saving an image is where the display encoding
happens: the background is composited in linear light, then the sRGB transfer function encodes
the result.  Every writer is atomic (:func:`preint.atomic.atomic_path`): the output appears
complete or not at all, and an existing file is only replaced with ``force=True``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image

from preint import png
from preint.atomic import atomic_path
from preint.errors import InputError

__all__ = [
    "srgb_encode", "srgb_decode", "to_srgb8", "to_srgb16", "parse_color",
    "composite_over_background", "to_straight_alpha", "to_display",
    "save_png", "save_png_pixels", "save_npy", "save_image", "save_animation",
    "check_animation_timing", "FPS_RANGE", "MAX_LOOP",
    "STILL_SUFFIXES", "ANIMATION_SUFFIXES",
]

STILL_SUFFIXES = (".png", ".npy")
ANIMATION_SUFFIXES = (".gif", ".png", ".apng")

# IEC 61966-2-1 constants: the linear segment below the threshold keeps the curve's slope finite.
_SRGB_THRESHOLD = 0.0031308
_SRGB_SLOPE = 12.92
_SRGB_EXPONENT = 1 / 2.4


# -- transfer functions -------------------------------------------------------------------------
def srgb_encode(linear):
    """The sRGB transfer function: linear light in [0, 1] to encoded values in [0, 1].

    Parameters
    ----------
    linear : array_like
        Linear intensities; values outside [0, 1] are clipped first.

    Returns
    -------
    ndarray of float64, same shape
        ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x**(1/2.4) - 0.055``.
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= _SRGB_THRESHOLD, _SRGB_SLOPE * x,
                    1.055 * np.power(x, _SRGB_EXPONENT) - 0.055)


def srgb_decode(encoded):
    """Inverse of :func:`srgb_encode`: sRGB-encoded values in [0, 1] to linear light."""
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= _SRGB_SLOPE * _SRGB_THRESHOLD, v / _SRGB_SLOPE,
                    np.power((v + 0.055) / 1.055, 2.4))


def _quantize(values, *, srgb, bits):
    top = (1 << bits) - 1
    v = srgb_encode(values) if srgb else np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.rint(v * top).astype(np.uint8 if bits == 8 else np.uint16)


def to_srgb8(linear):
    """Linear values in [0, 1] to sRGB-encoded ``uint8`` (rounded to nearest), same shape."""
    return _quantize(linear, srgb=True, bits=8)


def to_srgb16(linear):
    """Linear values in [0, 1] to sRGB-encoded ``uint16`` (rounded to nearest), same shape."""
    return _quantize(linear, srgb=True, bits=16)


# -- colours and compositing -------------------------------------------------------------------
def parse_color(value, *, name="background"):
    """A linear RGB triple from three numbers in 0..1 or an ``#rrggbb`` string.

    Numbers are *linear* RGB like every colour in this project; ``#rrggbb`` is a display
    (sRGB-encoded) colour as in HTML and CSS, so it is decoded to linear: ``#808080`` saves as
    exactly (128, 128, 128) in an sRGB PNG.

    Parameters
    ----------
    value : str, or sequence of 3 numbers or numeric strings
    name : str
        The option name used in error messages.

    Returns
    -------
    tuple of 3 float
    """
    if isinstance(value, str):
        value = [value]
    items = list(value)
    if len(items) == 1 and isinstance(items[0], str) and items[0].startswith("#"):
        text = items[0]
        if len(text) != 7 or any(ch not in "0123456789abcdefABCDEF" for ch in text[1:]):
            raise InputError(f"{name} {text!r} is not a colour; write #rrggbb with six hex digits "
                             f"or three numbers in 0..1")
        encoded = [int(text[i:i + 2], 16) / 255 for i in (1, 3, 5)]
        return tuple(float(c) for c in srgb_decode(encoded))
    if len(items) != 3:
        raise InputError(f"{name} needs three numbers R G B in 0..1 or one #rrggbb colour, "
                         f"got {len(items)} value(s)")
    try:
        rgb = tuple(float(c) for c in items)
    except (TypeError, ValueError):
        raise InputError(f"{name} {' '.join(map(str, items))!r} is not three numbers; write R G B "
                         f"in 0..1 or #rrggbb") from None
    if not all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in rgb):
        raise InputError(f"{name} {rgb} must have every component in 0..1 (linear RGB); "
                         f"use #rrggbb for display colours")
    return rgb


def _check_rgba(rgba, name="rgba"):
    arr = np.asarray(rgba)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"{name} must be an (H, W, 4) RGBA image, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{name} must be a float image (premultiplied linear RGBA in 0..1), "
                         f"got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values; check the render that made it")
    return arr


def composite_over_background(rgba_premultiplied, background_rgb):
    """Composite a premultiplied RGBA image over an opaque background colour.

    Parameters
    ----------
    rgba_premultiplied : (H, W, 4) float ndarray
        Premultiplied linear RGBA.
    background_rgb : sequence of 3 float
        Linear RGB in 0..1 (see :func:`parse_color`).

    Returns
    -------
    (H, W, 3) float64 ndarray
        Straight (and opaque) linear RGB: ``rgb + (1 - alpha) * background``.
    """
    arr = _check_rgba(rgba_premultiplied, "rgba_premultiplied").astype(np.float64)
    bg = np.asarray(parse_color(background_rgb), dtype=np.float64)
    return arr[..., :3] + (1.0 - arr[..., 3:4]) * bg


def to_straight_alpha(rgba_premultiplied):
    """Premultiplied RGBA to straight (unassociated) RGBA, ``(H, W, 4)`` float64.

    Fully transparent pixels get colour 0.
    """
    arr = _check_rgba(rgba_premultiplied, "rgba_premultiplied").astype(np.float64)
    alpha = arr[..., 3:4]
    rgb = np.divide(arr[..., :3], alpha, out=np.zeros_like(arr[..., :3]), where=alpha > 0)
    return np.concatenate([np.clip(rgb, 0.0, 1.0), np.clip(alpha, 0.0, 1.0)], axis=-1)


def to_display(rgba, *, background=(0.0, 0.0, 0.0), srgb=True, bit_depth=8):
    """The pixel values a PNG of ``rgba`` stores.

    Returns
    -------
    (H, W, 3) or (H, W, 4) uint8 or uint16 ndarray
        RGB when ``background`` is a colour; straight-alpha RGBA when it is None (alpha is
        never sRGB-encoded).
    """
    if bit_depth not in (8, 16):
        raise InputError(f"bit_depth must be 8 or 16, got {bit_depth!r}")
    if background is None:
        straight = to_straight_alpha(rgba)
        rgb = _quantize(straight[..., :3], srgb=srgb, bits=bit_depth)
        alpha = _quantize(straight[..., 3:], srgb=False, bits=bit_depth)
        return np.concatenate([rgb, alpha], axis=-1)
    return _quantize(composite_over_background(rgba, background), srgb=srgb, bits=bit_depth)


# -- PNG ----------------------------------------------------------------------------------------
def save_png(path, rgba, *, background=(0.0, 0.0, 0.0), srgb=True, bit_depth=8, force=False):
    """Save a premultiplied linear RGBA render as a PNG file.

    Parameters
    ----------
    path : str or Path
        The output file.
    rgba : (H, W, 4) float ndarray
        Premultiplied linear RGBA, row 0 at the top (a renderer's output).
    background : sequence of 3 float, str or None
        Linear RGB in 0..1 or ``#rrggbb`` composited behind the image, giving an RGB PNG;
        None writes an RGBA PNG with straight (unassociated) alpha.
    srgb : bool
        Encode colour with the sRGB transfer function (and tag the file sRGB); False stores
        linear values (tagged gAMA 1.0).
    bit_depth : {8, 16}
        Bits per channel.
    force : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path
    """
    if background is not None:
        background = parse_color(background)
    if bit_depth not in (8, 16):
        raise InputError(f"bit_depth must be 8 or 16, got {bit_depth!r}")
    rgba = _check_rgba(rgba)
    pixels = np.empty(rgba.shape[:2] + (3 if background is not None else 4,),
                      dtype=np.uint8 if bit_depth == 8 else np.uint16)
    for r0 in range(0, rgba.shape[0], ROWS_PER_STRIP):
        # Strips keep the float64 intermediates small (an 8192^2 frame would need GBs at once).
        pixels[r0:r0 + ROWS_PER_STRIP] = to_display(rgba[r0:r0 + ROWS_PER_STRIP], background=background,
                                                    srgb=srgb, bit_depth=bit_depth)
    return save_png_pixels(path, pixels, srgb=srgb, force=force)


#: Rows converted to display pixels at once by :func:`save_png`.
ROWS_PER_STRIP = 256


def save_png_pixels(path, pixels, *, srgb=True, force=False):
    """Save display-ready pixels (already encoded) as a PNG, atomically.

    Parameters
    ----------
    pixels : (H, W, 3) or (H, W, 4) uint8 or uint16 ndarray
        RGB or straight-alpha RGBA, row 0 at the top (e.g. from :func:`to_display` or a
        composed figure).
    srgb : bool
        Tag the file as sRGB (True) or linear (gAMA 1.0).
    """
    arr = np.asarray(pixels)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.dtype not in (np.uint8, np.uint16):
        raise InputError(f"pixels must be an (H, W, 3|4) uint8 or uint16 array, got shape "
                         f"{arr.shape} dtype {arr.dtype}")
    data = png.encode(arr, srgb=srgb)
    with atomic_path(path, force=force) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def save_npy(path, rgba, *, force=False):
    """Save a render as ``.npy``: ``(H, W, 4)`` float32 premultiplied linear RGBA, row 0 on top."""
    arr = np.ascontiguousarray(_check_rgba(rgba), dtype=np.float32)
    with atomic_path(path, force=force) as tmp, open(tmp, "wb") as fh:
        np.save(fh, arr, allow_pickle=False)
    return Path(path)


def save_image(path, rgba, *, background=(0.0, 0.0, 0.0), srgb=True, bit_depth=8, force=False):
    """Save by suffix: ``.png`` via :func:`save_png`, ``.npy`` via :func:`save_npy` (raw floats)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        return save_png(path, rgba, background=background, srgb=srgb, bit_depth=bit_depth,
                        force=force)
    if suffix == ".npy":
        return save_npy(path, rgba, force=force)
    raise InputError(f"output file {str(path)!r} has an unknown suffix; use .png (image) or .npy "
                     f"(float32 premultiplied RGBA)")


# -- animations ---------------------------------------------------------------------------------
#: Frame rates and repeat counts both formats can store: GIF delays are 10 ms steps up to
#: 655 s, APNG delays 16-bit fractions (a delay up to 65.535 s), loop counts 16-bit.
FPS_RANGE = (0.02, 100.0)
MAX_LOOP = 65535


def check_animation_timing(fps, loop, *, fps_name="fps", loop_name="loop"):
    """Raise :class:`InputError` unless ``fps`` and ``loop`` can be stored in a GIF and an APNG."""
    lo, hi = FPS_RANGE
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or \
            not math.isfinite(fps) or not lo <= fps <= hi:
        raise InputError(f"{fps_name} {fps!r} must be a number of frames per second in [{lo:g}, {hi:g}] "
                         "(what GIF and APNG frame delays can store)")
    if isinstance(loop, bool) or not isinstance(loop, (int, np.integer)) or not 0 <= loop <= MAX_LOOP:
        raise InputError(f"{loop_name} {loop!r} must be a whole number of repeats in [0, {MAX_LOOP}] "
                         "(0 loops forever)")

def save_animation(path, frames, *, fps=12.0, loop=0, background=(0.0, 0.0, 0.0), force=False):
    """Save frames as an animated GIF (``.gif``) or APNG (``.png`` / ``.apng``), by suffix.

    Parameters
    ----------
    path : str or Path
    frames : sequence of (H, W, 4) float ndarray
        Premultiplied linear RGBA frames, all the same size.
    fps : float
        Frames per second (GIF stores delays in 10 ms steps).
    loop : int
        Number of repeats; 0 loops forever.
    background : sequence of 3 float, str or None
        Composited behind every frame; None keeps straight alpha (APNG only: GIF has no
        partial transparency).
    force : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path

    Notes
    -----
    GIF frames are 8-bit sRGB reduced to an adaptive 256-colour palette per frame (Pillow),
    so expect banding in smooth gradients; APNG is lossless 8-bit sRGB.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise InputError(f"output file {str(path)!r} has an unknown suffix for an animation; "
                         f"use .gif or .png (APNG)")
    check_animation_timing(fps, loop)
    if suffix == ".gif" and background is None:
        raise InputError("a GIF cannot store partial transparency; give a background colour "
                         "or write an APNG (.png)")
    if background is not None:
        background = parse_color(background)
    images = _animation_images(frames, background, gif=suffix == ".gif")
    duration = 1000.0 / fps
    options = dict(save_all=True, append_images=images[1:], loop=int(loop))
    if suffix == ".gif":
        options.update(format="GIF", duration=max(10, int(round(duration / 10)) * 10), disposal=1)
    else:
        options.update(format="PNG", duration=duration, default_image=False)
    with atomic_path(path, force=force) as tmp:
        images[0].save(tmp, **options)
    return Path(path)


def _animation_images(frames, background, *, gif):
    """Pillow images of the frames (one size; GIF: each reduced to a 256-colour palette)."""
    images = []
    for index, frame in enumerate(frames):
        pixels = to_display(_check_rgba(frame, f"frame {index}"), background=background)
        if images and pixels.shape[:2] != (images[0].height, images[0].width):
            raise InputError(f"frame {index} is {pixels.shape[1]}x{pixels.shape[0]} pixels but "
                             f"frame 0 is {images[0].width}x{images[0].height}; render every frame "
                             f"at one size")
        image = Image.fromarray(pixels, "RGBA" if pixels.shape[2] == 4 else "RGB")
        if gif:
            image = image.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        images.append(image)
    if not images:
        raise InputError("an animation needs at least one frame")
    return images
