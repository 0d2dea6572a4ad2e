"""A small PNG codec for 8- and 16-bit images (Pillow cannot write or read 16-bit colour PNGs).

Used by table files (``PreintTable.save``/``load``), rendered images (``slicer.image``) and
TF strips (``preint.tfio``).  Only what those need: non-interlaced grey, grey+alpha, RGB and
RGBA at 8 or 16 bits per channel, ``tEXt`` chunks, and an optional sRGB or linear (gAMA 1.0)
colour tag.  Specification: PNG (Third Edition), W3C.
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

from .errors import InputError

__all__ = ["encode", "decode", "SIGNATURE"]

SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Colour type -> channels; and channels -> colour type for writing.
_CHANNELS = {0: 1, 4: 2, 2: 3, 6: 4}
_COLOUR_TYPE = {v: k for k, v in _CHANNELS.items()}


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def encode(pixels, *, texts=None, srgb=None) -> bytes:
    """PNG bytes of an image.

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) uint8 or uint16 ndarray, C in {1, 2, 3, 4}
        Grey, grey+alpha, RGB or RGBA; row 0 at the top; the dtype sets the bit depth.
    texts : dict of str to str, optional
        ``tEXt`` chunks (latin-1).
    srgb : bool, optional
        True tags the file sRGB, False tags it linear (gAMA 1.0), None adds no tag.

    Every row uses the "Up" filter (bytewise difference with the row above): smooth images
    compress far better than unfiltered, at the cost of one numpy subtraction.
    """
    arr = np.asarray(pixels)
    if arr.ndim == 2:
        arr = arr[..., None]
    if arr.ndim != 3 or arr.shape[2] not in _COLOUR_TYPE or arr.dtype.kind != "u" or arr.itemsize not in (1, 2):
        raise InputError(f"PNG pixels must be an (H, W[, 1..4]) uint8 or uint16 array, got shape "
                         f"{np.shape(pixels)} dtype {np.asarray(pixels).dtype}")
    height, width, channels = arr.shape
    big = np.ascontiguousarray(arr.astype(arr.dtype.newbyteorder(">"), copy=False))
    rows = big.view(np.uint8).reshape(height, width * channels * arr.itemsize)
    up = rows.copy()
    up[1:] -= rows[:-1]  # uint8 arithmetic wraps modulo 256, as the filter requires
    filtered = np.concatenate([np.full((height, 1), 2, dtype=np.uint8), up], axis=1)
    out = [SIGNATURE, _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8 * arr.itemsize,
                                                  _COLOUR_TYPE[channels], 0, 0, 0))]
    if srgb is True:
        out.append(_chunk(b"sRGB", b"\x00"))  # rendering intent 0, perceptual
    elif srgb is False:
        out.append(_chunk(b"gAMA", struct.pack(">I", 100000)))
    for key, text in (texts or {}).items():
        out.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0" + text.encode("latin-1")))
    out.append(_chunk(b"IDAT", zlib.compress(filtered.tobytes(), 6)))
    out.append(_chunk(b"IEND", b""))
    return b"".join(out)


def decode(data: bytes, *, where: str = "the PNG file"):
    """Decode a non-interlaced grey/grey+alpha/RGB/RGBA PNG of 8 or 16 bits per channel.

    Returns
    -------
    pixels : (H, W, C) uint8 or uint16 ndarray
        C channels in file order, native byte order, row 0 at the top.
    texts : dict of str to str
        The file's ``tEXt`` chunks.

    Raises
    ------
    InputError
        Not a PNG, truncated or corrupt, or a kind this codec does not read (palette,
        interlaced, 1/2/4-bit), naming ``where``.
    """
    bad = f"{where} is not a readable PNG"
    if not data.startswith(SIGNATURE):
        raise InputError(f"{bad} (no PNG signature); give a PNG file")
    pos, header, idat, texts = len(SIGNATURE), None, [], {}
    while pos + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + size]
        pos += 12 + size
        if kind == b"IHDR":
            if len(body) != 13:
                raise InputError(f"{bad} (its IHDR header has {len(body)} bytes, not 13); the file is truncated "
                                 f"or corrupt")
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"tEXt" and b"\0" in body:
            key, text = body.split(b"\0", 1)
            texts[key.decode("latin-1")] = text.decode("latin-1")
        elif kind == b"IEND":
            break
    if header is None or not idat:
        raise InputError(f"{bad} (missing IHDR or IDAT); the file is truncated")
    width, height, bit_depth, colour, _, _, interlace = header
    if colour not in _CHANNELS or bit_depth not in (8, 16) or interlace != 0:
        raise InputError(f"{bad} by this codec: need 8- or 16-bit grey, grey+alpha, RGB or RGBA without "
                         f"interlacing, got colour type {colour}, bit depth {bit_depth}, interlace "
                         f"{interlace}; re-save it in one of those forms")
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as e:
        raise InputError(f"{bad} (corrupt image data: {e}); re-save it") from None
    channels = _CHANNELS[colour]
    bpp = channels * bit_depth // 8
    stride = width * bpp
    if len(raw) != height * (stride + 1):
        raise InputError(f"{bad} (image data has the wrong size); the file is truncated")
    rows = np.frombuffer(raw, np.uint8).reshape(height, stride + 1)
    img = _unfilter(rows, bpp, where)
    dtype = np.dtype(">u2") if bit_depth == 16 else np.dtype(np.uint8)
    pixels = img.view(dtype).reshape(height, width, channels)
    return pixels.astype(dtype.newbyteorder("="), copy=False), texts


def _unfilter(rows, bpp, where):
    """Undo the PNG row filters (0 None, 1 Sub, 2 Up, 3 Average, 4 Paeth)."""
    height, stride = rows.shape[0], rows.shape[1] - 1
    out = np.zeros((height, stride), np.uint8)
    prev = np.zeros(stride, np.int64)
    for y in range(height):
        kind = rows[y, 0]
        line = rows[y, 1:].astype(np.int64)
        if kind == 0:
            cur = line
        elif kind == 2:
            cur = (line + prev) & 0xFF
        elif kind == 1:
            # Sub is a running sum along each byte lane of the pixel (stride = width * bpp).
            cur = (np.cumsum(line.reshape(-1, bpp), axis=0) & 0xFF).reshape(-1)
        elif kind in (3, 4):
            cur = np.zeros(stride, np.int64)
            for x in range(stride):
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                if kind == 3:
                    pred = (a + b) >> 1
                else:
                    c = prev[x - bpp] if x >= bpp else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (line[x] + pred) & 0xFF
        else:
            raise InputError(f"{where}: PNG row {y} has unknown filter type {kind}; the file is corrupt")
        out[y] = cur
        prev = cur
    return out
