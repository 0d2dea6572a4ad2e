"""Volumes for the slicer: the :class:`Volume` model and file readers (GL formats: :mod:`slicer.gl.gpu`).

Conventions (see ``docs/conventions.md`` and ``docs/volumes.md``)
-----------------------------------------------------------------
* ``Volume.data`` is indexed ``data[z, y, x]`` (C order, x fastest in memory,
  as GL uploads a 3D texture).  Shapes in file names, sidecars and on the
  command line are written x, y, z.
* Samples sit on grid nodes; the volume's box spans first to last node and is
  centred on the origin: ``box = [-extent/2, +extent/2]`` with
  ``extent = ((nx-1) sx, (ny-1) sy, (nz-1) sz)``.
* Readers (``slicer.io.readers``) keep the file's voxel order: array index i
  (fastest in the file) is x, j is y, k is z; oriented formats pass the
  voxel -> RAS+ mm affine (``Volume.affine``), the data are never resampled.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError
from preint.transfer import PERCENTILE_SAMPLES, percentile_range, sample_stride

from slicer.model.lazy import LazyArray, is_lazy
from slicer.numeric.unshear import shear_angle

__all__ = ["Volume", "read_block", "z_slabs", "SUPPORTED_DTYPES", "check_spacing", "check_affine",
           "squeeze_trailing"]

#: Scalar types a Volume stores (their GL texture formats: slicer.gl.gpu).
SUPPORTED_DTYPES = ("uint8", "uint16", "int16", "float32")

RANGE_SOURCES = {"tf": "transfer-function domain", "data": "data range", "given": "--range",
                 "percentile": "transfer-function percentile domain"}


class Volume:
    """A scalar volume on a regular grid of nodes.

    Parameters
    ----------
    data : (nz, ny, nx) array_like
        Scalars indexed ``[z, y, x]``.  uint8, uint16, int16 and float32 are
        kept as they are; other integer types are converted when that is
        lossless (to the first of uint8, uint16, int16 that holds the values),
        float16/float64 become float32 (recorded in :attr:`notes`).  A 4D
        array whose trailing axes are singletons is squeezed.  Needs at least
        2 nodes per axis; float data must be finite.  A *lazy array* (zarr,
        dask: ``.shape``, ``.dtype``, ``.ndim == 3``, ``__getitem__`` with 3
        slices; :mod:`slicer.model.lazy`) is kept unread as a
        :class:`slicer.model.lazy.LazyArray` that converts each block as it is read
        (wider integers are refused: their lossless type needs all values).
    spacing : (3,) float, optional
        Node spacing ``(sx, sy, sz)`` in world units (mm for scans); each > 0.
        Default 1, or the column lengths of ``affine``; given with ``affine``
        it rescales the affine's columns (directions kept).
    affine : (4, 4) array_like, optional
        Voxel index ``(i, j, k, 1)`` (``i`` along x, the fastest axis) to world
        (patient) coordinates, RAS+ millimetres for scans (docs/conventions.md).
        Rotations, reflections and per-axis scalings only: an affine with shear
        is refused.  None: the unoriented box centred on the origin, axes along
        the world axes (``oriented`` is False).
    name : str
        Short label for messages and image titles.
    source : str, optional
        Where the data came from (a path); named in error messages.
    metadata : dict, optional
        Format details worth keeping (affine, orientation, header fields).
    notes : sequence of str, optional
        Notes about conversions already made (readers pass theirs on).
    levels : sequence of Volume, optional
        Coarser versions of the same image (a multiscale pyramid, finest
        first), each with its own spacing and affine; :attr:`levels` starts with
        this volume.  The renderer picks one per frame (:mod:`slicer.planning.lod`).

    Notes
    -----
    Treat ``data`` as read-only: :attr:`data_range` is computed once.
    """

    def __init__(self, data, *, spacing=None, affine=None, name="volume", source=None,
                 metadata=None, notes=(), levels=None):
        where = f"volume {str(source or name)!r}"
        self.name = str(name)
        self.source = None if source is None else str(source)
        self.metadata = dict(metadata or {})
        notes = list(notes)
        self.data = _lazy_or_array(data, where, notes)
        self.levels = (self,) + _check_levels(levels, where)
        self.oriented = affine is not None
        if affine is None:
            self.spacing = check_spacing((1.0, 1.0, 1.0) if spacing is None else spacing, where)
            self.affine = np.diag([*self.spacing, 1.0])
            self.affine[:3, 3] = -0.5 * self.extent          # unoriented: centred on the origin
        else:
            self.affine = check_affine(affine, where)
            if spacing is not None:      # an explicit spacing keeps the file's directions
                scale = np.array(check_spacing(spacing, where)) / np.linalg.norm(self.affine[:3, :3], axis=0)
                self.affine[:3, :3] *= scale
            self.spacing = tuple(float(v) for v in np.linalg.norm(self.affine[:3, :3], axis=0))
        self.affine.setflags(write=False)
        self.notes = tuple(notes)
        self._range = None
        self._percentiles = {}

    def __repr__(self):
        nx, ny, nz = self.shape_xyz
        lazy = ", lazy" if self.lazy else ""
        return (f"Volume({self.name!r}, {nx}x{ny}x{nz} {self.data.dtype.name}{lazy}, "
                f"spacing={self.spacing})")

    @property
    def lazy(self) -> bool:
        """True when :attr:`data` is a :class:`slicer.model.lazy.LazyArray` (read block by block)."""
        return isinstance(self.data, LazyArray)

    # -- geometry ---------------------------------------------------------------
    @property
    def shape_xyz(self) -> tuple:
        """``(nx, ny, nz)`` node counts."""
        nz, ny, nx = self.data.shape
        return (nx, ny, nz)

    @property
    def extent(self) -> np.ndarray:
        """``(ex, ey, ez)`` = ``((nx-1) sx, (ny-1) sy, (nz-1) sz)`` world units, float64."""
        return (np.array(self.shape_xyz, dtype=np.float64) - 1.0) * np.array(self.spacing)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) direction cosines: column ``a`` is the world direction of voxel axis ``a`` (det ±1)."""
        return self.affine[:3, :3] / np.array(self.spacing)

    @property
    def center(self) -> np.ndarray:
        """World position of the box centre (the origin for unoriented volumes), float64 (3,)."""
        mid = 0.5 * (np.array(self.shape_xyz, dtype=np.float64) - 1.0)
        return self.affine[:3, :3] @ mid + self.affine[:3, 3]

    @property
    def box_to_world(self) -> np.ndarray:
        """(4, 4) rigid map (rotation, maybe a reflection) from the box frame to world.

        The *box frame* is the volume's own: axis-aligned, centred on the box,
        world units, ``box_min .. box_max``.  ``world = rotation @ p + center``.
        Unoriented volumes: the identity.  Lengths and angles are the same in
        both frames, so a renderer may integrate in the box frame.
        """
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.center
        return m

    @property
    def axis_codes(self) -> str:
        """Patient directions of the voxel axes in RAS+ world, e.g. ``"RAS"`` or ``"LSA"``.

        Each voxel axis gets the letter of the world axis it is most parallel to
        (R/L for x, A/P for y, S/I for z; the letter it points towards).
        """
        letters = (("L", "R"), ("P", "A"), ("I", "S"))
        out = []
        for col in self.rotation.T:
            axis = int(np.argmax(np.abs(col)))
            out.append(letters[axis][int(col[axis] > 0)])
        return "".join(out)

    @property
    def oblique(self) -> bool:
        """True when some voxel axis is not parallel to a world axis (within 1e-6)."""
        return bool(np.any(np.max(np.abs(self.rotation), axis=0) < 1.0 - 1e-6))

    @property
    def box_min(self) -> np.ndarray:
        """Lower box corner ``-extent/2`` (the node ``(0, 0, 0)``) in the box frame, float64 (3,)."""
        return -0.5 * self.extent

    @property
    def box_max(self) -> np.ndarray:
        """Upper box corner ``+extent/2`` (the last node) in the box frame, float64 (3,)."""
        return 0.5 * self.extent

    def node_positions(self):
        """Box-frame coordinates ``(x, y, z)`` of the nodes along each axis, float64 1D arrays."""
        return tuple(np.arange(n) * s + lo for n, s, lo in
                     zip(self.shape_xyz, self.spacing, self.box_min))

    # -- values -----------------------------------------------------------------
    @property
    def data_range(self) -> tuple:
        """``(min, max)`` of the data as floats (computed once)."""
        if self._range is None and self.lazy:         # chunk by chunk: never all at once
            lows, highs = zip(*((b.min(), b.max()) for b in map(self.data.__getitem__, self.data.blocks())))
            self._range = (float(min(lows)), float(max(highs)))
        elif self._range is None:
            self._range = (float(self.data.min()), float(self.data.max()))
        return self._range

    def resolve_range(self, scalar_range, tf_domain, *, domain_units="data"):
        """Choose the scalar range ``[lo, hi]`` the transfer function is stretched over.

        Parameters
        ----------
        scalar_range : None, "data" or (lo, hi)
            None: the transfer function's own domain; ``"data"``: the data's
            min/max; a pair: that range (the CLI's ``--range``).
        tf_domain : (2,) float
            The transfer function's domain.
        domain_units : {"data", "percentile"}
            The TF's :attr:`~preint.transfer.TransferFunction.domain_units`:
            a percentile domain is resolved against this volume's
            non-background voxels (:func:`preint.transfer.percentile_range`,
            a strided sample of at most ``PERCENTILE_SAMPLES`` voxels).

        Returns
        -------
        (lo, hi) : tuple of float
        source : str
            ``"transfer-function domain"``, ``"data range"``, ``"--range"`` or
            ``"transfer-function percentile domain"``.
        """
        if scalar_range is None and domain_units == "percentile":
            key = tuple(float(v) for v in tf_domain)
            if key not in self._percentiles:       # data is read-only: resolve once per domain
                self._percentiles[key] = percentile_range(_percentile_sample(self.data), key)
            return self._percentiles[key], RANGE_SOURCES["percentile"]
        if scalar_range is None:
            return _check_range(tf_domain, "the transfer function's domain"), RANGE_SOURCES["tf"]
        if isinstance(scalar_range, str):
            if scalar_range != "data":
                raise InputError(f"scalar_range {scalar_range!r} is not understood; "
                                 "pass None (transfer-function domain), \"data\" or a pair (lo, hi)")
            lo, hi = self.data_range
            if not lo < hi:
                raise InputError(f"volume {self.name!r} is constant ({lo:g}), so its data range is "
                                 "empty; give an explicit range (--range LO HI, scalar_range=(lo, hi))")
            return (lo, hi), RANGE_SOURCES["data"]
        return _check_range(scalar_range, "scalar_range (--range)"), RANGE_SOURCES["given"]

    def fraction_outside(self, lo, hi) -> float:
        """Fraction of nodes whose value lies outside ``[lo, hi]`` (the renderer clamps them)."""
        below, above = self._counts_outside(lo, hi)
        return (below + above) / self.data.size

    def fractions_outside(self, lo, hi) -> tuple:
        """``(below, above)``: fractions of nodes with value ``< lo`` and ``> hi`` (chunk-wise if lazy)."""
        below, above = self._counts_outside(lo, hi)
        return below / self.data.size, above / self.data.size

    def _counts_outside(self, lo, hi):
        if self.lazy:
            parts = (self.data[sl] for sl in self.data.blocks())
        else:           # z slabs: a memory map makes no volume-sized boolean array
            parts = (self.data[z0:z1] for z0, z1 in z_slabs(self.data))
        below = above = 0
        for part in parts:
            below += int(np.count_nonzero(part < lo))
            above += int(np.count_nonzero(part > hi))
        return below, above

    # -- resampling -------------------------------------------------------------
    def downsample(self, factor, *, method="box") -> "Volume":
        """A coarser copy for GPUs that cannot hold this one.

        Parameters
        ----------
        factor : int or (fx, fy, fz) ints
            Reduction per axis (>= 1).
        method : {"box", "stride"}
            "box": the mean of each block of ``factor`` nodes (a last partial
            block averages what it has); "stride": every ``factor``-th node.

        Returns
        -------
        Volume
            Same dtype (box means are rounded for integer data), spacing
            multiplied by the factor, ``n' = ceil(n / f)`` nodes per axis.  The
            extent may shrink by up to ``f - 1`` old spacings per axis.
        """
        try:
            f = np.broadcast_to(np.asarray(factor, dtype=np.float64), (3,))
        except (TypeError, ValueError):
            f = (0.0,)
        if len(f) != 3 or not all(float(v).is_integer() and v >= 1 for v in f):
            raise InputError(f"downsample factor {factor!r} must be a whole number >= 1 "
                             "(or three of them, x y z)")
        fx, fy, fz = (int(v) for v in f)
        if method not in ("box", "stride"):
            raise InputError(f"downsample method {method!r} is unknown; use \"box\" or \"stride\"")
        new_xyz = [-(-n // k) for n, k in zip(self.shape_xyz, (fx, fy, fz))]
        if min(new_xyz) < 2:
            raise InputError(f"downsampling volume {self.name!r} ({'x'.join(map(str, self.shape_xyz))}) "
                             f"by {fx, fy, fz} leaves fewer than 2 nodes on an axis; use a smaller factor")
        if method == "stride":
            data = np.ascontiguousarray(self.data[::fz, ::fy, ::fx])
        elif self.lazy:                 # block by block, blocks cut on multiples of the factor
            data = np.empty(new_xyz[::-1], dtype=self.data.dtype)
            for sl in self.data.blocks(step=(fz, fy, fx)):
                out = tuple(slice(s.start // k, -(-s.stop // k)) for s, k in zip(sl, (fz, fy, fx)))
                data[out] = _box_mean(self.data[sl], (fz, fy, fx))
        else:
            data = _box_mean(self.data, (fz, fy, fx))
        spacing = tuple(s * k for s, k in zip(self.spacing, (fx, fy, fz)))
        affine = None
        if self.oriented:       # node 0 stays where it is; the steps grow by the factors
            affine = self.affine.copy()
            affine[:3, :3] *= np.array([fx, fy, fz], dtype=np.float64)
        return Volume(data, spacing=None if affine is not None else spacing, affine=affine,
                      name=self.name, source=self.source,
                      metadata={**self.metadata, "downsampled": (fx, fy, fz, method)},
                      notes=self.notes)


def read_block(volume, lo_xyz=(0, 0, 0), hi_xyz=None) -> np.ndarray:
    """The nodes ``lo_xyz .. hi_xyz`` (inclusive, x y z) of ``volume``: ``(nz', ny', nx')`` array.

    C-contiguous, in the volume's dtype (a lazy volume's conversion applied);
    reads only that block of a lazy or memory-mapped volume.  ``hi_xyz`` None:
    the last node.
    """
    shape = volume.shape_xyz
    hi_xyz = tuple(n - 1 for n in shape) if hi_xyz is None else hi_xyz
    try:
        lo, hi = ([int(v) for v in np.asarray(p).reshape(3)] for p in (lo_xyz, hi_xyz))
    except (TypeError, ValueError):
        lo = hi = None
    if lo is None or not all(0 <= a <= b < n for a, b, n in zip(lo, hi, shape)):
        raise InputError(f"block {lo_xyz!r}..{hi_xyz!r} of volume {volume.name!r} must be node "
                         f"indices x y z with 0 <= lo <= hi < {shape}; fix the block bounds")
    sl = tuple(slice(a, b + 1) for a, b in zip(lo[::-1], hi[::-1]))
    return np.ascontiguousarray(volume.data[sl])


def z_slabs(data, *, slab_bytes=64 * 2 ** 20):
    """``(z0, z1)`` ranges of whole z slices of about ``slab_bytes`` each, covering ``data``."""
    nz, ny, nx = data.shape
    step = max(1, int(slab_bytes // max(ny * nx * np.dtype(data.dtype).itemsize, 1)))
    return [(z, min(z + step, nz)) for z in range(0, nz, step)]


def _box_mean(arr, factors_zyx):
    """Means of ``factor``-node groups per axis (a last partial group averages what it has)."""
    data = np.asarray(arr, dtype=np.float64)
    for axis, k in enumerate(factors_zyx):
        if k > 1:
            starts = np.arange(0, data.shape[axis], k)
            counts = np.diff(np.append(starts, data.shape[axis]))
            shape = [1, 1, 1]
            shape[axis] = -1
            data = np.add.reduceat(data, starts, axis=axis) / counts.reshape(shape)
    if arr.dtype.kind in "iu":
        data = np.rint(data)
    return data.astype(arr.dtype)


def _percentile_sample(data):
    """The strided sample :func:`preint.transfer.percentile_range` reads (read here for lazy data)."""
    if not isinstance(data, LazyArray):
        return data
    m = sample_stride(data.shape, PERCENTILE_SAMPLES)
    return data[::m, ::m, ::m]


# -- validation helpers ------------------------------------------------------------
def _lazy_or_array(data, where, notes):
    """``data`` as a LazyArray (unread) or a supported-dtype ndarray; conversions noted."""
    if isinstance(data, LazyArray):
        return data
    if is_lazy(data):
        arr = LazyArray(data, where=where)
        if arr.note:
            notes.append(arr.note)
        return arr
    arr = squeeze_trailing(np.asarray(data), where, order="[z, y, x]")
    arr, note = _convert_dtype(arr, where)
    if note:
        notes.append(note)
    # No copy: a memory map stays one (the GPU upload reads it, slicer.gl.gpu.texture_data).
    if arr.dtype.byteorder not in "=|":
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


def _check_levels(levels, where):
    levels = tuple(levels or ())
    if not all(isinstance(v, Volume) for v in levels):
        raise InputError(f"levels of {where} must be Volumes (coarser versions of it, finest first)")
    return levels


def squeeze_trailing(arr, where, *, order):
    """``arr`` with trailing singleton axes dropped; :class:`InputError` unless 3D, 2+ nodes per axis.

    ``order`` names the axes in messages (``"[z, y, x]"``, or the file's ``"[x, y, z]"``).
    """
    if arr.ndim > 3 and all(n == 1 for n in arr.shape[3:]):
        arr = arr.reshape(arr.shape[:3])
    if arr.ndim != 3:
        raise InputError(f"{where} has {arr.ndim} dimensions (shape {arr.shape}); a volume needs "
                         f"exactly 3 ({order}), so pick one 3D block or stack the slices")
    if min(arr.shape) < 2:
        raise InputError(f"{where} has shape {arr.shape} ({order}) with a single node on an axis; "
                         "a volume needs at least 2 nodes per axis")
    return arr


def _convert_dtype(arr, where):
    """(array in a supported dtype, note or None)."""
    name = arr.dtype.name
    if name in SUPPORTED_DTYPES:
        if name == "float32" and not np.all(np.isfinite(arr)):
            _raise_nonfinite(arr, where)
        return arr, None
    kind = arr.dtype.kind
    if kind in "iub":
        lo, hi = (int(arr.min()), int(arr.max())) if arr.size else (0, 0)
        for target in ("uint8", "uint16", "int16"):
            info = np.iinfo(target)
            if info.min <= lo and hi <= info.max:
                return arr.astype(target), f"converted {name} to {target} (lossless, values {lo}..{hi})"
        raise InputError(f"{where} is {name} with values {lo}..{hi}, outside uint16 and int16; "
                         "rescale it or convert it to float32 before loading")
    if kind == "f":
        if not np.all(np.isfinite(arr)):
            _raise_nonfinite(arr, where)
        with np.errstate(over="ignore"):
            out = arr.astype(np.float32)
        if not np.all(np.isfinite(out)):
            raise InputError(f"{where} has {name} values beyond the float32 range "
                             f"(max |v| {float(np.max(np.abs(arr))):g}); rescale it before loading")
        return out, f"converted {name} to float32"
    raise InputError(f"{where} has dtype {name}, which is not a scalar type a volume can hold; "
                     f"use one of {', '.join(SUPPORTED_DTYPES)}")


def _raise_nonfinite(arr, where):
    bad = int(arr.size - np.count_nonzero(np.isfinite(arr)))
    raise InputError(f"{where} has {bad} NaN or infinite value(s); replace them "
                     "(e.g. numpy.nan_to_num) before loading")


def check_spacing(spacing, where):
    """``spacing`` as three floats, finite, > 0 and in :data:`SPACING_RANGE`, else :class:`InputError`."""
    try:
        values = tuple(float(v) for v in np.asarray(spacing, dtype=np.float64).reshape(-1))
    except (TypeError, ValueError):
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
        raise InputError(f"spacing {spacing!r} of {where} must be three finite lengths > 0 "
                         "(sx, sy, sz in world units); fix it or pass --spacing SX SY SZ")
    _check_spacing_range(values, where)
    return values


#: Voxel spacings a frame can be computed with in float32 GL and float64 camera arithmetic
#: (nm to thousands of km in mm): outside, depths and extents lose every digit or overflow.
SPACING_RANGE = (1e-9, 1e9)


def _check_spacing_range(values, where):
    lo, hi = SPACING_RANGE
    bad = [v for v in values if not lo <= v <= hi]
    if bad:
        raise InputError(f"spacing {bad[0]:g} of {where} is outside [{lo:g}, {hi:g}] world units; "
                         "give the voxel spacing in a unit such as mm (--spacing SX SY SZ)")


def check_affine(affine, where):
    """A float64 copy of a voxel->world affine: finite, last row (0, 0, 0, 1), no shear."""
    try:
        m = np.array(affine, dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)) or \
            not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0), rtol=0, atol=1e-9):
        raise InputError(f"affine of {where} must be a finite 4x4 matrix with last row 0 0 0 1 "
                         "(voxel index -> world); fix the file's orientation header")
    cols = m[:3, :3]
    norms = np.linalg.norm(cols, axis=0)
    if not np.all(norms > 0):
        raise InputError(f"affine of {where} has a zero column (a voxel step of length 0); "
                         "fix the file's spacing or orientation header")
    _check_spacing_range(norms, where)
    angle = shear_angle(m)
    if angle:
        raise InputError(f"affine of {where} has shear (voxel axes {angle:.3g} degrees from "
                         "perpendicular); only rotations and scalings are rendered: resample the "
                         "volume onto a rectilinear grid first (slicer.numeric.unshear.unshear does; "
                         "load_volume does it for files)")
    m[3] = (0.0, 0.0, 0.0, 1.0)
    return m


def _check_range(pair, what):
    try:
        lo, hi = (float(v) for v in pair)
    except (TypeError, ValueError):
        raise InputError(f"{what} {pair!r} must be two numbers (lo, hi)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"{what} ({lo:g}, {hi:g}) must be finite with lo < hi; swap or fix the values")
    return (lo, hi)

