"""Lazy volume data: arrays read block by block on demand (Zarr, Dask, HDF5 datasets...).

A *lazy array* is any object with ``.shape`` ``(nz, ny, nx)``, ``.dtype``,
``.ndim == 3`` and ``__getitem__(tuple of 3 slices)`` returning an array; zarr
and dask arrays qualify.  :class:`LazyArray` wraps one for
:class:`slicer.model.volume.Volume`: it applies the volume's dtype rules to each block
as it is read (so ``LazyArray.dtype`` is what the renderer sees), and offers
:meth:`LazyArray.blocks`, chunk-aligned blocks of bounded size for reductions
(data range, fraction outside a range, downsampling) that never hold the whole
array.  ``np.asarray(lazy)`` reads everything (block by block into one
array): only for volumes that fit in memory, such as a texture upload.
"""
from __future__ import annotations

import itertools
import math
import threading
from collections import OrderedDict

import numpy as np

from preint.errors import InputError

__all__ = ["LazyArray", "Selection", "is_lazy", "chunk_shape", "BLOCK_BYTES", "CHUNK_CACHE_BYTES"]

#: Target bytes of one block in chunk-wise reductions (a multiple of the chunks, at most this).
BLOCK_BYTES = 32 << 20
#: Chunk shape assumed for sources that do not name one (read in z slabs of this many).
DEFAULT_SLAB = 16
#: Decoded chunks a LazyArray keeps (LRU, bytes) for small block reads: neighbouring bricks
#: and their aprons share chunks, which would otherwise be fetched and decoded again.
CHUNK_CACHE_BYTES = 64 << 20


def is_lazy(data) -> bool:
    """True for an array-like that is not an ndarray but has shape, dtype and ``__getitem__``."""
    if isinstance(data, np.ndarray):
        return False
    if not all(hasattr(data, name) for name in ("shape", "dtype", "ndim", "__getitem__")):
        return False
    try:
        np.dtype(data.dtype)
    except TypeError:
        return False
    return True


def chunk_shape(source, shape):
    """The source's chunk edge per axis (zarr ``.chunks``, dask ``.chunksize``), else z slabs."""
    for name in ("chunksize", "chunks"):
        value = getattr(source, name, None)
        try:
            got = tuple(int(v) for v in value)
        except (TypeError, ValueError):
            continue
        if len(got) == len(shape) and all(v >= 1 for v in got):
            return tuple(min(c, n) for c, n in zip(got, shape))
    return (min(DEFAULT_SLAB, shape[0]),) + tuple(shape[1:])


def _unit_box(key, shape):
    """``((start, stop),) * 3`` of a key of integers and step-1 slices (None otherwise)."""
    box = []
    for k, n in zip(key, shape):
        if isinstance(k, (int, np.integer)):
            k = int(k) + n if k < 0 else int(k)
            if not 0 <= k < n:
                return None
            box.append((k, k + 1))
        elif isinstance(k, slice) and k.step in (None, 1):
            a, b, _ = k.indices(n)
            if b <= a:
                return None
            box.append((a, b))
        else:
            return None
    return tuple(box)


def lazy_dtype(dtype, where):
    """``(target dtype, note or None)`` for a lazy source of ``dtype`` (no values are read).

    uint8, uint16, int16 and float32 are kept; bool and int8 widen losslessly
    (uint8, int16); float16/float64 become float32.  Wider integers would need
    the data's range to pick a lossless type, which means reading all of it,
    so they are refused with what to do instead.
    """
    dtype = np.dtype(dtype)
    name = dtype.newbyteorder("=").name if dtype.byteorder not in "=|" else dtype.name
    if name in ("uint8", "uint16", "int16", "float32"):
        return np.dtype(name), None
    if name == "bool":
        return np.dtype("uint8"), "converted bool to uint8 per block"
    if name == "int8":
        return np.dtype("int16"), "converted int8 to int16 per block (lossless)"
    if dtype.kind == "f":
        return np.dtype("float32"), f"converted {name} to float32 per block"
    if dtype.kind in "iu":
        raise InputError(f"{where} is a lazy {name} array: choosing a lossless type would read all of "
                         "it; convert it first (e.g. dask_array.astype('uint16') or 'float32'), or "
                         "pass numpy.asarray(data) if it fits in memory")
    raise InputError(f"{where} has dtype {name}, which is not a scalar type a volume can hold; "
                     "use one of uint8, uint16, int16, float32")


class Selection:
    """The last three axes of ``source`` at fixed ``lead`` indices (e.g. one time point and channel).

    A lazy array itself: ``Selection(arr, (t, c))[sz, sy, sx]`` reads ``arr[t, c, sz, sy, sx]``.
    """

    def __init__(self, source, lead):
        self.source, self.lead = source, tuple(int(i) for i in lead)
        self.shape = tuple(int(n) for n in source.shape[len(self.lead):])
        self.dtype = np.dtype(source.dtype)
        self.ndim = len(self.shape)
        self.chunks = chunk_shape(source, tuple(source.shape))[len(self.lead):]

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        return self.source[self.lead + key]

    @property
    def vindex(self):
        inner = getattr(self.source, "vindex", None)
        if inner is None:
            return None
        lead = self.lead
        shape_of = np.broadcast_shapes

        class _V:
            def __getitem__(self, key):
                idx = np.broadcast_arrays(*key)
                full = tuple(np.full(shape_of(idx[0].shape), i) for i in lead) + tuple(idx)
                return inner[full]
        return _V()


class LazyArray:
    """A lazy ``(nz, ny, nx)`` source read through the volume's dtype rules.

    Parameters
    ----------
    source : lazy array
        ``source[z0:z1, y0:y1, x0:x1]`` returns the values; 4D sources whose
        trailing axes are singletons are read with index 0 there.
    where : str
        What to call it in errors (``"volume 'name'"``).

    Attributes
    ----------
    shape : (3,) tuple of int
    dtype : numpy.dtype
        The converted type (what every read returns).
    chunks : (3,) tuple of int
        The source's chunk edges ``(cz, cy, cx)``.
    note : str or None
        The conversion applied per block, if any.
    cache_bytes : int
        Capacity of the decoded-chunk LRU cache (default :data:`CHUNK_CACHE_BYTES`;
        0 turns it off).  Reads of at most a quarter of it (bricks, pick
        points) go through whole chunks kept there; larger reads go straight
        to the source.  ``cache_hits`` / ``cache_misses`` count chunk look-ups.
    """

    def __init__(self, source, *, where):
        shape = tuple(int(n) for n in source.shape)
        if len(shape) > 3 and all(n == 1 for n in shape[3:]):
            self._tail = (0,) * (len(shape) - 3)
            shape = shape[:3]
        else:
            self._tail = ()
        if len(shape) != 3:
            raise InputError(f"{where} has {len(shape)} dimensions (shape {tuple(source.shape)}); a "
                             "volume needs exactly 3 ([z, y, x]), so pick one 3D block")
        if min(shape) < 2:
            raise InputError(f"{where} has shape {shape} ([z, y, x]) with a single node on an axis; "
                             "a volume needs at least 2 nodes per axis")
        self.source, self.shape, self.where = source, shape, where
        self.source_dtype = np.dtype(source.dtype)
        self.dtype, self.note = lazy_dtype(self.source_dtype, where)
        self.chunks = chunk_shape(source, shape + (1,) * len(self._tail))[:3]
        self.cache_bytes = CHUNK_CACHE_BYTES
        self.cache_hits = self.cache_misses = 0
        self._cache, self._cached_bytes, self._lock = OrderedDict(), 0, threading.Lock()

    ndim = 3

    def __getstate__(self):
        """Pickled without the cache and its lock (e.g. sent to a Dask worker): the source travels."""
        state = dict(self.__dict__)
        state.update(_cache=None, _cached_bytes=0, _lock=None, cache_hits=0, cache_misses=0)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._cache, self._lock = OrderedDict(), threading.Lock()

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def nbytes(self) -> int:
        """Bytes of the whole array in the converted type."""
        return self.size * self.dtype.itemsize

    def __repr__(self):
        return (f"LazyArray({type(self.source).__module__}.{type(self.source).__name__}, "
                f"shape={self.shape}, dtype={self.dtype.name}, chunks={self.chunks})")

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        if any(isinstance(k, (list, np.ndarray)) for k in key):
            return self._points(key)
        if len(key) > 3 or any(k is Ellipsis or k is None for k in key):
            raise InputError(f"{self.where}: a lazy volume is read with up to 3 slices or integers "
                             f"[z, y, x], got {key!r}")
        key = key + (slice(None),) * (3 - len(key))
        box = _unit_box(key, self.shape)
        if box is not None and math.prod(b - a for a, b in box) * self.dtype.itemsize * 4 <= self.cache_bytes:
            return self._from_chunks(box, key)
        return self._convert(self._read(key))

    def _read(self, key):
        try:
            return np.asarray(self.source[key + self._tail])
        except InputError:
            raise
        except Exception as exc:  # a store, network or codec failure mid-read
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise InputError(f"{self.where}: reading block {key!r} failed ({text}); check that the "
                             "store is complete and reachable") from None

    def _from_chunks(self, box, key):
        """The block ``box`` ((start, stop) per axis) assembled from cached whole chunks."""
        out = np.empty(tuple(b - a for a, b in box), dtype=self.dtype)
        ranges = [range(a // c, (b - 1) // c + 1) for (a, b), c in zip(box, self.chunks)]
        for index in itertools.product(*ranges):
            lo = [i * c for i, c in zip(index, self.chunks)]
            chunk = self._chunk(index, lo)
            src = tuple(slice(max(a, l) - l, min(b, l + n) - l) for (a, b), l, n in zip(box, lo, chunk.shape))
            dst = tuple(slice(max(a, l) - a, min(b, l + n) - a) for (a, b), l, n in zip(box, lo, chunk.shape))
            out[dst] = chunk[src]
        return out[tuple(slice(None, None, k.step) if isinstance(k, slice) else 0 for k in key)]

    def _chunk(self, index, lo):
        with self._lock:
            got = self._cache.get(index)
            if got is not None:
                self._cache.move_to_end(index)
                self.cache_hits += 1
                return got
        sl = tuple(slice(a, min(a + c, n)) for a, c, n in zip(lo, self.chunks, self.shape))
        chunk = self._convert(self._read(sl))
        with self._lock:
            self.cache_misses += 1
            if index not in self._cache:
                self._cache[index] = chunk
                self._cached_bytes += chunk.nbytes
            while self._cached_bytes > self.cache_bytes and self._cache:
                self._cached_bytes -= self._cache.popitem(last=False)[1].nbytes
        return chunk

    def _points(self, key):
        """Integer-array (pointwise) indexing: zarr/dask ``vindex``, else one read per point."""
        idx = np.broadcast_arrays(*(np.asarray(k, dtype=np.int64) for k in key))
        vindex = getattr(self.source, "vindex", None)
        if vindex is not None and not self._tail:
            return self._convert(np.asarray(vindex[tuple(idx)]))
        flat = [a.ravel() for a in idx]
        out = np.array([self[tuple(slice(int(a[i]), int(a[i]) + 1) for a in flat)].reshape(())
                        for i in range(flat[0].size)], dtype=self.dtype)
        return out.reshape(idx[0].shape)

    def _convert(self, arr):
        if arr.dtype != self.dtype:
            if self.dtype.kind == "f" and arr.dtype.kind == "f":
                with np.errstate(over="ignore"):
                    arr = arr.astype(self.dtype)
            else:
                arr = arr.astype(self.dtype)
        if self.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            bad = int(arr.size - np.count_nonzero(np.isfinite(arr)))
            raise InputError(f"{self.where} has {bad} NaN, infinite or beyond-float32 value(s) in a "
                             "block read; replace them (e.g. numpy.nan_to_num) in the store before "
                             "rendering")
        return np.ascontiguousarray(arr)

    def __array__(self, dtype=None, copy=None):
        out = np.empty(self.shape, dtype=self.dtype)
        for sl in self.blocks():
            out[sl] = self[sl]
        return out if dtype is None else out.astype(dtype, copy=False)

    def block_shape(self, target_bytes=None):
        """Chunk multiples ``(bz, by, bx)`` of at most ``target_bytes`` (default :data:`BLOCK_BYTES`;
        one chunk if a chunk is larger)."""
        target_bytes = BLOCK_BYTES if target_bytes is None else target_bytes
        block = list(self.chunks)
        for axis in (2, 1, 0):              # grow x first: reads stay contiguous in the store
            while block[axis] < self.shape[axis]:
                grown = min(2 * block[axis], self.shape[axis])
                if math.prod(block) // block[axis] * grown * self.dtype.itemsize > target_bytes:
                    break
                block[axis] = grown
        return tuple(block)

    def blocks(self, block=None, *, step=(1, 1, 1)):
        """Slices ``(sz, sy, sx)`` tiling the array in chunk-aligned blocks, C order.

        ``step``: block starts are rounded down to multiples of it (and block
        edges are multiples of it), for reductions over groups of ``step`` nodes.
        """
        block = self.block_shape() if block is None else block
        block = [max(b // s, 1) * s for b, s in zip(block, step)]
        starts = [range(0, n, b) for n, b in zip(self.shape, block)]
        for z0, y0, x0 in itertools.product(*starts):
            yield tuple(slice(a, min(a + b, n)) for a, b, n in zip((z0, y0, x0), block, self.shape))
