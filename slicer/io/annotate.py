"""Burned-in annotations for saved pictures: a TF colour bar and orientation letters.

Both work on display pixels (``(H, W, 3)`` uint8 sRGB, :func:`slicer.io.image.to_display`) and
return a new array.

* :func:`burn_colorbar`: a strip along the bottom, ``COLORBAR_HEIGHT`` pixels: its upper
  half is the TF's colour at each scalar of the frame's range (left to right), its lower
  half that colour times the opacity of one unit distance over black; the range's ends
  are written above it in data units.
* :func:`burn_letters`: the patient direction (RAS+ world: +x R, +y A, +z S) each image
  edge faces, from the camera's right and up vectors: the nearest of the six axis
  directions, written at the middle of each edge.
"""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from preint.errors import InputError

from slicer.io.image import to_srgb8

__all__ = ["burn_colorbar", "burn_letters", "orientation_letters", "direction_letter",
           "COLORBAR_HEIGHT"]

COLORBAR_HEIGHT = 12
_LETTERS = {(0, 1): "R", (0, -1): "L", (1, 1): "A", (1, -1): "P", (2, 1): "S", (2, -1): "I"}


def direction_letter(vector) -> str:
    """The patient direction (R/L/A/P/S/I) nearest to a world vector (RAS+)."""
    v = np.asarray(vector, dtype=np.float64)
    axis = int(np.argmax(np.abs(v)))
    return _LETTERS[(axis, 1 if v[axis] > 0 else -1)]


def orientation_letters(camera) -> dict:
    """``{"right", "left", "top", "bottom"}``: the direction each image edge faces."""
    right, up, _ = camera.basis()
    return {"right": direction_letter(right), "left": direction_letter(-np.asarray(right)),
            "top": direction_letter(up), "bottom": direction_letter(-np.asarray(up))}


def _image(pixels):
    arr = np.asarray(pixels)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.dtype != np.uint8:
        raise InputError(f"annotations need (H, W, 3 or 4) uint8 display pixels, got "
                         f"{arr.dtype} {arr.shape}; pass slicer.io.image.to_display(...)")
    return Image.fromarray(arr)


def _text(draw, xy, text, anchor):
    x, y = xy
    for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1)):     # a dark outline reads on any image
        draw.text((x + dx, y + dy), text, fill=(0, 0, 0), anchor=anchor)
    draw.text((x, y), text, fill=(255, 255, 255), anchor=anchor)


def burn_letters(pixels, camera, *, bottom_margin=0):
    """``pixels`` with the orientation letters of ``camera`` at the middle of each edge
    (the bottom one ``bottom_margin`` pixels higher, e.g. above a colour bar)."""
    image = _image(pixels)
    draw = ImageDraw.Draw(image)
    w, h = image.size
    letters = orientation_letters(camera)
    for edge, xy, anchor in (("right", (w - 3, h // 2), "rm"), ("left", (3, h // 2), "lm"),
                             ("top", (w // 2, 2), "mt"), ("bottom", (w // 2, h - 3 - bottom_margin), "mb")):
        _text(draw, xy, letters[edge], anchor)
    return np.asarray(image)


def burn_colorbar(pixels, tf, *, scalar_range, unit_distance=1.0):
    """``pixels`` with the TF's colour bar along the bottom (see the module docstring)."""
    arr = np.array(pixels, dtype=np.uint8)
    h, w = arr.shape[:2]
    if h < 3 * COLORBAR_HEIGHT or w < 8:
        raise InputError(f"a colour bar needs an image of at least 8 x {3 * COLORBAR_HEIGHT} "
                         f"pixels, got {w}x{h}")
    (lo, hi), (d0, d1) = scalar_range, tf.domain
    s = d0 + (np.arange(w) + 0.5) / w * (d1 - d0)
    colors, tau = tf.evaluate(s)
    alpha = -np.expm1(-tau * unit_distance)
    half = COLORBAR_HEIGHT // 2
    arr[h - COLORBAR_HEIGHT:h - half, :, :3] = to_srgb8(colors)[None]
    arr[h - half:, :, :3] = to_srgb8(colors * alpha[:, None])[None]
    if arr.shape[2] == 4:
        arr[h - COLORBAR_HEIGHT:, :, 3] = 255
    image = _image(arr)
    draw = ImageDraw.Draw(image)
    _text(draw, (2, h - COLORBAR_HEIGHT - 2), f"{lo:.4g}", "ld")
    _text(draw, (w - 2, h - COLORBAR_HEIGHT - 2), f"{hi:.4g}", "rd")
    return np.asarray(image)
