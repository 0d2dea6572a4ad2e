"""Synthetic volumes with known content, for tests, benchmarks and demos.

All are :class:`slicer.volume.Volume` objects indexed ``data[z, y, x]``, with
nodes placed as in ``docs/conventions.md`` (box centred on the origin).
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from .volume import Volume

AXES = ("x", "y", "z")


def marschner_lobb_value(x, y, z, *, f_m=6.0, alpha=0.25):
    """The Marschner–Lobb test signal at world points (float64, values in [0, 1]).

    ``rho = (1 - sin(pi z / 2) + alpha (1 + rho_r(sqrt(x^2 + y^2)))) / (2 (1 + alpha))``
    with ``rho_r(r) = cos(2 pi f_m cos(pi r / 2))`` (Marschner & Lobb 1994).
    The slow sine runs along world z; the rings lie in x-y planes.
    """
    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2.0 * math.pi * f_m * np.cos(0.5 * math.pi * r))
    return (1.0 - np.sin(0.5 * math.pi * z) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))


def marschner_lobb(n=41, *, f_m=6.0, alpha=0.25) -> Volume:
    """The Marschner–Lobb signal sampled at ``n^3`` nodes of ``[-1, 1]^3``.

    Parameters
    ----------
    n : int
        Nodes per axis (41 is the standard resolution; >= 2).
    f_m, alpha : float
        Ring frequency and ring amplitude (standard 6 and 0.25).

    Returns
    -------
    Volume
        float32 values in [0, 1], spacing ``2/(n-1)`` on every axis, so the
        box is exactly ``[-1, 1]^3`` and world coordinates are the signal's.
    """
    n = _count(n, "n")
    nodes = np.linspace(-1.0, 1.0, n)
    z, y, x = np.meshgrid(nodes, nodes, nodes, indexing="ij")
    data = marschner_lobb_value(x, y, z, f_m=f_m, alpha=alpha).astype(np.float32)
    h = 2.0 / (n - 1)
    return Volume(data, spacing=(h, h, h), name=f"marschner_lobb_{n}", source="synthetic",
                  metadata={"f_m": f_m, "alpha": alpha})


# Head phantom: (name, uint8 value, centre (x, y, z), semi-axes (x, y, z)) in the unit cube,
# painted in order (later ellipsoids replace earlier ones where they cover).  Long axis
# along y so that the default camera (looking down -z, +y up) sees a face-on head.
_PHANTOM = (
    ("skin", 76, (0.00, 0.00, 0.00), (0.72, 0.92, 0.80)),
    ("fat", 46, (0.00, 0.00, 0.00), (0.68, 0.88, 0.76)),
    ("skull", 230, (0.00, 0.02, 0.00), (0.64, 0.84, 0.72)),
    ("brain", 115, (0.00, 0.02, 0.00), (0.56, 0.75, 0.64)),
    ("ventricle_left", 31, (-0.11, 0.10, 0.00), (0.07, 0.22, 0.12)),
    ("ventricle_right", 31, (0.11, 0.10, 0.00), (0.07, 0.22, 0.12)),
    ("lesion_a", 255, (0.28, 0.35, 0.18), (0.07, 0.07, 0.07)),
    ("lesion_b", 255, (-0.30, -0.25, -0.20), (0.05, 0.05, 0.05)),
    ("lesion_c", 255, (0.05, -0.45, 0.30), (0.08, 0.06, 0.07)),
)


def phantom(n=64, *, dtype="uint8", spacing=(1.0, 1.0, 1.0)) -> Volume:
    """A procedural head-like phantom at ``n^3`` nodes.

    Nested ellipsoids: skin, fat, a bright skull shell, brain, two dark
    ventricles and three small bright lesions (the full value range).  Edges
    are blended over about one node so that slices do not alias badly; at
    small ``n`` the thin skull and the lesions (radius 0.05..0.08 of the
    half-width) blur below their nominal values (n >= 48 resolves them).

    Parameters
    ----------
    n : int
        Nodes per axis (>= 2).
    dtype : {"uint8", "uint16"}
        Values fill 0..255 or 0..65535 (background 0, lesions the maximum).
    spacing : (3,) float
        World units per node.

    Returns
    -------
    Volume
        ``metadata["tissues"]`` maps tissue names to their values in ``dtype``.
    """
    n = _count(n, "n")
    if dtype not in ("uint8", "uint16"):
        raise InputError(f"phantom dtype {dtype!r} is not supported; use \"uint8\" or \"uint16\"")
    nodes = np.linspace(-1.0, 1.0, n)
    scale = np.iinfo(dtype).max / 255.0  # 1 or 257: uint16 values are uint8 ones times 257
    value = np.zeros((n, n, n))
    for _, level, centre, axes in _PHANTOM:
        # (1 - q) * smallest semi-axis approximates the distance to the surface, in unit-cube
        # lengths; dividing by the node spacing 2/(n-1) gives nodes.
        gain = min(axes) * (n - 1) / 2.0
        q_max = 1.0 + 0.5 / gain  # cover is 0 beyond this: paint only the bounding block
        block = [slice(int(np.searchsorted(nodes, c - a * q_max)),
                       int(np.searchsorted(nodes, c + a * q_max, side="right")))
                 for c, a in zip(centre, axes)]
        x, y, z = (nodes[b] for b in block)
        q = np.sqrt(((x[None, None, :] - centre[0]) / axes[0]) ** 2
                    + ((y[None, :, None] - centre[1]) / axes[1]) ** 2
                    + ((z[:, None, None] - centre[2]) / axes[2]) ** 2)
        cover = np.clip((1.0 - q) * gain + 0.5, 0.0, 1.0)
        sub = value[block[2], block[1], block[0]]
        sub += cover * (level - sub)
    data = np.rint(value * scale).astype(dtype)
    tissues = {name: int(level * scale) for name, level, _, _ in _PHANTOM}
    return Volume(data, spacing=spacing, name=f"phantom_{n}", source="synthetic",
                  metadata={"tissues": tissues})


def ramp_volume(shape_xyz, *, axis="z", lo=0.0, hi=1.0, spacing=(1.0, 1.0, 1.0)) -> Volume:
    """A float32 volume whose scalar runs linearly along one world axis.

    Node ``m`` along ``axis`` (of ``n``) holds ``lo + (hi - lo) m / (n - 1)``:
    ``lo`` on the box's lower face, ``hi`` on its upper face, and trilinear
    reconstruction is exact, so the scalar at world point ``p`` is
    ``lo + (hi - lo) (p[axis] - box_min[axis]) / extent[axis]``.

    Parameters
    ----------
    shape_xyz : (nx, ny, nz) ints
    axis : {"x", "y", "z"}
    lo, hi : float
    spacing : (3,) float
    """
    nx, ny, nz = _shape(shape_xyz)
    if axis not in AXES:
        raise InputError(f"ramp axis {axis!r} is unknown; use \"x\", \"y\" or \"z\"")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"ramp ends lo={lo!r}, hi={hi!r} must be finite numbers")
    a = AXES.index(axis)
    count = (nx, ny, nz)[a]
    line = lo + (hi - lo) * np.arange(count, dtype=np.float64) / (count - 1)
    shape = [1, 1, 1]
    shape[2 - a] = count  # data is [z, y, x]
    data = np.broadcast_to(line.reshape(shape), (nz, ny, nx)).astype(np.float32)
    return Volume(data, spacing=spacing, name=f"ramp_{axis}", source="synthetic",
                  metadata={"axis": axis, "lo": lo, "hi": hi})


def constant_volume(shape_xyz, value, *, spacing=(1.0, 1.0, 1.0), dtype="float32") -> Volume:
    """A volume holding one value everywhere (``dtype`` one of the Volume dtypes)."""
    nx, ny, nz = _shape(shape_xyz)
    if dtype not in ("uint8", "uint16", "int16", "float32"):
        raise InputError(f"constant_volume dtype {dtype!r} is unknown; use uint8, uint16, int16 "
                         "or float32")
    try:
        ok = math.isfinite(value)
    except TypeError:
        ok = False
    with np.errstate(invalid="ignore", over="ignore"):
        cast = np.asarray(value).astype(dtype) if ok else None
    if not ok or float(cast) != float(value):
        raise InputError(f"constant value {value!r} cannot be stored exactly as {dtype}; "
                         "choose a value in that type's range")
    data = np.full((nz, ny, nx), cast, dtype=dtype)
    return Volume(data, spacing=spacing, name="constant", source="synthetic",
                  metadata={"value": value})


def _count(n, what):
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise InputError(f"{what} = {n!r} must be a whole number of nodes >= 2")
    return int(n)


def _shape(shape_xyz):
    try:
        dims = tuple(shape_xyz)
    except TypeError:
        dims = ()
    if len(dims) != 3:
        raise InputError(f"shape_xyz {shape_xyz!r} must be three node counts (nx, ny, nz)")
    return tuple(_count(v, "shape_xyz entry") for v in dims)
