"""Volumes for the slicer: the :class:`Volume` model and file readers (GL formats: :mod:`slicer.gpu`).

Conventions (see ``docs/conventions.md`` and ``docs/volumes.md``)
-----------------------------------------------------------------
* ``Volume.data`` is indexed ``data[z, y, x]`` (C order, x fastest in memory,
  as GL uploads a 3D texture).  Shapes in file names, sidecars and on the
  command line are written x, y, z.
* Samples sit on grid nodes; the volume's box spans first to last node and is
  centred on the origin: ``box = [-extent/2, +extent/2]`` with
  ``extent = ((nx-1) sx, (ny-1) sy, (nz-1) sz)``.
* Readers keep the file's voxel order: array index i (fastest in the file)
  becomes world +x, j world +y, k world +z.  Nothing is reoriented (no
  RAS/LPS flip); the file's affine, where it has one, is kept in
  ``Volume.metadata`` for whoever needs anatomical directions.
"""
from __future__ import annotations

import json
import math
import re
import zlib
from pathlib import Path

import numpy as np

from preint.errors import InputError

#: Scalar types a Volume stores (their GL texture formats: slicer.gpu).
SUPPORTED_DTYPES = ("uint8", "uint16", "int16", "float32")

#: Names accepted for a raw file's element type (file names, sidecars, ``dtype=``).
DTYPE_NAMES = {
    "uint8": "u1", "u8": "u1", "uchar": "u1", "ubyte": "u1",
    "int8": "i1", "i8": "i1", "char": "i1",
    "uint16": "u2", "u16": "u2", "ushort": "u2",
    "int16": "i2", "i16": "i2", "short": "i2",
    "uint32": "u4", "u32": "u4", "int32": "i4", "i32": "i4",
    "float32": "f4", "f32": "f4", "float": "f4",
    "float64": "f8", "f64": "f8", "double": "f8",
}
DTYPE_NAMES.update({code: code for code in ("u1", "i1", "u2", "i2", "u4", "i4", "f4", "f8")})

#: File suffixes by format (lower case; ``.nii.gz`` is matched as a whole).
FORMATS = {
    "npy": (".npy",), "npz": (".npz",), "raw": (".raw", ".bin", ".dat"),
    "nifti": (".nii", ".nii.gz"), "nrrd": (".nrrd", ".nhdr"), "metaimage": (".mhd", ".mha"),
}

RANGE_SOURCES = {"tf": "transfer-function domain", "data": "data range", "given": "--range",
                 "percentile": "transfer-function percentile domain"}

_IO_HINT = "install it with `pip install preint-slicer[io]`"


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
        2 nodes per axis; float data must be finite.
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

    Notes
    -----
    Treat ``data`` as read-only: :attr:`data_range` is computed once.
    """

    def __init__(self, data, *, spacing=None, affine=None, name="volume", source=None,
                 metadata=None, notes=()):
        where = f"volume {str(source or name)!r}"
        self.name = str(name)
        self.source = None if source is None else str(source)
        self.metadata = dict(metadata or {})
        notes = list(notes)
        arr = _squeeze_trailing(np.asarray(data), where, order="[z, y, x]")
        arr, note = _convert_dtype(arr, where)
        if note:
            notes.append(note)
        # No copy: a memory map stays one (the GPU upload reads it, slicer.gpu.texture_data).
        self.data = arr
        if self.data.dtype.byteorder not in "=|":
            self.data = self.data.astype(self.data.dtype.newbyteorder("="))
        self.oriented = affine is not None
        if affine is None:
            self.spacing = _check_spacing((1.0, 1.0, 1.0) if spacing is None else spacing, where)
            self.affine = np.diag([*self.spacing, 1.0])
            self.affine[:3, 3] = -0.5 * self.extent          # unoriented: centred on the origin
        else:
            self.affine = _check_affine(affine, where)
            if spacing is not None:      # an explicit spacing keeps the file's directions
                scale = np.array(_check_spacing(spacing, where)) / np.linalg.norm(self.affine[:3, :3], axis=0)
                self.affine[:3, :3] *= scale
            self.spacing = tuple(float(v) for v in np.linalg.norm(self.affine[:3, :3], axis=0))
        self.affine.setflags(write=False)
        self.notes = tuple(notes)
        self._range = None
        self._percentiles = {}

    def __repr__(self):
        nx, ny, nz = self.shape_xyz
        return (f"Volume({self.name!r}, {nx}x{ny}x{nz} {self.data.dtype.name}, "
                f"spacing={self.spacing})")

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
        if self._range is None:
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
            from preint.transfer import percentile_range
            key = tuple(float(v) for v in tf_domain)
            if key not in self._percentiles:       # data is read-only: resolve once per domain
                self._percentiles[key] = percentile_range(self.data, key)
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
        data = self.data
        outside = np.count_nonzero(data < lo) + np.count_nonzero(data > hi)
        return outside / data.size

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
            data = self.data[::fz, ::fy, ::fx]
        else:
            data = self.data.astype(np.float64)
            for axis, k in enumerate((fz, fy, fx)):
                if k > 1:
                    starts = np.arange(0, data.shape[axis], k)
                    counts = np.diff(np.append(starts, data.shape[axis]))
                    shape = [1, 1, 1]
                    shape[axis] = -1
                    data = np.add.reduceat(data, starts, axis=axis) / counts.reshape(shape)
            if self.data.dtype.kind in "iu":
                data = np.rint(data)
            data = data.astype(self.data.dtype)
        spacing = tuple(s * k for s, k in zip(self.spacing, (fx, fy, fz)))
        affine = None
        if self.oriented:       # node 0 stays where it is; the steps grow by the factors
            affine = self.affine.copy()
            affine[:3, :3] *= np.array([fx, fy, fz], dtype=np.float64)
        return Volume(data, spacing=None if affine is not None else spacing, affine=affine,
                      name=self.name, source=self.source,
                      metadata={**self.metadata, "downsampled": (fx, fy, fz, method)},
                      notes=self.notes)


# -- loading --------------------------------------------------------------------
def load_volume(path, *, shape=None, dtype=None, spacing=None, endian=None, name=None) -> Volume:
    """Read a volume file.

    Parameters
    ----------
    path : str or Path
        ``.npy``, ``.npz``, ``.raw``/``.bin``/``.dat``, ``.nii``/``.nii.gz``
        (needs nibabel), ``.nrrd``/``.nhdr`` (needs pynrrd), ``.mhd``/``.mha``.
        A file with another suffix is read as raw when ``shape`` is given.
    shape : (nx, ny, nz) ints, optional
        Raw files only: node counts, x fastest in the file.
    dtype : str, optional
        Raw files only: element type (``uint8``, ``uint16``, ``int16``,
        ``float32``, ... see ``DTYPE_NAMES``).
    spacing : (sx, sy, sz) float, optional
        World units per node; overrides the file's spacing (default 1 for
        formats that carry none).
    endian : {"little", "big"}, optional
        Raw files only (default little).
    name : str, optional
        Label for the volume (default: the file name without suffixes).

    Returns
    -------
    Volume

    Raw files take shape, dtype, spacing, endian and offset from (in order of
    precedence) the arguments, a JSON sidecar (``file.raw.json`` or
    ``file.json``) and the file name (``head_256x256x128_uint8.raw``).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"volume file {str(path)!r} does not exist; check the path")
    if path.is_dir():
        raise InputError(f"volume path {str(path)!r} is a directory; give a volume file")
    fmt = _format_of(path)
    if fmt is None and shape is not None:
        fmt = "raw"
    if fmt is None:
        known = ", ".join(s for suffixes in FORMATS.values() for s in suffixes)
        raise InputError(f"volume file {str(path)!r} has an unknown suffix; use one of {known} "
                         "(or give shape=/--shape to read it as raw)")
    if fmt != "raw":
        for option, value in (("shape", shape), ("dtype", dtype), ("endian", endian)):
            if value is not None:
                raise InputError(f"option {option} is only for raw files, but {str(path)!r} is "
                                 f"{fmt} and describes itself; leave {option} out")
    reader = {"npy": _read_npy, "npz": _read_npz, "nifti": _read_nifti, "nrrd": _read_nrrd,
              "metaimage": _read_metaimage}
    try:
        if fmt == "raw":
            data, file_spacing, meta = _read_raw(path, shape=shape, dtype=dtype, spacing=spacing,
                                                 endian=endian)
        else:
            data, file_spacing, meta = reader[fmt](path)
    except OSError as exc:
        raise InputError(f"volume file {str(path)!r} cannot be read ({exc.strerror or exc}); "
                         "check that it exists and its permissions allow reading") from None
    notes = []
    if spacing is not None and file_spacing is not None and fmt != "raw":
        notes.append(f"spacing {tuple(spacing)} given overrides the file's {tuple(file_spacing)}")
    use = spacing if spacing is not None else (file_spacing if file_spacing is not None else (1, 1, 1))
    meta["format"] = fmt
    return Volume(data, spacing=_check_spacing(use, f"volume file {str(path)!r}"),
                  name=name or meta.pop("name", None) or _stem(path), source=str(path),
                  metadata=meta, notes=notes)


def _format_of(path):
    lower = path.name.lower()
    for fmt, suffixes in FORMATS.items():
        if any(lower.endswith(s) for s in suffixes):
            return fmt
    return None


def _stem(path):
    name = path.name
    for suffixes in FORMATS.values():
        for suffix in sorted(suffixes, key=len, reverse=True):
            if name.lower().endswith(suffix):
                return name[: -len(suffix)]
    return path.stem


def _read_npy(path):
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputError(f"volume file {str(path)!r} is not a readable .npy array ({exc}); "
                         "save it with numpy.save") from None
    return data, None, {}


def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (ValueError, OSError, zlib.error) as exc:
        raise InputError(f"volume file {str(path)!r} is not a readable .npz archive ({exc}); "
                         "save it with numpy.savez") from None
    key = next((k for k in ("data", "volume") if k in arrays), None)
    if key is None:
        others = [k for k in arrays if k != "spacing"]
        if len(others) != 1:
            raise InputError(f"volume file {str(path)!r} holds arrays {sorted(arrays)}; store the "
                             "volume under the key \"data\" (or \"volume\"), optionally with \"spacing\"")
        key = others[0]
    spacing = arrays.get("spacing")
    if spacing is not None:
        spacing = _check_spacing(spacing, f"key \"spacing\" of {str(path)!r}")
    return arrays[key], spacing, {"npz_key": key}


# -- raw --------------------------------------------------------------------------
_NAME_PATTERN = re.compile(r"(\d+)x(\d+)x(\d+)(?:[_\-.]([a-z]+\d*))?", re.IGNORECASE)
_SIDECAR_KEYS = ("shape", "dtype", "spacing", "endian", "offset", "name")


def _sidecar(path):
    for candidate in (path.with_name(path.name + ".json"), path.with_suffix(".json")):
        if candidate.is_file():
            try:
                info = json.loads(candidate.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise InputError(f"sidecar {str(candidate)!r} is not valid JSON ({exc}); "
                                 "fix the file or remove it") from None
            if not isinstance(info, dict):
                raise InputError(f"sidecar {str(candidate)!r} must hold a JSON object with keys "
                                 f"{', '.join(_SIDECAR_KEYS)}")
            unknown = sorted(set(info) - set(_SIDECAR_KEYS))
            if unknown:
                raise InputError(f"sidecar {str(candidate)!r} has unknown key(s) {unknown}; "
                                 f"the keys are {', '.join(_SIDECAR_KEYS)}")
            return info, candidate
    return {}, None


def _from_name(path):
    """Shape (x, y, z) and dtype from a name like ``head_256x256x128_uint8.raw``."""
    found = None
    for match in _NAME_PATTERN.finditer(path.name):
        found = match
    if found is None:
        return None, None
    dims = tuple(int(v) for v in found.groups()[:3])
    word = found.group(4)
    dtype = word.lower() if word and word.lower() in DTYPE_NAMES else None
    if dtype is None:
        # The dtype may stand elsewhere in the name (head_uint16_256x256x128.raw).
        words = re.split(r"[_\-.]", path.name.lower())
        dtype = next((w for w in words if w in DTYPE_NAMES), None)
    return dims, dtype


def _raw_dtype(dtype, endian, where):
    name = dtype.lower() if isinstance(dtype, str) else getattr(np.dtype(dtype), "name", str(dtype))
    if name not in DTYPE_NAMES:
        raise InputError(f"dtype {dtype!r} of {where} is unknown; use one of uint8, uint16, int16, "
                         "float32 (or int8, uint32, int32, float64, converted on load)")
    if endian not in ("little", "big"):
        raise InputError(f"endian {endian!r} of {where} is unknown; use \"little\" or \"big\"")
    return np.dtype(("<" if endian == "little" else ">") + DTYPE_NAMES[name])


def _read_raw(path, *, shape, dtype, spacing, endian):
    where = f"raw file {str(path)!r}"
    info, sidecar = _sidecar(path)
    name_shape, name_dtype = _from_name(path)
    shape = shape if shape is not None else info.get("shape", name_shape)
    dtype = dtype if dtype is not None else info.get("dtype", name_dtype)
    endian = endian if endian is not None else info.get("endian", "little")
    offset = info.get("offset", 0)
    if shape is None or dtype is None:
        missing = " and ".join(w for w, v in (("shape", shape), ("dtype", dtype)) if v is None)
        raise InputError(f"{where} does not say its {missing}; pass --shape X Y Z / --dtype "
                         "(shape=, dtype=), add a JSON sidecar or name it like "
                         "name_256x256x128_uint8.raw")
    try:
        dims = tuple(int(v) for v in shape)
        ok = len(dims) == 3 and all(int(v) == v for v in shape) and min(dims) >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"shape {shape!r} of {where} must be three positive whole numbers x y z")
    if not (isinstance(offset, int) and offset >= 0):
        raise InputError(f"offset {offset!r} in sidecar {str(sidecar)!r} must be a whole number "
                         "of bytes >= 0")
    dt = _raw_dtype(dtype, endian, where)
    nx, ny, nz = dims
    expected = nx * ny * nz * dt.itemsize
    actual = path.stat().st_size - offset
    if actual != expected:
        raise InputError(
            f"{where} has {actual} data bytes but shape {nx}x{ny}x{nz} of {dt.name} needs {expected} "
            f"({nx}*{ny}*{nz}*{dt.itemsize}{f', after an offset of {offset}' if offset else ''}); "
            "check the shape, dtype and offset")
    data = np.fromfile(path, dtype=dt, count=nx * ny * nz, offset=offset).reshape(nz, ny, nx)
    file_spacing = spacing if spacing is not None else info.get("spacing")
    meta = {"raw_dtype": dt.str, "offset": offset}
    if sidecar is not None:
        meta["sidecar"] = str(sidecar)
        if info.get("name"):
            meta["name"] = str(info["name"])
    return data, file_spacing, meta


# -- NIfTI / NRRD (optional dependencies) ---------------------------------------
def _read_nifti(path):
    try:
        import nibabel
    except ImportError:
        raise InputError(f"reading NIfTI file {str(path)!r} needs nibabel, which is not installed; "
                         f"{_IO_HINT}") from None
    try:
        img = nibabel.load(str(path))
        # dataobj applies the header's scl_slope/scl_inter when they are set.
        arr = np.asanyarray(img.dataobj)
    except Exception as exc:  # nibabel raises many types for broken files
        raise InputError(f"NIfTI file {str(path)!r} cannot be read ({exc}); check that it is a "
                         "complete .nii/.nii.gz file") from None
    zooms = tuple(float(z) for z in img.header.get_zooms()[:3])
    affine = np.asarray(img.affine, dtype=np.float64)
    meta = {"affine": affine, "orientation": "".join(nibabel.aff2axcodes(affine)),
            "units": img.header.get_xyzt_units()[0]}
    data = _xyz_to_zyx(arr, f"NIfTI file {str(path)!r}")
    return data, zooms if len(zooms) == 3 else None, meta


def _read_nrrd(path):
    try:
        import nrrd
    except ImportError:
        raise InputError(f"reading NRRD file {str(path)!r} needs pynrrd, which is not installed; "
                         f"{_IO_HINT}") from None
    try:
        # index_order="F": arr[i, j, k] with i the file's fastest axis, as nibabel gives.
        arr, header = nrrd.read(str(path), index_order="F")
    except Exception as exc:  # pynrrd raises several types for broken files
        raise InputError(f"NRRD file {str(path)!r} cannot be read ({exc}); check that it is a "
                         "valid NRRD file") from None
    spacing = None
    meta = {"nrrd_header": {k: v for k, v in header.items() if k != "data file"}}
    directions = header.get("space directions")
    if directions is not None:
        rows = [np.asarray(d, dtype=np.float64) for d in directions]
        spatial = [r for r in rows if r.ndim == 1 and r.size and np.all(np.isfinite(r))]
        if len(spatial) >= 3:
            spacing = tuple(float(np.linalg.norm(r)) for r in spatial[:3])
            meta["space_directions"] = np.array(spatial[:3])
    elif header.get("spacings") is not None:
        values = [float(v) for v in header["spacings"]]
        spacing = tuple(values[:3]) if len(values) >= 3 and all(map(math.isfinite, values[:3])) else None
    if header.get("space origin") is not None:
        meta["space_origin"] = np.asarray(header["space origin"], dtype=np.float64)
    if header.get("space") is not None:
        meta["orientation"] = header["space"]
    return _xyz_to_zyx(arr, f"NRRD file {str(path)!r}"), spacing, meta


def _xyz_to_zyx(arr, where):
    """``arr[i, j, k]`` (file's fastest axis first) -> ``data[k, j, i]``."""
    arr = _squeeze_trailing(np.asarray(arr), where, order="[x, y, z]")
    return arr.transpose(2, 1, 0) if arr.ndim == 3 else arr


# -- MetaImage --------------------------------------------------------------------
_MET_TYPES = {"MET_UCHAR": "u1", "MET_CHAR": "i1", "MET_USHORT": "u2", "MET_SHORT": "i2",
              "MET_UINT": "u4", "MET_INT": "i4", "MET_FLOAT": "f4", "MET_DOUBLE": "f8"}


def _read_metaimage(path):
    where = f"MetaImage file {str(path)!r}"
    blob = path.read_bytes()
    header, pos = {}, 0
    while True:
        end = blob.find(b"\n", pos)
        line_end = len(blob) if end < 0 else end
        line = blob[pos:line_end].decode("latin-1").strip()
        pos = line_end + 1
        if line:
            key, sep, value = line.partition("=")
            if not sep:
                raise InputError(f"{where} has a header line {line[:40]!r} without '='; "
                                 "each header line must read 'Key = Value'")
            header[key.strip()] = value.strip()
            if key.strip() == "ElementDataFile":
                break
        if end < 0:
            raise InputError(f"{where} has no ElementDataFile line; end the header with "
                             "'ElementDataFile = LOCAL' or the data file's name")

    def get(key, default=None):
        return header.get(key, default)

    def flag(key):
        return str(get(key, "False")).lower() in ("true", "1", "yes")

    def whole(key, default):
        try:
            return int(get(key, default))
        except ValueError:
            raise InputError(f"{where} has {key} {get(key)!r}; it must be a whole number") from None

    try:
        dims = [int(v) for v in get("DimSize", "").split()]
    except ValueError:
        dims = []
    ndims = whole("NDims", len(dims))
    if not dims or len(dims) != ndims:
        raise InputError(f"{where} needs 'DimSize' with NDims whole numbers (x y z); got "
                         f"DimSize {get('DimSize')!r}, NDims {get('NDims')!r}")
    if whole("ElementNumberOfChannels", 1) != 1:
        raise InputError(f"{where} has ElementNumberOfChannels {get('ElementNumberOfChannels')}; "
                         "only single-channel (scalar) volumes can be rendered")
    etype = get("ElementType")
    if etype not in _MET_TYPES:
        raise InputError(f"{where} has ElementType {etype!r}; use one of MET_UCHAR, MET_USHORT, "
                         "MET_SHORT, MET_FLOAT (or MET_CHAR, MET_UINT, MET_INT, MET_DOUBLE)")
    msb = flag("ElementByteOrderMSB") or flag("BinaryDataByteOrderMSB")
    dt = np.dtype((">" if msb else "<") + _MET_TYPES[etype])
    if get("BinaryData", "True").lower() not in ("true", "1"):
        raise InputError(f"{where} stores ASCII data (BinaryData = False); convert it to binary")
    spacing_text = get("ElementSpacing", get("ElementSize"))
    spacing = None
    if spacing_text is not None:
        try:
            spacing = [float(v) for v in spacing_text.split()]
        except ValueError:
            raise InputError(f"{where} has ElementSpacing {spacing_text!r}; give {ndims} numbers") from None
        if len(spacing) != ndims:
            raise InputError(f"{where} has ElementSpacing {spacing_text!r}; give {ndims} numbers")
    datafile = get("ElementDataFile")
    if datafile.upper() == "LOCAL":
        payload, data_where = blob[pos:], where
    elif datafile.upper().startswith("LIST") or "%" in datafile or " " in datafile:
        raise InputError(f"{where} splits its data over several files (ElementDataFile "
                         f"{datafile!r}); merge them into one file first")
    else:
        data_path = path.parent / datafile
        if not data_path.is_file():
            raise InputError(f"{where} names data file {datafile!r}, which does not exist beside "
                             "it; put the data file next to the header or fix ElementDataFile")
        payload, data_where = data_path.read_bytes(), f"MetaImage data file {str(data_path)!r}"
    count = math.prod(dims)
    expected = count * dt.itemsize
    header_size = whole("HeaderSize", 0)
    if flag("CompressedData"):
        if header_size > 0:
            payload = payload[header_size:]
        if get("CompressedDataSize") is not None:
            payload = payload[: whole("CompressedDataSize", 0)]
        try:
            payload = zlib.decompress(payload)
        except zlib.error as exc:
            raise InputError(f"{data_where} is marked CompressedData but does not inflate ({exc}); "
                             "check CompressedData and HeaderSize") from None
    elif header_size == -1:
        # -1: the data are the last bytes of the file, after a header of unknown size.
        payload = payload[len(payload) - expected:] if len(payload) >= expected else payload
    elif header_size > 0:
        payload = payload[header_size:]
    if len(payload) != expected:
        shape = "x".join(map(str, dims))
        raise InputError(f"{data_where} has {len(payload)} data bytes but DimSize {shape} of "
                         f"{etype} needs {expected}; check DimSize, ElementType and HeaderSize")
    # A writable copy, like every other reader's array.
    arr = np.frombuffer(payload, dtype=dt, count=count).reshape(dims[::-1]).copy()
    # reshape(dims[::-1]) gives C order [.., z, y, x]; squeeze on the x-first view.
    data = _xyz_to_zyx(arr.T, where)
    meta = {key: get(key) for key in ("TransformMatrix", "Offset", "CenterOfRotation",
                                      "AnatomicalOrientation") if get(key) is not None}
    if "AnatomicalOrientation" in meta:
        meta["orientation"] = meta["AnatomicalOrientation"]
    return data, tuple(spacing[:3]) if spacing else None, meta


# -- validation helpers ------------------------------------------------------------
def _squeeze_trailing(arr, where, *, order):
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


def _check_spacing(spacing, where):
    try:
        values = tuple(float(v) for v in np.asarray(spacing, dtype=np.float64).reshape(-1))
    except (TypeError, ValueError):
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
        raise InputError(f"spacing {spacing!r} of {where} must be three finite lengths > 0 "
                         "(sx, sy, sz in world units); fix it or pass --spacing SX SY SZ")
    return values


def _check_affine(affine, where):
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
    unit = cols / norms
    cos = np.abs(unit.T @ unit - np.eye(3))
    if cos.max() > 1e-4:
        angle = float(np.degrees(np.arcsin(min(1.0, cos.max()))))
        raise InputError(f"affine of {where} has shear (voxel axes {angle:.3g} degrees from "
                         "perpendicular); only rotations and scalings are rendered: resample the "
                         "volume onto a rectilinear grid first")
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
