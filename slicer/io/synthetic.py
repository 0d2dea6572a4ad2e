"""Synthetic volumes with known content, for tests, benchmarks and demos.

All are :class:`slicer.model.volume.Volume` objects indexed ``data[z, y, x]``, with
nodes placed as in ``docs/conventions.md`` (box centred on the origin), except
:func:`ct_head`, which is oriented: its ``affine`` places it in RAS+ patient mm.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError

from slicer.model.volume import Volume, check_spacing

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


# -- CT head phantom ------------------------------------------------------------------------------
#: Hounsfield units of the classes of :func:`ct_head` (before blur and noise).
CT_HEAD_HU = {
    "air": -1000, "skin_fat": -80, "soft_tissue": 40, "outer_table": 1400, "diploe": 800,
    "inner_table": 1300, "csf": 8, "grey_matter": 40, "white_matter": 30, "marker": 1900,
    "headrest": 900,
}
#: Field of view (mm, along R-L, P-A, I-S) of the default 256 x 256 x 110 grid at 0.9 x 0.9 x 1.5 mm.
CT_HEAD_FOV = (229.5, 229.5, 163.5)
#: Skull layers: depth below the skull's outer surface (mm) where each layer ends.
_SKULL_LAYERS = (("outer_table", 2.0), ("diploe", 4.5), ("inner_table", 6.5), ("csf", 8.0),
                 ("grey_matter", 12.0), ("white_matter", math.inf))
_SKIN_FAT_MM = 4.0          # skin/fat shell thickness below the skin surface
#: The head's semi-axes (mm): lateral, A-P, up, skull down (tests place points by them).
CT_HEAD_SEMI_AXES = dict(a=88.0, b=100.0, top=74.0, base=62.0)
_RAS_LETTERS = (("R", "L"), ("A", "P"), ("S", "I"))


def _ct_grid(shape, spacing):
    """Node counts and spacing (mm) along R, A, S; default spacing: the FOV over the grid."""
    counts = _shape(shape)
    if spacing is None:
        return counts, tuple(f / (n - 1) for f, n in zip(CT_HEAD_FOV, counts))
    return counts, check_spacing(spacing, "ct_head")


def ct_head(*, shape=(256, 256, 110), spacing=None, orientation="LPS", center=(0.0, -10.0, 45.0),
            noise=4.0, seed=0) -> Volume:
    """A head-like CT phantom in Hounsfield units, oriented in RAS+ patient millimetres.

    A supine head (anatomy in millimetres, independent of the grid): a
    skin/fat shell (-80 HU, 4 mm) over soft tissue (40 HU); a 6.5 mm skull
    (outer table 1400, diploe 800, inner table 1300 HU); a thin CSF layer
    (8 HU), grey (40) and white matter (30) and two ventricles (8); a nose
    anteriorly, two ears; a dense marker sphere (1900 HU, radius 7 mm) on the
    skin of the patient's **left**; and, posterior to the head (below it, the
    patient lying on their back), a curved headrest shell 1.35 mm thick
    (900 HU, one to two voxels at 0.9 mm: the hardest case for sampling).
    About 55 % of the nodes are air (-1000).  Edges are blurred over one
    smallest spacing (partial volume); seeded Gaussian noise is added.
    ``metadata["tissues"]`` holds :data:`CT_HEAD_HU`, ``metadata["landmarks"]``
    world positions (mm) of ``head_center``, ``marker``, ``nose_tip``,
    ``headrest`` (its shell's midline behind the head) and ``vertex``.

    Parameters
    ----------
    shape : (3,) ints
        Node counts along the patient's R-L, P-A and I-S axes (the storage
        axes are these, permuted and flipped to ``orientation``).
    spacing : (3,) float, optional
        Millimetres between nodes along the same axes.  Default: the
        :data:`CT_HEAD_FOV` divided by ``shape - 1`` (0.9, 0.9, 1.5 mm at the
        default shape), so smaller grids show the same head more coarsely.
    orientation : str
        Axis codes of the stored voxel axes i, j, k (i fastest) in RAS+ world,
        one letter of each pair R/L, A/P, S/I: where each axis points.  The
        default ``"LPS"`` is an axial CT as DICOM stores it (columns towards
        the patient's left, rows towards posterior, slices upwards), which in
        RAS+ is ``diag(-sx, -sy, sz)``.  ``"RAS"`` is nibabel's canonical order.
    center : (3,) float
        World (RAS+ mm) position of the box centre.
    noise : float
        Standard deviation of the Gaussian noise in HU (0: none).
    seed : int
        Seed of the noise.

    Returns
    -------
    Volume
        int16 data, ``affine`` voxel -> RAS+ mm, ``oriented`` True.
    """
    counts, spacing = _ct_grid(shape, spacing)
    perm, signs = _orientation_axes(orientation)
    centre = _check_center_noise(center, noise)
    # Node coordinates along R, A, S relative to the box centre (mm).
    axes = [(np.arange(n) - 0.5 * (n - 1)) * s for n, s in zip(counts, spacing)]
    width = min(spacing)
    hu, marks = _ct_head_ras(*axes, width)
    if noise > 0:
        rng = np.random.default_rng(seed)
        hu += rng.standard_normal(hu.shape, dtype=np.float32) * np.float32(noise)
    data_ras = np.clip(np.rint(hu), -32768, 32767).astype(np.int16)   # [S, A, R]
    return _oriented_volume(data_ras, counts, spacing, perm, signs, centre, marks, orientation)


def _check_center_noise(center, noise):
    try:
        centre = np.array(center, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InputError(f"ct_head center {center!r} must be three numbers (RAS+ mm)") from None
    if not np.all(np.isfinite(centre)):
        raise InputError(f"ct_head center {center!r} must be finite")
    try:
        ok = math.isfinite(noise) and noise >= 0
    except TypeError:
        ok = False
    if not ok:
        raise InputError(f"ct_head noise {noise!r} must be a finite standard deviation >= 0 HU")
    return centre


def _orientation_axes(orientation):
    """For axis codes like "LPS": the RAS axis and the sign of each stored axis i, j, k."""
    code = str(orientation).upper()
    perm, signs = [], []
    for letter in code:
        for axis, pair in enumerate(_RAS_LETTERS):
            if letter in pair:
                perm.append(axis)
                signs.append(1.0 if letter == pair[0] else -1.0)
    if len(code) != 3 or len(perm) != 3 or sorted(perm) != [0, 1, 2]:
        raise InputError(f"ct_head orientation {orientation!r} must be three axis codes, one of "
                         f"each pair R/L, A/P, S/I (e.g. \"LPS\", \"RAS\", \"LSA\")")
    return perm, signs


def _oriented_volume(data_ras, counts, spacing, perm, signs, centre, marks, orientation):
    """Store ``data_ras`` ([S, A, R] nodes) in the voxel order of ``orientation`` with its affine."""
    # Voxel axis i of the stored array is RAS axis perm[0] (data axis 2 - perm[0] of data_ras).
    arr = np.transpose(data_ras, [2 - perm[2], 2 - perm[1], 2 - perm[0]])
    flips = tuple(2 - a for a, s in enumerate(signs) if s < 0)
    if flips:
        arr = np.flip(arr, axis=flips)
    affine = np.zeros((4, 4))
    affine[3, 3] = 1.0
    for a, (ras, sign) in enumerate(zip(perm, signs)):
        affine[ras, a] = sign * spacing[ras]
    half = 0.5 * (np.array([counts[r] for r in perm], dtype=np.float64) - 1.0)
    affine[:3, 3] = centre - affine[:3, :3] @ half
    landmarks = {k: tuple(float(v) for v in np.asarray(p) + centre) for k, p in marks.items()}
    return Volume(np.ascontiguousarray(arr), affine=affine, name="ct_head", source="synthetic",
                  metadata={"tissues": dict(CT_HEAD_HU), "landmarks": landmarks,
                            "orientation": str(orientation).upper()})


def _ellipsoid_distance(x, y, z, centre, axes):
    """Approximate signed distance (mm, negative inside) to an ellipsoid, on the broadcast grid.

    ``x, y, z`` are 1D coordinates shaped for broadcasting; ``axes[2]`` may be a pair
    (semi-axis above, below the centre) for an egg shape.  First-order distance
    ``(q - 1) q / |grad q^2 / 2|``: exact on the axes, within a few per cent near the surface.
    """
    a, b, c = axes
    c_up, c_down = (c, c) if np.isscalar(c) else c
    dz = z - centre[2]
    cz = np.where(dz > 0, c_up, c_down).astype(np.float32)
    u = [((x - centre[0]) / a) ** 2, ((y - centre[1]) / b) ** 2, (dz / cz) ** 2]
    g = [u[0] / a ** 2, u[1] / b ** 2, u[2] / cz ** 2]
    q = np.sqrt(u[0] + u[1] + u[2])
    grad = np.sqrt(g[0] + g[1] + g[2])
    return (q - 1.0) * q / np.maximum(grad, np.float32(1e-6))


def _block(coords, lo, hi):
    """Index slice of the sorted 1D ``coords`` within [lo, hi]."""
    return slice(int(np.searchsorted(coords, lo)), int(np.searchsorted(coords, hi, side="right")))


def _ct_head_ras(x, y, z, width):
    """HU (float32, [z, y, x] = [S, A, R]) and landmarks (mm from the box centre) of :func:`ct_head`."""
    hu = CT_HEAD_HU
    x, y, z = (np.asarray(v, dtype=np.float32) for v in (x, y, z))
    X, Y, Z = x[None, None, :], y[None, :, None], z[:, None, None]
    w, h = np.float32(width), CT_HEAD_SEMI_AXES
    yc, z0 = -4.8, 4.0                                   # head centre (at the widest level)
    # Skin surface: an ellipsoid above z0, an elliptic cylinder below (face and neck).
    d_head = _ellipsoid_distance(X, Y, np.maximum(Z, np.float32(z0)), (0.0, yc, z0),
                                 (h["a"], h["b"], h["top"]))
    parts = [((0.0, yc + h["b"] - 6.0, z0 - 38.0), (11.0, 20.0, 24.0))]                 # nose
    parts += [((s * (h["a"] - 3.0), yc - 8.0, z0 - 22.0), (8.0, 14.0, 26.0)) for s in (-1, 1)]
    for centre, axes in parts:
        blk = [_block(v, c - r - 2 * width, c + r + 2 * width) for v, c, r in zip((x, y, z), centre, axes)]
        sub = d_head[blk[2], blk[1], blk[0]]
        np.minimum(sub, _ellipsoid_distance(X[..., blk[0]], Y[:, blk[1]], Z[blk[2]], centre, axes), out=sub)
    # Head profile by depth below the skin: air, skin/fat shell, soft tissue; ramps one width wide.
    half = 0.5 * width
    value = np.interp(-d_head, [-half, half, _SKIN_FAT_MM - half, _SKIN_FAT_MM + half],
                      [hu["air"], hu["skin_fat"], hu["skin_fat"], hu["soft_tissue"]]).astype(np.float32)
    # Skull 5 mm below the skin (1 mm of soft tissue under the fat), egg-shaped below z0.
    skull = (h["a"] - 5.0, h["b"] - 5.0, (h["top"] - 5.0, h["base"]))
    s = -_ellipsoid_distance(X, Y, Z, (0.0, yc, z0), skull)
    xp, fp, before = [], [], hu["soft_tissue"]
    start = 0.0
    for name, end in _SKULL_LAYERS:
        xp += [start - half, start + half]
        fp += [before, hu[name]]
        before, start = hu[name], end
    inside = s > -half
    value[inside] = np.interp(s[inside], xp, fp)
    for sign in (-1, 1):                                 # lateral ventricles (CSF)
        _paint(value, x, y, z, (sign * 12.0, yc + 5.0, z0 + 12.0), (7.0, 26.0, 12.0), hu["csf"], width)
    # Marker sphere on the patient's left (-x in RAS), slightly embedded in the skin.
    my, mz, radius = yc + 15.0, z0 + 30.0, 7.0
    skin_x = h["a"] * math.sqrt(1.0 - ((my - yc) / h["b"]) ** 2 - ((mz - z0) / h["top"]) ** 2)
    marker = (-(skin_x + radius - 1.5), my, mz)
    _paint(value, x, y, z, marker, (radius,) * 3, hu["marker"], width)
    rest = _headrest(value, x, y, yc - h["b"] - 3.0, width)
    marks = {"head_center": (0.0, yc, z0), "marker": marker, "nose_tip": (0.0, yc + h["b"] + 14.0, z0 - 38.0),
             "headrest": (0.0, rest, z0), "vertex": (0.0, yc, z0 + h["top"])}
    return value, marks


def _paint(value, x, y, z, centre, axes, level, width):
    """Blend ``level`` into ``value`` inside an ellipsoid, ramped over ``width`` at its surface."""
    blk = [_block(v, c - r - width, c + r + width) for v, c, r in zip((x, y, z), centre, axes)]
    d = _ellipsoid_distance(x[None, None, blk[0]], y[None, blk[1], None], z[blk[2], None, None], centre, axes)
    cover = np.clip(0.5 - d / np.float32(width), 0.0, 1.0)
    sub = value[blk[2], blk[1], blk[0]]
    sub += cover * (np.float32(level) - sub)


def _headrest(value, x, y, inner_y, width):
    """Paint the headrest: a cylindrical trough along S-I whose inner surface touches ``inner_y``.

    Thickness 1.5 smallest spacings, so one to two voxels; returns its midline's y.
    """
    radius, thick = 125.0, 1.5 * width
    mid = radius + 0.5 * thick
    axis_y = inner_y + radius
    r = np.hypot(x[None, :], y[:, None] - np.float32(axis_y))
    d = np.abs(r - np.float32(mid)) - np.float32(0.5 * thick)
    # Only the posterior trough: points more than 55 degrees from straight back are cut off.
    d = np.maximum(d, (y[:, None] - np.float32(axis_y)) + np.float32(radius * math.cos(math.radians(55.0))))
    cover = np.clip(0.5 - d / np.float32(width), 0.0, 1.0)
    mask = cover > 0
    sub = value[:, mask]
    sub += cover[mask] * (np.float32(CT_HEAD_HU["headrest"]) - sub)
    value[:, mask] = sub
    return axis_y - mid
