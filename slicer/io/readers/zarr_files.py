"""Zarr arrays and OME-Zarr (NGFF 0.4 / 0.5) multiscale images, local or through fsspec.

A location is a folder (``.zarr``, or holding ``zarr.json`` / ``.zarray`` /
``.zattrs``), a URL fsspec can open (``memory://``, ``http(s)://``, ``s3://``
with the right fsspec plugin), or a zarr store object.  Nothing but metadata
is read here: every level becomes a :class:`slicer.model.volume.Volume` holding a
:class:`slicer.model.lazy.LazyArray`, and voxels are read block by block when
something needs them (a texture upload, brick ranges, a range).

OME-Zarr: the first ``multiscales`` entry (``.zattrs`` for 0.4, ``zarr.json``
``attributes.ome`` for 0.5); its axes (``t``, ``c``, ``z``, ``y``, ``x`` or a
subset; exactly three of type space), each dataset's ``scale`` and
``translation`` (then the multiscale's own), space units converted to mm.
The affine of a level is ``diag(scale) + translation`` (x y z): the NGFF
physical frame, not a patient frame (``metadata["space"]`` says so).
Needs the ``zarr`` extra (``pip install preint-slicer[zarr]``).
"""
from __future__ import annotations

import json
import os

import numpy as np

from preint.errors import InputError

from slicer.model.lazy import LazyArray, Selection
from slicer.model.volume import Volume, check_spacing
from slicer.io.readers.common import choose_index, no_axis, quote, reason

__all__ = ["read_zarr", "is_zarr_location", "CountingStore", "ReadCounts", "UNITS_MM", "MARKERS"]

#: Files that make a folder a Zarr array or group (v3, v2).
MARKERS = ("zarr.json", ".zarray", ".zattrs", ".zgroup")
#: Length of one NGFF (UDUNITS) space unit in mm.
UNITS_MM = {"angstrom": 1e-7, "picometer": 1e-9, "nanometer": 1e-6, "micrometer": 1e-3,
            "millimeter": 1.0, "centimeter": 10.0, "decimeter": 100.0, "meter": 1e3,
            "kilometer": 1e6, "inch": 25.4, "foot": 304.8, "micron": 1e-3}
ZARR_HINT = "install it with `pip install preint-slicer[zarr]`"


def is_zarr_location(path) -> bool:
    """True for a ``.zarr`` path or a folder holding a Zarr marker file."""
    path = os.fspath(path)
    if path.rstrip("/").lower().endswith(".zarr"):
        return True
    return os.path.isdir(path) and any(os.path.exists(os.path.join(path, m)) for m in MARKERS)


def read_zarr(location, *, channel=None, time=None, level=None, spacing=None, name=None):
    """Open a Zarr array or an OME-Zarr image lazily as a :class:`~slicer.model.volume.Volume`.

    Parameters
    ----------
    location : str, os.PathLike or zarr store
        Folder, URL (through fsspec) or store.
    channel : int or str, optional
        OME-Zarr channel index (or its omero label); needed when there are several.
    time : int, optional
        OME-Zarr time point; needed when there are several.
    level : int, optional
        The pyramid level to return alone (0 finest).  None: level 0 with the
        coarser levels in ``Volume.levels`` for level of detail (:mod:`slicer.planning.lod`).
    spacing : (sx, sy, sz) float, optional
        Overrides level 0's spacing (mm); coarser levels keep their ratios to it.
    name : str, optional

    Returns
    -------
    Volume
        Lazy (``Volume.lazy``); ``metadata["levels"]`` lists every level's
        ``shape_xyz``, ``spacing`` (mm) and ``chunks_xyz``.
    """
    try:
        import zarr  # deferred: optional extra (zarr)
    except ImportError:
        raise InputError(f"reading Zarr {quote(location)} needs zarr; {ZARR_HINT}") from None
    where = f"Zarr {quote(location)}"
    node = _open(zarr, location, where)
    if isinstance(node, zarr.Array):
        levels, meta = _plain_array(node, where), {"format": "zarr"}
    else:
        levels, meta = _multiscale(zarr, node, where, channel, time)
    for option, value in (("channel", channel), ("time", time)):
        if value is not None and option not in meta:
            raise no_axis(where, option)
    return _volumes(levels, meta, where, level, spacing, name or _stem(location),
                    str(location) if isinstance(location, (str, os.PathLike)) else repr(location))


def _open(zarr, location, where):
    target = os.fspath(location) if isinstance(location, os.PathLike) else location
    try:
        return zarr.open(store=target, mode="r")
    except ImportError as exc:
        raise InputError(f"{where} needs a package to reach it ({reason(exc)}); install "
                         "fsspec and aiohttp (`pip install preint-slicer[zarr]`)") from None
    except Exception as exc:  # zarr, fsspec and aiohttp raise many types for a missing/bad store
        raise InputError(f"{where} cannot be opened as a Zarr array or group ({reason(exc)}); "
                         "check the path or URL and that it holds zarr.json or .zarray/.zattrs (URLs "
                         "are read as Zarr only)") from None


def _plain_array(arr, where):
    """One level: a 3D array (leading singleton axes dropped), unit spacing."""
    shape = tuple(arr.shape)
    lead = len(shape) - 3
    if lead < 0 or any(n != 1 for n in shape[:lead]):
        raise InputError(f"{where} is a Zarr array of shape {shape}; a volume needs 3 axes "
                         "[z, y, x] (leading axes of size 1 are dropped): write an OME-Zarr "
                         "image with axes metadata to choose a channel or time point")
    return [dict(path="", data=Selection(arr, (0,) * lead), scale=None, translation=(0.0,) * 3)]


def _multiscale(zarr, group, where, channel, time):
    attrs = _attrs(group)
    ome = attrs.get("ome", attrs)
    ms = ome.get("multiscales")
    if not ms:
        arrays = sorted(k for k, v in group.members() if isinstance(v, zarr.Array))
        hint = (f"open one of its arrays instead ({', '.join(arrays[:8])})" if arrays else
                "it holds no arrays; point at an OME-Zarr image or a Zarr array")
        raise InputError(f"{where} is a Zarr group without OME-Zarr multiscales metadata; {hint}")
    try:
        image = ms[0]
        axes = _axes(image, where)
        datasets = list(image["datasets"])
        paths = [str(d["path"]) for d in datasets]
    except (KeyError, TypeError, IndexError) as exc:
        raise InputError(f"{where} has malformed OME-Zarr multiscales metadata (missing "
                         f"{reason(exc)}); fix or rewrite it (NGFF 0.4/0.5)") from None
    lead, meta = _lead_index(group, paths[0], axes, ome, where, channel, time)
    meta.update(format="ome-zarr", ngff_version=str(ome.get("version", image.get("version", "?"))),
                axes="".join(a["name"] for a in axes))
    units = [a.get("unit") for a in axes[-3:]]
    meta["units"] = units[::-1]
    to_mm = np.array([_unit_mm(u, where) for u in units[::-1]])
    outer = _transform(image.get("coordinateTransformations"), len(axes), where)
    levels = []
    for d, path in zip(datasets, paths):
        arr = _member(zarr, group, path, where)
        if arr.ndim != len(axes):
            raise InputError(f"{where} level {path!r} has {arr.ndim} axes but the metadata names "
                             f"{len(axes)} ({meta['axes']}); fix the multiscales axes")
        scale, trans = _transform(d.get("coordinateTransformations"), len(axes), where)
        scale, trans = scale * outer[0], trans * outer[0] + outer[1]
        levels.append(dict(path=path, data=Selection(arr, lead),
                           scale=tuple(scale[-3:][::-1] * to_mm),
                           translation=tuple(trans[-3:][::-1] * to_mm)))
    return levels, meta


def _attrs(group):
    try:
        return dict(group.attrs)
    except Exception:  # a damaged .zattrs: report it as missing metadata
        return {}


def _axes(image, where):
    axes = image.get("axes")
    if axes is None:        # NGFF <= 0.3: no axes, 5D t c z y x
        axes = ["t", "c", "z", "y", "x"]
    axes = [{"name": a, "type": {"t": "time", "c": "channel"}.get(a, "space")} if isinstance(a, str)
            else dict(a) for a in axes]
    space = [a["name"] for a in axes if a.get("type") == "space"]
    if len(space) != 3 or any(a.get("type") != "space" for a in axes[-3:]):
        raise InputError(f"{where} has space axes {space} (axes {[a['name'] for a in axes]}); a "
                         "volume needs exactly three (z, y, x), last")
    return axes


def _lead_index(group, path0, axes, ome, where, channel, time):
    """The index into the non-space axes for ``channel`` and ``time`` (validated), and metadata."""
    import zarr  # deferred: optional extra (zarr)
    shape = _member(zarr, group, path0, where).shape
    meta, lead = {}, []
    labels = [str(c.get("label", "")) for c in ome.get("omero", {}).get("channels", [])]
    for a, n in zip(axes[:-3], shape[:-3]):
        kind = a.get("type")
        option = {"time": "time", "channel": "channel"}.get(kind)
        value = {"time": time, "channel": channel}.get(kind)
        if option is None:
            if n != 1:
                raise InputError(f"{where} has a {kind or 'custom'} axis {a['name']!r} of {n}; only "
                                 "time and channel axes can be chosen (--time, --channel)")
            lead.append(0)
            continue
        value = choose_index(where, option, value, n, f"{a['name']!r} axis", labels)
        lead.append(value)
        meta.update({option: value, f"{option}_count": n})
    return tuple(lead), meta


def _member(zarr, group, path, where):
    try:
        arr = group[path]
    except Exception as exc:  # KeyError or a store error
        raise InputError(f"{where} lists level {path!r} but it cannot be opened ({reason(exc)}); "
                         "the pyramid is incomplete") from None
    if not isinstance(arr, zarr.Array):
        raise InputError(f"{where} level {path!r} is a group, not an array; fix the multiscales paths")
    return arr


def _transform(items, ndim, where):
    """``(scale, translation)`` float64 ``(ndim,)`` from an NGFF coordinateTransformations list."""
    scale, trans = np.ones(ndim), np.zeros(ndim)
    for t in items or []:
        kind = t.get("type")
        if kind == "identity":
            continue
        if kind not in ("scale", "translation") or "path" in t:
            raise InputError(f"{where} has a coordinate transformation {kind!r}"
                             f"{' stored in a file' if 'path' in t else ''}; only inline scale and "
                             "translation are read: rewrite the metadata")
        values = np.asarray(t.get(kind), dtype=np.float64)
        if values.shape != (ndim,) or not np.all(np.isfinite(values)) or \
                (kind == "scale" and not np.all(values > 0)):
            raise InputError(f"{where} has {kind} {t.get(kind)!r}; it needs {ndim} finite numbers"
                             f"{' > 0' if kind == 'scale' else ''}, one per axis")
        if kind == "scale":
            scale = scale * values
        else:
            trans = trans + values
    return scale, trans


def _unit_mm(unit, where):
    if unit is None:
        return 1.0
    if unit not in UNITS_MM:
        raise InputError(f"{where} has space unit {unit!r}; use one of {', '.join(UNITS_MM)} "
                         "(or give the spacing with --spacing)")
    return UNITS_MM[unit]


def _volumes(levels, meta, where, level, spacing, name, source):
    """The Volume of the chosen level (or of level 0 with the others as its ``levels``)."""
    notes = []
    if meta.get("format") == "zarr" or any(u is None for u in meta.get("units", ())):
        notes.append("the store gives no space unit; its numbers are used as mm (pass spacing= / "
                     "--spacing)")
    factor = np.ones(3)
    if spacing is not None:
        given = np.array(check_spacing(spacing, where))
        factor = given / np.array(levels[0]["scale"] or (1.0, 1.0, 1.0))
        notes.append(f"spacing {tuple(given.tolist())} given overrides the store's (all levels scaled)")
    table = [dict(path=lv["path"], shape_xyz=tuple(int(n) for n in lv["data"].shape[::-1]),
                  spacing=tuple(float(v) for v in np.array(lv["scale"] or (1.0,) * 3) * factor),
                  chunks_xyz=tuple(int(n) for n in lv["data"].chunks[::-1])) for lv in levels]
    meta = {**meta, "levels": table, "space": "NGFF physical frame (x y z, mm), not a patient frame"}
    if level is not None:
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or \
                not 0 <= level < len(levels):
            raise InputError(f"level {level!r} of {where} is not one of 0..{len(levels) - 1} "
                             f"({len(levels)} levels); choose one with --level / level=")
        levels, table = [levels[level]], [table[level]]
    first = 0 if level is None else int(level)
    vols = []
    for k, (lv, row) in enumerate(zip(levels, table)):
        affine = np.diag([*row["spacing"], 1.0])
        affine[:3, 3] = np.array(lv["translation"]) * factor
        data = LazyArray(lv["data"], where=f"{where} level {first + k}")
        vols.append(Volume(data, affine=affine, name=name, source=source,
                           metadata={**meta, "level": first + k, "path": lv["path"]},
                           notes=notes + ([data.note] if data.note else [])))
    if len(vols) == 1:
        return vols[0]
    return Volume(vols[0].data, affine=vols[0].affine, name=name, source=vols[0].source,
                  metadata=vols[0].metadata, notes=vols[0].notes, levels=vols[1:])


def _stem(location):
    text = str(location if isinstance(location, (str, os.PathLike)) else "zarr").rstrip("/")
    base = text.split("/")[-1] or "zarr"
    return base[:-5] if base.lower().endswith(".zarr") else base


class CountingStore:
    """A zarr store wrapper that counts what is read: ``counts.reads``, ``counts.nbytes``, ``counts.keys``.

    Wrap any zarr 3 store (``CountingStore.wrap(zarr.storage.LocalStore(path))``)
    and open that: every chunk or metadata ``get`` is counted (bytes as stored,
    i.e. compressed).  For read amplification and the check that an array is
    never read whole.
    """

    def __new__(cls, store, counts=None):
        return cls.wrap(store, counts)

    @staticmethod
    def wrap(store, counts=None):
        from zarr.storage import WrapperStore  # deferred: optional extra (zarr)

        class _Counting(WrapperStore):
            def __init__(self, store, counts=None):
                super().__init__(store)
                self.counts = counts if counts is not None else ReadCounts()

            def _with_store(self, store):          # read-only copies share the counter
                return type(self)(store, self.counts)

            async def get(self, key, prototype, byte_range=None):
                buf = await self._store.get(key, prototype, byte_range)
                self.counts.add(key, buf)
                return buf

            async def get_partial_values(self, prototype, key_ranges):
                key_ranges = list(key_ranges)
                bufs = await self._store.get_partial_values(prototype, key_ranges)
                for (key, _), buf in zip(key_ranges, bufs):
                    self.counts.add(key, buf)
                return bufs

        return _Counting(store, counts)


class ReadCounts:
    """Reads seen by a :class:`CountingStore`: number, bytes, bytes and reads per key."""

    def __init__(self):
        self.reads, self.nbytes, self.keys, self.hits = 0, 0, {}, {}

    def add(self, key, buf):
        if buf is not None:
            self.reads += 1
            self.nbytes += len(buf)
            self.keys[key] = self.keys.get(key, 0) + len(buf)
            self.hits[key] = self.hits.get(key, 0) + 1

    def unique_chunk_bytes(self, prefix=""):
        """Bytes of the distinct chunks read (what a chunk cache would have fetched)."""
        return sum(n / self.hits[k] for k, n in self.keys.items() if k.startswith(prefix)
                   and k.rsplit("/", 1)[-1] not in MARKERS)

    def reset(self):
        self.__init__()

    def chunk_bytes(self, prefix=""):
        """Bytes read from keys under ``prefix`` other than metadata files."""
        return sum(n for k, n in self.keys.items() if k.startswith(prefix)
                   and k.rsplit("/", 1)[-1] not in MARKERS)
