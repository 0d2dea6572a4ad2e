"""Pre-integration tables: bake them from a TF, look entries up, save and load them.

``rgba[k, i, j]`` (float32, ``(L, n, n, 4)``) is the premultiplied colour and opacity of
a ray segment of length ``lengths[k]`` (world units) whose scalar runs linearly from TF
sample ``i`` (front) to sample ``j`` (back); see docs/conventions.md.

File formats (chosen by suffix, or ``format=``):

``.npz``
    ``rgba`` (float32), ``lengths`` (float64) and ``metadata`` (a JSON string).
``.npy``
    ``rgba`` only, plus a JSON sidecar ``<file>.json`` with the metadata.
``.raw``
    float32, little-endian, C order ``(L, n, n, 4)``: channel fastest, then back index
    ``j``, front index ``i``, length ``k``; the sidecar ``<file>.json`` documents shape,
    dtype, byte order and axis order (for C++/GLSL readers).
``.png``
    2D tables only: an RGBA image with row = front index ``i`` (row 0 = sample 0 at the
    top), column = back index ``j``, as the GPU texture is laid out.  8-bit or 16-bit
    channels, values clamped to [0, 1] and rounded (quantisation error <= 0.5/255 or
    0.5/65535 inside [0, 1]).  The metadata is a PNG ``tEXt`` chunk with keyword
    ``preint``.  Written and read by :mod:`preint.png`: Pillow cannot write 16-bit RGBA
    PNGs and reads them back as 8-bit.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

from . import kernels, png
from .quadrature import gauss_legendre01
from .atomic import atomic_path, check_writable
from .errors import InputError, reason
from .version import __version__

METHODS = ("exact", "approx")
FORMATS = ("npz", "npy", "raw", "png")
UNITS = "extinction per world unit; lengths in world units"
AXIS_ORDER = ("rgba[k, i, j]: k=length index, i=front sample, j=back sample, "
              "channel RGBA premultiplied")
PNG_KEY = "preint"

# Gauss-Legendre rules for I = int exp(-Phi): (largest optical-depth range, nodes).
# Measured worst-case error of each rule at its range limit, over all linear-tau shapes:
# 4e-12, 1.1e-10, 6.8e-10, 3.7e-10, 1.5e-11; wider ranges use panels of the last rule.
_RULES = ((0.02, 3), (0.1, 4), (0.5, 5), (1.0, 6), (2.0, 8))
# Optical depth where the quadrature stops: the rest of I is below exp(-20) = 2e-9.
_CUT = 20.0


def _gauss_rules(rules):
    width = max(count for _, count in rules)
    rx = np.zeros((len(rules), width))
    rw = np.zeros((len(rules), width))
    for r, (_, count) in enumerate(rules):
        rx[r, :count], rw[r, :count] = gauss_legendre01(count)
    rn = np.array([count for _, count in rules], dtype=np.int64)
    rr = np.array([limit for limit, _ in rules], dtype=np.float64)
    return rx, rw, rn, rr


_RX, _RW, _RN, _RR = _gauss_rules(_RULES)


def exact_kernel_args():
    """The quadrature rules and panel cut the exact kernels of :mod:`preint.kernels` take.

    Callers of the kernels themselves (tests against the reference, the table
    benchmark's brute forces) pass ``*exact_kernel_args()`` after the lengths.
    """
    return _RX, _RW, _RN, _RR, _CUT


# --------------------------------------------------------------------------- baking

def _as_lengths(lengths, name="lengths"):
    try:
        arr = np.atleast_1d(np.asarray(lengths, dtype=np.float64))
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name} must be numbers (world units), got {type(lengths).__name__} "
                         f"{_short(lengths)}; give positive segment lengths") from None
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(f"{name} must be a non-empty 1D sequence of lengths, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name} must be finite and > 0 world units, got {arr.tolist()!r}; "
                         "give positive segment lengths")
    return arr


def _uniform_lengths(lengths, where="lengths"):
    # lookup() and the GPU length coordinate assume linspace(d_min, d_max, L).
    d = _as_lengths(lengths, where)
    if d.shape[0] > 1:
        steps = np.diff(d)
        if np.any(steps <= 0) or np.ptp(steps) > 1e-9 * (d[-1] - d[0]):
            raise InputError(f"{where} must be increasing and uniformly spaced (3D tables use "
                             "linspace(d_min, d_max, L)); use length_range with num_lengths")
    return d


def _samples(colors, extinction):
    """Validated float64 ``(colors (n, 3), tau (n,))`` of a sampled TF."""
    c = np.ascontiguousarray(colors, dtype=np.float64)
    tau = np.ascontiguousarray(extinction, dtype=np.float64)
    if tau.ndim != 1 or tau.shape[0] < 2:
        raise InputError(f"extinction must have shape (n,) with n >= 2 samples, got shape {tau.shape}")
    n = tau.shape[0]
    if c.shape != (n, 3):
        raise InputError(f"colors must have shape ({n}, 3) to match extinction, got {c.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(tau))):
        raise InputError("colors and extinction must be finite; remove NaN or infinite samples")
    if np.any(tau < 0):
        raise InputError("extinction must be >= 0 per world unit; fix the negative samples")
    return c, tau


def _out_array(out, shape, name="out"):
    if out is None:
        return np.empty(shape, dtype=np.float32)
    if (not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != np.float32
            or not out.flags.c_contiguous or not out.flags.writeable):
        raise InputError(f"{name} must be a writable C-contiguous float32 array of shape {shape}, "
                         f"got {getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}")
    return out


def bake_arrays(colors, extinction, *, lengths, method="exact", out=None):
    """Bake a table from a sampled TF given as arrays.

    Parameters
    ----------
    colors : (n, 3) array_like
        Emitted colour (linear RGB) at the n samples.
    extinction : (n,) array_like
        Extinction tau at the samples, per world unit, >= 0.
    lengths : float or (L,) array_like
        Segment lengths in world units, > 0 (any spacing here; see :func:`bake`).
    method : {"exact", "approx"}
        ``"exact"`` includes self-attenuation; ``"approx"`` is Engel et al. (2001).
    out : (L, n, n, 4) float32 ndarray, optional
        C-contiguous array to write into (saves an allocation per frame).

    Returns
    -------
    (L, n, n, 4) float32 ndarray
        ``rgba[k, i, j]``, premultiplied RGB and alpha (approx colour may exceed alpha).
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    c, tau = _samples(colors, extinction)
    d = _as_lengths(lengths)
    n = tau.shape[0]
    out = _out_array(out, (d.shape[0], n, n, 4))
    if method == "exact":
        kernels.bake_exact(c, tau, d, *exact_kernel_args(), out)
    else:
        kernels.bake_approx(c, tau, d, out)
    return out


def bake_lit_arrays(colors, extinction, *, lengths, out=None, out_back=None):
    """Bake the exact table and the back-weighted table of a sampled TF in one pass.

    The back-weighted table serves shaded pre-integrated rendering (docs/lighting.md):
    ``back[k, i, j] = (C_back rgb, W_back)`` with ``C_back = d int_0^1 c tau w e^(..) dw``
    (``w`` running 0 to 1 front to back) and ``W_back`` likewise without ``c``.

    Parameters
    ----------
    colors : (n, 3) array_like
        Emitted colour (linear RGB) at the n samples.
    extinction : (n,) array_like
        Extinction tau at the samples, per world unit, >= 0.
    lengths : float or (L,) array_like
        Segment lengths in world units, > 0.
    out, out_back : (L, n, n, 4) float32 ndarray, optional
        C-contiguous arrays to write the main and back-weighted tables into.

    Returns
    -------
    main : (L, n, n, 4) float32 ndarray
        Identical to ``bake_arrays(colors, extinction, lengths=lengths, method="exact")``.
    back : (L, n, n, 4) float32 ndarray
        ``(C_back rgb, W_back)``; ``0 <= back <= main`` up to rounding.
    """
    c, tau = _samples(colors, extinction)
    d = _as_lengths(lengths)
    n = tau.shape[0]
    shape = (d.shape[0], n, n, 4)
    out = _out_array(out, shape)
    out_back = _out_array(out_back, shape, "out_back")
    if np.shares_memory(out, out_back):
        raise InputError("out and out_back must be separate arrays")
    kernels.bake_exact_lit(c, tau, d, *exact_kernel_args(), out, out_back)
    return out, out_back


def _resolve_lengths(length, lengths, length_range, num_lengths):
    given = [name for name, v in (("length", length), ("lengths", lengths),
                                  ("length_range", length_range)) if v is not None]
    if len(given) > 1:
        raise InputError(f"give only one of length, lengths or length_range, got {', '.join(given)}")
    if num_lengths is not None and length_range is None:
        raise InputError("num_lengths needs length_range=(d_min, d_max); add it or drop num_lengths")
    if length_range is not None:
        lr = np.asarray(length_range, dtype=np.float64)
        if lr.shape != (2,):
            raise InputError(f"length_range must be (d_min, d_max), got {length_range!r}")
        if num_lengths is None or int(num_lengths) != num_lengths or num_lengths < 2:
            raise InputError(f"num_lengths must be a whole number >= 2 with length_range, got {num_lengths!r}")
        _as_lengths(lr, "length_range")
        if not lr[0] < lr[1]:
            raise InputError(f"length_range must have d_min < d_max, got {length_range!r}")
        return np.linspace(lr[0], lr[1], int(num_lengths))
    if lengths is not None:
        return _uniform_lengths(lengths)
    if length is None:
        length = 1.0
    try:
        length = float(length)
    except (TypeError, ValueError):
        raise InputError(f"length must be a number of world units, got {length!r}") from None
    return _as_lengths([length], "length")


class _Progress:
    """tqdm if installed, else a counter on stderr."""

    def __init__(self, total):
        try:
            from tqdm import tqdm  # deferred: optional extra (a counter on stderr without it)
        except ImportError:
            tqdm = None
        self._bar = tqdm(total=total, desc="baking", unit="length") if tqdm else None
        self.total = total
        self.done = 0

    def update(self, count):
        self.done += count
        if self._bar is not None:
            self._bar.update(count)
        else:
            print(f"\rbaking: {self.done}/{self.total} lengths", end="", file=sys.stderr, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.close()
        else:
            print(file=sys.stderr)


#: Largest table `bake` makes (float32 RGBA): beyond it a typo in `size` would swap or hang.
MAX_TABLE_BYTES = 4 * 2**30


def bake(tf, *, size=256, length=None, lengths=None, length_range=None, num_lengths=None,
         method="exact", progress=False):
    """Bake a pre-integration table for a transfer function.

    Parameters
    ----------
    tf : TransferFunction
        Anything with ``sample(n) -> (colors (n, 3), extinction (n,))`` at
        ``s_i = lo + i (hi - lo)/(n - 1)``, ``domain``, ``name``, ``source`` and ``digest()``.
    size : int
        Number of TF samples n per table axis, >= 2.
    length : float, optional
        Segment length in world units for a 2D table (default 1.0 if no lengths are given).
    lengths : (L,) array_like, optional
        Increasing, uniformly spaced lengths in world units (a 3D table).
    length_range : (d_min, d_max), optional
        With ``num_lengths``: ``lengths = linspace(d_min, d_max, num_lengths)``.
    num_lengths : int, optional
        Number of lengths L >= 2 in ``length_range``.
    method : {"exact", "approx"}
    progress : bool
        Show progress (tqdm if installed, else stderr), baking a few lengths at a time.

    Returns
    -------
    PreintTable
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
        raise InputError(f"size must be a whole number of TF samples >= 2, got {size!r}")
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    if getattr(tf, "domain_units", "data") != "data":
        raise InputError(f"TF {tf.name or tf.source or ''!r} has a {tf.domain_units} domain, known only "
                         "against a volume; bake it with an explicit domain in data units "
                         "(--domain LO HI, load_tf(..., domain=(lo, hi))) or let the renderer bake it")
    d = _resolve_lengths(length, lengths, length_range, num_lengths)
    n = int(size)
    nbytes = d.shape[0] * n * n * 16
    if nbytes > MAX_TABLE_BYTES:
        raise InputError(f"a {d.shape[0]} x {n} x {n} RGBA float32 table needs {nbytes / 2**30:.1f} GiB, "
                         f"more than the {MAX_TABLE_BYTES / 2**30:.0f} GiB limit; reduce size or the "
                         f"number of lengths")
    colors, tau = tf.sample(n)
    rgba = np.empty((d.shape[0], n, n, 4), dtype=np.float32)
    if progress:
        bar = _Progress(d.shape[0])
        # About 20 updates; each block still has L_block * n parallel iterations.
        step = max(1, math.ceil(d.shape[0] / 20))
        try:
            for k0 in range(0, d.shape[0], step):
                k1 = min(k0 + step, d.shape[0])
                bake_arrays(colors, tau, lengths=d[k0:k1], method=method, out=rgba[k0:k1])
                bar.update(k1 - k0)
        finally:
            bar.close()
    else:
        bake_arrays(colors, tau, lengths=d, method=method, out=rgba)
    # PreintTable adds domain, size, lengths, method, units and axis_order.
    metadata = {
        "tf_name": tf.name,
        "tf_source": tf.source,
        "tf_sha256": tf.digest(),
        "preint_version": __version__,
        "created_by": f"preint.table.bake (preint {__version__})",
    }
    return PreintTable(rgba, d, tf.domain, method=method, metadata=metadata, _checked=True)


# --------------------------------------------------------------------------- table

class PreintTable:
    """A baked table: ``rgba`` (L, n, n, 4) float32 with its lengths, domain and metadata.

    Parameters
    ----------
    rgba : (L, n, n, 4) float32 ndarray
        ``rgba[k, i, j]``: premultiplied RGBA of a segment of length ``lengths[k]`` from
        sample i (front) to sample j (back).
    lengths : (L,) array_like
        Segment lengths in world units (increasing, uniform for L > 1).
    domain : (lo, hi)
        The TF's scalar domain: sample i is at ``lo + i (hi - lo)/(n - 1)``.
    method : {"exact", "approx"}
    metadata : dict, optional
        JSON-serialisable description (see :func:`bake`); completed with the fields above.
    """

    def __init__(self, rgba, lengths, domain, *, method="exact", metadata=None, _where="rgba",
                 _checked=False):
        try:
            rgba = np.asarray(rgba)
        except (TypeError, ValueError):
            raise InputError(f"{_where} must be an (L, n, n, 4) array of numbers") from None
        if rgba.dtype.kind not in "fiub":
            raise InputError(f"{_where} must hold real numbers, got dtype {rgba.dtype}; re-bake the table")
        if rgba.ndim != 4 or rgba.shape[1] != rgba.shape[2] or rgba.shape[3] != 4 or rgba.shape[1] < 2:
            raise InputError(f"{_where} must have shape (L, n, n, 4) with n >= 2, got {rgba.shape}")
        self.rgba = np.ascontiguousarray(rgba, dtype=np.float32)
        at = "" if _where == "rgba" else f"{_where} "  # a file's name, for loaded tables
        self.lengths = _uniform_lengths(lengths, f"{at}lengths")
        if self.lengths.shape[0] != rgba.shape[0]:
            raise InputError(f"{_where} has {rgba.shape[0]} lengths but lengths has "
                             f"{self.lengths.shape[0]}; they must match")
        try:
            lo, hi = (float(v) for v in domain)
        except (TypeError, ValueError):
            raise InputError(f"{at}domain must be two numbers (lo, hi), got {domain!r}; "
                             "re-bake the table") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(f"{at}domain must be finite with lo < hi, got {tuple(domain)!r}")
        self.domain = (lo, hi)
        if not isinstance(method, str) or method not in METHODS:
            raise InputError(f"{at}method must be one of {METHODS}, got {_short(method)}")
        self.method = method
        if not _checked:
            check_values(self.rgba, method=method, where=_where)
        if metadata is not None and not isinstance(metadata, dict):
            raise InputError(f"{at}metadata must be a dict (JSON object), got {type(metadata).__name__}")
        meta = dict(metadata or {})
        meta.update(domain=[lo, hi], size=self.size, lengths=self.lengths.tolist(), method=method)
        meta.setdefault("units", UNITS)
        meta.setdefault("axis_order", AXIS_ORDER)
        self.metadata = meta

    @property
    def size(self):
        """Number of TF samples n per axis."""
        return self.rgba.shape[1]

    @property
    def is_3d(self):
        """True when the table has more than one length."""
        return self.rgba.shape[0] > 1

    def __repr__(self):
        return (f"PreintTable({'3D' if self.is_3d else '2D'}, L={self.rgba.shape[0]}, n={self.size}, "
                f"method={self.method!r}, domain={self.domain})")

    # ------------------------------------------------------------------ lookup

    def lookup(self, s_f, s_b, d=None):
        """Interpolated entries for front/back scalars and segment lengths.

        Parameters
        ----------
        s_f, s_b : float or array_like
            Front and back scalars in the TF's units; clamped to the domain.
        d : float or array_like, optional
            Segment lengths in world units, clamped to ``[lengths[0], lengths[-1]]``.
            Required for 3D tables; optional for 2D tables, whose single length any
            ``d`` is clamped to.

        Returns
        -------
        (..., 4) float64 ndarray
            Bilinear in (s_f, s_b) between table nodes, linear in d between lengths; the
            arguments broadcast together.
        """
        try:
            sf = np.asarray(s_f, dtype=np.float64)
            sb = np.asarray(s_b, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError("s_f and s_b must be numbers or numeric arrays in the TF's scalar units") from None
        if d is None:
            if self.is_3d:
                raise InputError("d is required to look up a 3D table; give the segment length in world units")
            dd = np.asarray(self.lengths[0])
        else:
            try:
                dd = np.asarray(d, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError("d must be a number or numeric array of world units") from None
        for name, v in (("s_f", sf), ("s_b", sb), ("d", dd)):
            if not np.all(np.isfinite(v)):
                raise InputError(f"{name} must be finite; remove NaN or infinite values")
        try:
            sf, sb, dd = np.broadcast_arrays(sf, sb, dd)
        except ValueError:
            raise InputError(f"s_f, s_b and d must broadcast together, got shapes "
                             f"{np.shape(s_f)}, {np.shape(s_b)}, {np.shape(d)}") from None
        n = self.size
        lo, hi = self.domain
        xf = np.clip((sf - lo) / (hi - lo), 0.0, 1.0) * (n - 1)
        xb = np.clip((sb - lo) / (hi - lo), 0.0, 1.0) * (n - 1)
        L = self.lengths.shape[0]
        if L > 1:
            d0, d1 = self.lengths[0], self.lengths[-1]
            xk = np.clip((dd - d0) / (d1 - d0), 0.0, 1.0) * (L - 1)
        else:
            xk = np.zeros_like(dd)
        i0, fi = _split(xf, n)
        j0, fj = _split(xb, n)
        k0, fk = _split(xk, L)
        table = self.rgba
        out = np.zeros(sf.shape + (4,))
        for dk, wk in ((0, 1.0 - fk), (1, fk)):
            kk = np.minimum(k0 + dk, L - 1)
            for di, wi in ((0, 1.0 - fi), (1, fi)):
                ii = np.minimum(i0 + di, n - 1)
                for dj, wj in ((0, 1.0 - fj), (1, fj)):
                    jj = np.minimum(j0 + dj, n - 1)
                    out += (wk * wi * wj)[..., None] * table[kk, ii, jj].astype(np.float64)
        return out

    # ------------------------------------------------------------------ files

    def save(self, path, *, force=False, format=None, bit_depth=8):
        """Write the table; the format comes from ``format`` or the suffix of ``path``.

        Parameters
        ----------
        path : str or Path
            Output file (``.npz``, ``.npy``, ``.raw`` or ``.png``).  ``.npy`` and ``.raw``
            also write the sidecar ``<path>.json``.
        force : bool
            Overwrite existing files.
        format : {"npz", "npy", "raw", "png"}, optional
        bit_depth : {8, 16}
            PNG channel depth (ignored by the other formats).

        Files appear complete or not at all (:func:`preint.atomic.atomic_path`).  The sidecar
        of ``.npy``/``.raw`` records the data file's size and sha256; :meth:`load` checks them.
        """
        path = Path(path)
        fmt = check_output(path, format=format, force=force, num_lengths=self.rgba.shape[0])
        if fmt == "png" and bit_depth not in (8, 16):
            raise InputError(f"bit_depth must be 8 or 16 for PNG output, got {bit_depth!r}")
        meta_text = json.dumps(self.metadata, sort_keys=True)
        if fmt == "npz":
            with atomic_path(path, force=force) as tmp, open(tmp, "wb") as f:
                np.savez(f, rgba=self.rgba, lengths=self.lengths, metadata=np.array(meta_text))
        elif fmt == "png":
            scale = (1 << bit_depth) - 1
            q = np.rint(np.clip(self.rgba[0].astype(np.float64), 0.0, 1.0) * scale)
            data = png.encode(q.astype(np.uint16 if bit_depth == 16 else np.uint8),
                              texts={PNG_KEY: meta_text})
            with atomic_path(path, force=force) as tmp:
                Path(tmp).write_bytes(data)
        else:
            sidecar = _sidecar(path)
            info = dict(self.metadata)
            if fmt == "raw":
                info.update(raw_shape=list(self.rgba.shape), raw_dtype="float32", raw_byte_order="little",
                            raw_memory_order="C (channel fastest, then j, i, k)")
            with atomic_path(path, force=force) as tmp:
                if fmt == "npy":
                    with open(tmp, "wb") as f:
                        np.save(f, self.rgba)
                else:
                    Path(tmp).write_bytes(self.rgba.astype("<f4").tobytes(order="C"))
                # The pair is checked on load: a sidecar only fits the data file it was written with.
                info.update(data_bytes=os.stat(tmp).st_size, data_sha256=_sha256(tmp))
                side_text = json.dumps(info, sort_keys=True, indent=1)
                # The sidecar goes in place first: if the data file never follows, the new
                # sidecar's digest refuses the old data.
                with atomic_path(sidecar, force=force) as tmp_side:
                    Path(tmp_side).write_text(side_text + "\n")

    @classmethod
    def load(cls, path, *, format=None):
        """Read a table written by :meth:`save` (``.npz``, ``.npy``/``.raw`` + sidecar, ``.png``).

        Parameters
        ----------
        path : str or Path
            The table file.
        format : {"npz", "npy", "raw", "png"}, optional
            Default: from the suffix of ``path`` (as for :meth:`save`).

        Raises
        ------
        InputError
            Missing, unreadable or inconsistent files, naming the file and the fix.
        """
        path = Path(path)
        fmt = _format(path, format)
        if not path.is_file():
            raise InputError(f"table file {str(path)!r} does not exist; check the path")
        where = repr(str(path))
        try:
            return cls._load(path, fmt, where)
        except InputError:
            raise
        except (OSError, ValueError, TypeError, KeyError, IndexError, OverflowError, RecursionError,
                MemoryError, zlib.error, EOFError, *_DAMAGED) as e:
            raise InputError(f"{where} is not a readable preint table ({reason(e)}); re-bake it "
                             "with preint bake") from None

    @classmethod
    def _load(cls, path, fmt, where):
        if fmt == "npz":
            try:
                with np.load(path, allow_pickle=False) as z:
                    rgba, lengths, meta = z["rgba"], z["lengths"], _parse_json(str(z["metadata"]), where)
            except InputError:
                raise
            except (OSError, ValueError, KeyError, zlib.error, EOFError, AttributeError, *_DAMAGED) as e:
                raise InputError(f"{where} is not a preint .npz table ({reason(e)}); re-bake it "
                                 "with preint bake") from None
            return cls._from_parts(rgba, meta, where, lengths=lengths)
        if fmt == "png":
            rgba, texts = png.decode(_read(path, where), where=where)
            if rgba.shape[2] != 4:
                raise InputError(f"{where} is not an RGBA PNG; only PNGs written by preint can be loaded")
            bit_depth = 8 * rgba.itemsize
            if PNG_KEY not in texts:
                raise InputError(f"{where} has no preint metadata chunk; only PNGs written by preint can be loaded")
            meta = _parse_json(texts[PNG_KEY], where)
            values = rgba.astype(np.float32) / np.float32((1 << bit_depth) - 1)
            return cls._from_parts(values[None], meta, where)
        sidecar = _sidecar(path)
        side = repr(str(sidecar))
        if not sidecar.is_file():
            raise InputError(f"{where} needs its metadata sidecar {side}; put it beside the table")
        meta = _parse_json(_read(sidecar, side).decode("utf-8", errors="replace"), side)
        raw = _read(path, where)
        _check_pair(raw, meta, where, side)
        if fmt == "npy":
            try:
                rgba = np.load(io.BytesIO(raw), allow_pickle=False)
            except (OSError, ValueError, EOFError) as e:
                raise InputError(f"{where} is not a readable .npy array ({reason(e)}); re-save the table") from None
        else:
            shape = meta.pop("raw_shape", ())
            if (meta.pop("raw_dtype", None) != "float32" or meta.pop("raw_byte_order", None) != "little"
                    or not isinstance(shape, list) or len(shape) != 4
                    or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in shape)):
                raise InputError(f"sidecar {side} must give raw_shape (L, n, n, 4) as positive whole numbers, "
                                 "raw_dtype float32 and raw_byte_order little; re-save the table")
            shape = tuple(shape)
            meta.pop("raw_memory_order", None)
            if len(raw) != 4 * math.prod(shape):
                raise InputError(f"{where} has {len(raw)} bytes but its sidecar shape {shape} needs "
                                 f"{4 * math.prod(shape)}; the file is truncated or not this table's")
            rgba = np.frombuffer(raw, dtype="<f4").reshape(shape).astype(np.float32)
        return cls._from_parts(rgba, meta, where)

    @classmethod
    def _from_parts(cls, rgba, meta, where, lengths=None):
        try:
            domain = meta["domain"]
            method = meta["method"]
            if lengths is None:
                lengths = meta["lengths"]
        except (KeyError, TypeError):
            raise InputError(f"{where} metadata lacks domain, method or lengths; re-bake the table") from None
        return cls(rgba, lengths, domain, method=method, metadata=meta, _where=where)


#: What numpy's readers raise for a damaged zip or .npy header, besides OSError/ValueError.
_DAMAGED = (zipfile.BadZipFile, SyntaxError, tokenize.TokenError)

#: Slack for premultiplied colour over alpha in exact tables (float32 rounding of both).
COLOUR_TOLERANCE = 1e-6


def check_values(rgba, *, method="exact", where="rgba"):
    """Raise :class:`InputError` unless ``rgba`` holds a valid table's values.

    Every entry must be finite with alpha in [0, 1] and colour >= 0.  For ``"exact"``
    tables the premultiplied colour is at most ``alpha * max(TF colour)``, and TF colours
    are in [0, 1], so colour <= alpha + :data:`COLOUR_TOLERANCE`.  ``"approx"`` tables
    (no self-attenuation) may have colour above alpha, even above 1.  The message names
    ``where`` (the file or argument), the first bad entry ``[k, i, j]`` and its value.
    """
    rgba = np.asarray(rgba)
    alpha = rgba[..., 3:]
    colour = rgba[..., :3]
    checks = [(~np.isfinite(rgba), 0, "is not finite", "remove NaN and infinite values"),
              ((alpha < 0.0) | (alpha > 1.0), 3, "is outside [0, 1] for alpha",
               "alpha must be an opacity in [0, 1]"),
              (colour < 0.0, 0, "is a negative colour", "premultiplied colour must be >= 0")]
    if method == "exact":
        checks.append((colour > alpha + COLOUR_TOLERANCE, 0, "is a colour above its alpha",
                       "an exact table's premultiplied colour is at most alpha (TF colours are in 0..1)"))
    names = "RGBA"
    for bad, first_channel, what, why in checks:
        if not bad.any():
            continue
        k, i, j, ch = np.unravel_index(int(np.argmax(bad)), bad.shape)
        ch += first_channel
        value = float(rgba[k, i, j, ch])
        hint = ""
        if np.isfinite(rgba).all() and float(rgba.max()) > 1.5 and float(rgba.max()) <= 255.5:
            hint = " (values up to 255: an 8-bit table? divide by 255)"
        raise InputError(f"{where} entry [k={k}, i={i}, j={j}] {names[ch]} = {value:g} {what}{hint}; {why}, "
                         "or re-bake the table with preint")


def check_output(path, *, format=None, force=False, num_lengths=1):
    """Raise :class:`InputError` unless a table can be saved at ``path``; return its format.

    Parameters
    ----------
    path : str or Path
        The output file; ``.npy`` and ``.raw`` also need ``<path>.json`` writable.
    format : {"npz", "npy", "raw", "png"}, optional
        Default: from the suffix of ``path``.
    force : bool
        Existing files may be overwritten.
    num_lengths : int
        Lengths L of the table (PNG holds only L = 1).

    :meth:`PreintTable.save` calls it; call it before baking so that bad output costs nothing.
    """
    path = Path(path)
    fmt = _format(path, format)
    if fmt == "png" and num_lengths > 1:
        raise InputError(f"{str(path)!r}: PNG holds only 2D tables and this one has {num_lengths} "
                         "lengths; save it as .npz, .npy or .raw")
    check_writable(path, force=force)
    if fmt in ("npy", "raw"):
        check_writable(_sidecar(path), force=force)
    return fmt


def _short(value, limit=60):
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _split(x, count):
    """Integer node below ``x`` and the fraction to the next one (last node: fraction 0)."""
    i0 = np.minimum(np.floor(x).astype(np.int64), count - 1)
    return i0, x - i0


def _format(path, fmt):
    if fmt is None:
        fmt = path.suffix.lower().lstrip(".")
        if fmt not in FORMATS:
            raise InputError(f"{str(path)!r}: unknown table format {path.suffix!r}; use a suffix "
                             f"from {', '.join('.' + f for f in FORMATS)} or pass format=")
    elif fmt not in FORMATS:
        raise InputError(f"format must be one of {FORMATS}, got {fmt!r}")
    return fmt


def _sidecar(path):
    return path.with_name(path.name + ".json")


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def _read(path, where):
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise InputError(f"{where} cannot be read ({reason(e)}); check the path and permissions") from None


def _check_pair(raw, meta, where, side):
    """Refuse a data file that is not the one its sidecar was written with (size, sha256)."""
    size, digest = meta.pop("data_bytes", None), meta.pop("data_sha256", None)
    if size is None and digest is None:
        return      # sidecars written before preint recorded the pair
    if size != len(raw):
        raise InputError(f"{where} has {len(raw)} bytes but its sidecar {side} records {size}; the file is "
                         "truncated or not this table's (the two were not written together); re-save the table")
    if digest != hashlib.sha256(raw).hexdigest():
        raise InputError(f"{where} does not match its sidecar {side} (sha256 differs: the two were "
                         "not written together, e.g. an interrupted save); re-save the table")


def _parse_json(text, where):
    try:
        meta = json.loads(text)
    except RecursionError:
        raise InputError(f"{where} holds JSON metadata nested too deeply; re-save the table") from None
    except ValueError as e:
        raise InputError(f"{where} holds invalid JSON metadata ({reason(e)}); re-save the table") from None
    if not isinstance(meta, dict):
        raise InputError(f"{where} metadata must be a JSON object; re-save the table")
    return meta
