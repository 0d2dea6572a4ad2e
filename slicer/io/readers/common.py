"""What every reader shares: file names in messages, size checks, bounded inflation, JSON.

Readers return a :class:`Read` and never allocate before checking what the
header claims against the file's size and the machine's available memory.
"""
from __future__ import annotations

import bz2
import json
import math
import os
import zlib
from dataclasses import dataclass, field

import numpy as np

from preint.errors import InputError

from slicer.model.volume import squeeze_trailing

#: deflate cannot compress better than about 1032:1, so a stream that claims more
#: output than that is truncated or lies about its size.
DEFLATE_MAX_RATIO = 1032
#: Sidecars and text headers larger than this are not headers.
MAX_HEADER_BYTES = 1 << 20
#: Flip x and y: LPS (DICOM, ITK, most NRRD) <-> RAS+ (our world, nibabel).
LPS_TO_RAS = np.diag([-1.0, -1.0, 1.0, 1.0])
IO_HINT = "install it with `pip install preint-slicer[io]`"
_CHUNK = 1 << 20


@dataclass
class Read:
    """A reader's result: ``data[z, y, x]`` (or ``[x, y, z]`` before :func:`xyz_to_zyx`).

    ``affine`` is voxel (i, j, k) -> RAS+ mm or None (unoriented); ``spacing``
    is used only when ``affine`` is None.
    """

    data: np.ndarray
    spacing: tuple | None = None
    affine: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def quote(path) -> str:
    return repr(str(path))


def reason(exc) -> str:
    """A non-empty reason for an exception (some have an empty str())."""
    text = " ".join(str(exc).split())          # one line: messages are one sentence
    return text if text else type(exc).__name__


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable; a large default where unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 40


def check_alloc(nbytes, where, what="the volume"):
    """Refuse to allocate ``nbytes`` when they exceed the available memory."""
    free = available_memory()
    if nbytes > free:
        raise InputError(f"{where} claims {nbytes / 2**20:.6g} MiB for {what}, more than the "
                         f"{free / 2**20:.0f} MiB of memory available; the header is wrong, or "
                         "crop the volume before loading it")


def check_shape(dims, where, key="its size"):
    """Three or more positive whole numbers, or one InputError naming them."""
    if not dims or not all(isinstance(d, (int, np.integer)) and d >= 1 for d in dims):
        raise InputError(f"{where} has {key} {list(dims)!r}; every size must be a whole number "
                         ">= 1 (fix the header)")
    return [int(d) for d in dims]


def inflate(payload, expected, where, *, kind="zlib", label="compressed"):
    """Decompress ``payload`` to exactly ``expected`` bytes, never inflating more than that + 1.

    ``kind``: "zlib" (MetaImage; also accepts raw gzip via auto-detection),
    "gzip" or "bzip2" (NRRD).
    """
    if kind == "bzip2":
        dec = bz2.BZ2Decompressor()
    else:
        wbits = {"zlib": zlib.MAX_WBITS | 32, "gzip": zlib.MAX_WBITS | 16}[kind]
        dec = zlib.decompressobj(wbits)
    if expected > DEFLATE_MAX_RATIO * max(len(payload), 1) + 1024 and kind != "bzip2":
        raise InputError(f"{where} claims {expected} bytes of data from {len(payload)} compressed "
                         "bytes, more than deflate can hold; the file is truncated or its header "
                         "sizes are wrong")
    check_alloc(expected, where)
    out = bytearray()
    view, pos = memoryview(payload), 0
    try:
        while len(out) <= expected and not dec.eof:
            room = expected + 1 - len(out)          # >= 1 (0 would mean "unlimited")
            if kind == "bzip2":
                data = b""
                if dec.needs_input:
                    data, pos = view[pos:pos + _CHUNK], pos + _CHUNK
                    if not len(data):
                        break
                out += dec.decompress(data, max_length=room)
            else:
                data = dec.unconsumed_tail
                if not data:
                    data, pos = view[pos:pos + _CHUNK], pos + _CHUNK
                    if not len(data):
                        break
                out += dec.decompress(data, room)
    except (zlib.error, OSError, EOFError, ValueError) as exc:
        raise InputError(f"{where} is marked {label} but does not inflate ({reason(exc)}); "
                         "the file is damaged or its compression fields are wrong") from None
    if len(out) != expected:
        more = "more than" if len(out) > expected else f"{len(out)}, not"
        raise InputError(f"{where} inflates to {more} the {expected} bytes its header claims; "
                         "check its sizes and element type, or the file is truncated")
    return out


def load_json(path, what="sidecar"):
    """A small JSON object from ``path`` (size and nesting bounded), or one InputError."""
    where = f"{what} {quote(path)}"
    try:
        size = path.stat().st_size
        if size > MAX_HEADER_BYTES:
            raise InputError(f"{where} is {size} bytes, too large for a sidecar (limit "
                             f"{MAX_HEADER_BYTES}); it must hold a small JSON object")
        info = json.loads(path.read_bytes().decode("utf-8"))
    except RecursionError:
        raise InputError(f"{where} nests JSON too deeply to be a sidecar; it must hold one flat "
                         "JSON object") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{where} is not valid JSON ({reason(exc)}); fix the file or remove "
                         "it") from None
    return info


def finite_numbers(values, count, where, key):
    """``count`` finite floats parsed from a sequence or a whitespace-separated string."""
    try:
        items = values.split() if isinstance(values, str) else list(values)
        out = [float(v) for v in items]
        if any(isinstance(v, bool) for v in items):
            raise TypeError
    except (TypeError, ValueError, AttributeError):
        out = None
    if out is None or len(out) != count or not all(map(math.isfinite, out)):
        raise InputError(f"{where} has {key} {values!r}; it must be {count} finite numbers "
                         "(fix the header)")
    return out


def xyz_to_zyx(arr, where):
    """``arr[i, j, k]`` (the file's fastest axis first) -> ``data[k, j, i]`` (a view)."""
    arr = squeeze_trailing(np.asarray(arr), where, order="[x, y, z]")
    return arr.transpose(2, 1, 0)


def affine_from(directions, origin, flip=None):
    """4x4 voxel -> world from per-axis direction rows (each a world step) and an origin."""
    m = np.eye(4)
    m[:3, :3] = np.asarray(directions, dtype=np.float64).T
    m[:3, 3] = np.asarray(origin, dtype=np.float64)
    return m if flip is None else flip @ m


def guarded(where, hint, read, *args):
    """``read(*args)``, with any failure but InputError, OSError and MemoryError (third-party
    parsers and damaged header values fail in many ways) one InputError naming ``where``."""
    try:
        return read(*args)
    except (InputError, OSError, MemoryError):
        raise
    except Exception as exc:
        raise InputError(f"{where} cannot be read ({reason(exc)}); {hint}") from None


def no_axis(where, option, detail=""):
    """The InputError for a ``time=`` / ``channel=`` given to a file without that axis."""
    return InputError(f"{where} has no {option} axis{f' ({detail})' if detail else ''}; leave "
                      f"--{option} ({option}=) out")


def choose_index(where, option, value, n, axis, labels=()):
    """The validated index along a file's ``n``-point ``option`` axis ("time" or "channel").

    ``value``: an index, a channel label from ``labels``, or None (allowed only where
    ``n == 1``).  ``axis`` names the axis in messages ("the 'c' axis").  Every refusal names the choices.
    """
    if option == "channel" and isinstance(value, str):
        if value not in labels:
            raise InputError(f"{where} has no channel labelled {value!r}; choose one of "
                             f"{', '.join(map(repr, labels)) or 'indices 0..' + str(n - 1)}")
        value = labels.index(value)
    if value is None and n == 1:
        return 0
    choices = f"0..{n - 1}" + (f" (labels {', '.join(map(repr, labels))})"
                               if option == "channel" and labels else "")
    if value is None:
        raise InputError(f"{where} has {n} {'time points' if option == 'time' else 'channels'} "
                         f"({axis}); choose one "
                         f"with --{option} / {option}= from {choices}")
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < n:
        raise InputError(f"{option} {value!r} of {where} is not one of {choices}; choose one")
    return int(value)
