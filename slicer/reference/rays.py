"""The CPU ground-truth renderer: the emission–absorption integral, converged in float64.

The GL renderer is measured against this.  It is independent of :mod:`preint`'s
kernels, of the planner (:mod:`slicer.planning`) and of the GL code: it takes only the model
(:mod:`slicer.model`, with :mod:`slicer.numeric`'s gradients and B-spline prefilter) and works
out its own rays and visible region, so that it cannot share the planner's bugs.  It shares only the conventions of ``docs/conventions.md``:

* the camera's rays (:meth:`slicer.model.camera.Camera.rays`), taken into the
  volume's box frame by the inverse of ``Volume.box_to_world`` (oriented volumes),
  with the light;
* the visible region: the box cut by the crop box, the clip planes and the near
  plane (docs/conventions.md, "Clipping"), as box-frame half-spaces;
* the volume's box ``[−e/2, e/2]`` (box frame) with samples on the nodes and
  trilinear reconstruction;
* the scalar normalisation ``t = clamp((s − lo)/(hi − lo), 0, 1)`` with the
  resolved scalar range;
* the TF *as sampled* at ``table_size`` samples, colour and extinction linear
  between samples.

For each pixel the ray's part inside the box is cut where it crosses node planes
(each piece lies in one cell, where the trilinear scalar is a smooth cubic along
the ray) and each piece into equal sub-steps of length at most ``h``; the scalar
is linear within a sub-step between exact trilinear samples at its ends, each
sub-step is split at every TF sample it crosses and every piece is integrated
exactly (Gauss–Legendre on pieces of optical depth ≤ 0.25), and the pieces are
composited front to back in float64.  The only approximation left is the
linearisation of the cubic within a sub-step (error O(h²): each halving divides
the change by about 4), so ``h`` is halved until no pixel changes by more than
``tol``; the error left is then about ``tol / 3``.

Filters: ``filter="cubic"``/``"bspline"`` replace the trilinear scalar by the cubic B-spline
(a plain 4 x 4 x 4 weighted sum in float64) of the float32 coefficients the GL renderer's
texture holds (:mod:`slicer.numeric.prefilter`); lighting takes the spline's central differences one
node apart (the shader's ``cubic_gradient``).  The ray is still cut at node planes, where
the spline's cubic pieces join (C2).
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from preint.errors import InputError
from preint.quadrature import gauss_legendre01
from preint.table_size import MIN_AUTO_SIZE, auto_table_size

from slicer.numeric.gradients import node_gradients
from slicer.numeric.prefilter import pad_mirror, prefilter_block
from slicer.model.camera import Camera
from slicer.model.lighting import Lighting, density_tf
from slicer.model.options import AUTO_TABLE_SIZE, FILTERS, Clipping, choice, isosurfaces
from slicer.model.volume import Volume
from slicer.reference import kernels as _k

#: Gauss–Legendre order for one piece.  With optical depth ≤ PHI_MAX per piece the
#: rule is accurate to ~1e-16 (tests/test_reference.py checks 1e-12).
GAUSS_NODES = 8
#: Largest optical depth integrated by one quadrature (larger pieces are cut).
PHI_MAX = 0.25
#: Rays stop once their transmittance is below this (changes a pixel by < 1e-12).
T_MIN = 1e-12
#: The near plane's depth in front of the eye over the smallest voxel spacing (docs/conventions.md,
#: "Clipping"): the GL renderer starts drawing there, so the eye may be inside the volume.
NEAR_FRACTION = 1e-3


class NotConvergedWarning(RuntimeWarning):
    """The reference did not reach its tolerance within ``max_halvings`` halvings."""


def _resolve_range(volume, scalar_range, tf_domain, domain_units="data"):
    """``((lo, hi), source)`` by the volume's own rule, the one the GL renderer uses."""
    (lo, hi), source = volume.resolve_range(
        scalar_range, None if tf_domain is None else tuple(tf_domain), domain_units=domain_units)
    return (float(lo), float(hi)), source


def _sampled_tf(tf, table_size):
    colors, extinction = tf.sample(table_size)
    colors = np.ascontiguousarray(colors, dtype=np.float64)
    extinction = np.ascontiguousarray(extinction, dtype=np.float64)
    if colors.shape != (table_size, 3) or extinction.shape != (table_size,):
        raise InputError(f"tf.sample({table_size}) must return colours ({table_size}, 3) and "
                         f"extinction ({table_size},), got {colors.shape} and {extinction.shape}; "
                         "pass a preint.transfer.TransferFunction")
    if not (np.all(np.isfinite(colors)) and np.all(np.isfinite(extinction))
            and np.all(extinction >= 0)):
        raise InputError("the transfer function's sampled colours and extinction must be finite "
                         "and the extinction >= 0; fix the TF's control points")
    return colors, extinction


def _volume_arrays(volume):
    if not isinstance(volume, Volume):
        raise InputError(f"volume must be a slicer.model.volume.Volume, got {type(volume).__name__}; "
                         "wrap the array with Volume(data, spacing=...) or use load_volume")
    data = np.asarray(volume.data)
    if data.ndim != 3 or min(data.shape) < 2:
        raise InputError(f"volume data must be a (nz, ny, nx) array with at least 2 nodes per axis, "
                         f"got shape {data.shape}; load a 3D volume")
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    if spacing.shape != (3,) or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
        raise InputError(f"volume spacing must be 3 positive finite lengths (sx, sy, sz), "
                         f"got {volume.spacing!r}; pass spacing=(1, 1, 1) or the scan's voxel size")
    # float32 holds uint8/uint16/int16 exactly; float64 for the whole volume would double memory.
    data = np.ascontiguousarray(data, dtype=np.float32)
    if not np.all(np.isfinite(data)):
        raise InputError("volume data contains NaN or infinite values; replace them before rendering")
    nz, ny, nx = data.shape
    extent = np.array([(nx - 1) * spacing[0], (ny - 1) * spacing[1], (nz - 1) * spacing[2]])
    return data, spacing, -0.5 * extent, 0.5 * extent


class _BoxFrame:
    """The volume's box frame seen from the world: ``world = R p + c`` (``Volume.box_to_world``).

    ``R`` is a rotation (maybe with a reflection), so ``p = Rᵀ (world − c)``; for rows of
    ``(..., 3)`` arrays ``Rᵀ x`` is ``x @ R``.  Unoriented volumes: the identity, and world
    values pass through untouched.
    """

    def __init__(self, volume):
        m = volume.box_to_world
        self.rotation, self.centre, self.oriented = m[:3, :3], m[:3, 3], volume.oriented

    def vectors(self, world):
        """World directions ``(..., 3)`` in the box frame."""
        return np.asarray(world, np.float64) @ self.rotation if self.oriented else world

    def points(self, world):
        """World points ``(..., 3)`` in the box frame."""
        return (np.asarray(world, np.float64) - self.centre) @ self.rotation if self.oriented else world

    def points_to_world(self, box):
        """Box-frame points ``(..., 3)`` in world coordinates."""
        return box @ self.rotation.T + self.centre if self.oriented else box

    def halfspace(self, normal, offset):
        """The world half-space ``normal · x <= offset`` as box-frame ``(n', w')``, ``n' · p <= w'``.

        With ``x = R p + c``: ``n · x = (Rᵀ n) · p + n · c``.
        """
        normal = np.asarray(normal, np.float64)
        return np.append(self.rotation.T @ normal, offset - normal @ self.centre)


def _box_rays(frame, camera):
    """The camera's pixel rays in the box frame, C-contiguous ``(H, W, 3)`` origins and directions."""
    origins, directions = camera.rays()
    return np.ascontiguousarray(frame.points(origins)), np.ascontiguousarray(frame.vectors(directions))


def _check_options(camera, table_size, step, tol, max_halvings):
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a slicer.model.camera.Camera, got {type(camera).__name__}; "
                         "build one with Camera.fit(volume.extent)")
    if int(table_size) != table_size or table_size < 2:
        raise InputError(f"table_size must be a whole number >= 2, got {table_size!r}; use e.g. 256")
    if step is not None and not (np.isfinite(step) and step > 0):
        raise InputError(f"step must be a positive finite length in world units or None, got {step!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be a positive finite number, got {tol!r}; use e.g. 1e-4")
    if int(max_halvings) != max_halvings or max_halvings < 0:
        raise InputError(f"max_halvings must be a whole number >= 0, got {max_halvings!r}")


def render_reference(volume, camera, tf, *, step=None, tol=1e-4, max_halvings=6, parallel=True,
                     **classification):
    """Render the converged emission–absorption image on the CPU.

    Parameters
    ----------
    volume : slicer.model.volume.Volume
        Samples on the nodes of its box frame ``[−e/2, e/2]`` (``box_to_world`` places it).
    camera : slicer.model.camera.Camera
        Its :meth:`~slicer.model.camera.Camera.rays` are the pixel rays.
    tf : preint.transfer.TransferFunction
        Used as sampled by ``tf.sample(table_size)``: colours (linear RGB) and
        extinction (per world unit), linear between samples.
    table_size : int or "auto"
        TF samples ``n`` (the GL table size to compare with); "auto": the GL renderer's choice.
    scalar_range : None, "data" or (lo, hi)
        The scalar range mapped to the TF, resolved by ``volume.resolve_range``
        exactly as the GL renderer does (None: the TF's domain).
    step : float, optional
        First sub-step length ``h`` in world units, at most (and by default) ``min(spacing) / 2``;
        sub-steps are also cut where the ray crosses a node plane, so each lies in one cell.
    tol : float
        ``h`` is halved until halving changes no pixel (any channel) by more than ``tol``.
    max_halvings : int
        At most this many halvings; if the tolerance is still not met the finest
        image is returned with a :class:`NotConvergedWarning`.  0 renders one
        pass at ``step`` without a check (``converged`` False, no warning).
    parallel : bool
        Rows in parallel (Numba ``prange``; False: the same kernel serially).
    lighting : slicer.model.lighting.Lighting, optional
        Blinn-Phong shading from the node gradients of :func:`slicer.numeric.gradients.node_gradients`
        (trilinear, float32 values as the GL texture holds them); the factors ``f`` and ``s``
        are exact at sub-step ends and linear in between, so they converge with the scalar.
    density : bool
        The density model: extinction times the normalised scalar at the TF samples.
    clipping : slicer.model.options.Clipping, optional
        Crop box and clip planes: rays integrate their chord through the visible region
        (docs/conventions.md, "Clipping"; the near plane too, so the eye may be inside the volume).
    filter : {"linear", "cubic", "bspline"}
        As ``Sampling.filter``; see the module docstring, "Filters".

    Returns
    -------
    image : (H, W, 4) float64 ndarray
        Premultiplied RGBA over transparent black, row 0 at the top; the render
        with the finest step ``info["step"]``.
    info : dict
        ``step`` (final h, world units), ``max_change`` (largest channel change
        of the last halving; ``inf`` if ``max_halvings == 0``), ``halvings``,
        ``converged``, ``range`` ((lo, hi)), ``range_source``, ``table_size``,
        ``tol`` and ``time`` (seconds, wall clock, all passes).
    """
    _check_options(camera, _table_size(classification.get("table_size", "auto"), tf), step, tol, max_halvings)
    one_pass, h, meta = _prepare(volume, camera, tf, step, parallel, **classification)
    image, h, change, halvings, seconds = _converge(one_pass, h, tol, max_halvings)
    converged = change <= tol
    if not converged and max_halvings > 0:
        _warn_unconverged(h, change, tol)
    return image, dict(step=h, max_change=change, halvings=halvings, converged=bool(converged),
                       **meta, tol=tol, time=seconds)


def _warn_unconverged(h, change, tol):
    warnings.warn(f"reference render did not converge: the last halving (to step {h:.4g}) "
                  f"changed a pixel by {change:.3g} > tol {tol:g}; raise max_halvings or tol",
                  NotConvergedWarning, stacklevel=3)


def _converge(one_pass, h, tol, max_halvings):
    """Halve ``h`` until no pixel changes by more than ``tol`` (at most ``max_halvings`` times)."""
    start = time.perf_counter()
    image = one_pass(h)
    change = np.inf
    halvings = 0
    while halvings < max_halvings:
        h *= 0.5
        finer = one_pass(h)
        halvings += 1
        change = float(np.max(np.abs(finer - image))) if image.size else 0.0
        image = finer
        if change <= tol:
            break
    return image, h, change, halvings, time.perf_counter() - start


_CLASSIFICATION_KEYWORDS = {"table_size": "auto", "scalar_range": None, "lighting": None, "density": False,
                            "clipping": None, "filter": "linear"}


def _table_size(table_size, tf):
    """``table_size``, or for "auto" the GL renderer's choice for ``tf`` (the TF as the table samples it)."""
    if table_size != AUTO_TABLE_SIZE:
        return table_size
    return auto_table_size(tf)[0] if hasattr(tf, "scalars") else MIN_AUTO_SIZE


def _reconstruction(volume, data, filter):
    """``(array, cubic)`` the kernels sample: the node values ``data`` (trilinear), or for "cubic"
    and "bspline" the float32 B-spline coefficients of nodes -1 .. n (one mirrored node each side,
    as the GL renderer's texture holds them), in float64."""
    if choice(filter, FILTERS, "filter") == "linear":
        return data, False
    if filter == "cubic":       # interpolating: the prefilter's coefficients, read from the volume
        coefficients = prefilter_block(volume.data, (-1, -1, -1), volume.shape_xyz)
    else:                       # "bspline" smooths: the node values are the coefficients
        coefficients = pad_mirror(data)
    return np.ascontiguousarray(coefficients, dtype=np.float64), True


def _prepare(volume, camera, tf, step, parallel, **classification):
    """``(one_pass(h) -> image, first h, info fields)`` after validating every input."""
    unknown = set(classification) - set(_CLASSIFICATION_KEYWORDS)
    if unknown:
        raise InputError(f"render_reference got unknown option(s) {', '.join(sorted(unknown))}; "
                         f"known: step, tol, max_halvings, parallel, {', '.join(_CLASSIFICATION_KEYWORDS)}")
    opts = {**_CLASSIFICATION_KEYWORDS, **classification}
    if not (hasattr(tf, "sample") and hasattr(tf, "domain")):
        raise InputError(f"tf must be a transfer function (preint.TransferFunction), got "
                         f"{type(tf).__name__}; load one with preint.load_tf")
    table_size, lighting = _table_size(opts["table_size"], tf), opts["lighting"]
    _check_options(camera, table_size, step, 1.0, 0)
    table_size = int(table_size)
    data, spacing, bmin, bmax = _volume_arrays(volume)
    (lo, hi), source = _resolve_range(volume, opts["scalar_range"], tf.domain,
                                      getattr(tf, "domain_units", "data"))
    if opts["density"]:
        tf = density_tf(tf, table_size)
    colors, extinction = _sampled_tf(tf, table_size)
    frame = _BoxFrame(volume)
    origins, directions = _box_rays(frame, camera)
    clip = _visible_halfspaces(frame, camera, opts["clipping"], spacing, bmin, bmax)
    nodes, weights = gauss_legendre01(GAUSS_NODES)
    scale = (table_size - 1) / (hi - lo)
    h_max = float(spacing.min()) / 2.0
    if step is not None and step > h_max:
        # Longer sub-steps are all cut at cell planes anyway, so halving them would change
        # nothing and fake convergence.
        raise InputError(f"step {step!r} is longer than half the smallest voxel spacing ({h_max:g}); "
                         "pass a smaller step or None")
    values = data
    data, cubic = _reconstruction(volume, data, opts["filter"])
    common = (origins, directions, data, cubic)
    tail = (spacing, bmin, bmax, clip, scale, -lo * scale)
    quad = (colors, extinction)
    rule = (nodes, weights, PHI_MAX, T_MIN)
    shape = (camera.height, camera.width, 4)
    if lighting is None:
        driver = _k.render_parallel if parallel else _k.render_serial

        def one_pass(h):
            image = np.zeros(shape)
            driver(*common, *tail, h, *quad, *rule, image)
            return image
    else:
        # A cubic frame differentiates the spline: the node gradients are a placeholder.
        grad, light, shade = _shading(lighting, values if not cubic else np.zeros((2, 2, 2), np.float32),
                                      spacing, (lo, hi), frame, camera)
        lit_driver = _k.render_lit_parallel if parallel else _k.render_lit_serial

        def one_pass(h):
            image = np.zeros(shape)
            lit_driver(*common, grad, *tail, h, *quad, light, shade, *rule, image)
            return image
    h = float(step) if step is not None else h_max
    return one_pass, h, {"range": (lo, hi), "range_source": source, "table_size": table_size}


def _visible_halfspaces(frame, camera, clipping, spacing, bmin, bmax):
    """The visible region as box-frame half-spaces ``(K, 4)``: ``(n, w)``, kept where ``n · p <= w``.

    The crop box and clip planes of ``clipping`` (may be None) and the near plane
    (docs/conventions.md, "Clipping"), each only where it cuts the box ``bmin .. bmax``:
    one that cuts nothing would not shorten any chord.
    """
    if clipping is not None and not isinstance(clipping, Clipping):
        raise InputError(f"clipping must be a slicer.Clipping or None, got {type(clipping).__name__}; "
                         "build one with Clipping(crop=..., planes=...)")
    corners = np.array([[x, y, z] for z in (bmin[2], bmax[2]) for y in (bmin[1], bmax[1])
                        for x in (bmin[0], bmax[0])])
    cuts = _clipping_cuts(frame, clipping, spacing, bmin) + _near_cut(frame, camera, spacing, corners)
    cuts = [q for q in cuts if np.any(corners @ q[:3] - q[3] > 0)]
    return np.ascontiguousarray(np.array(cuts, dtype=np.float64).reshape(-1, 4))


def _clipping_cuts(frame, clipping, spacing, bmin):
    """The crop box's six sides and the clip planes as box-frame half-spaces (a list of ``(4,)``)."""
    if clipping is None:
        return []
    cuts = []
    if clipping.crop is not None:
        lo, hi = np.array(clipping.crop[0::2]), np.array(clipping.crop[1::2])
        for a, axis in enumerate(np.eye(3)):      # lo[a] <= x_a <= hi[a]
            if clipping.crop_units == "voxel":    # node index i sits at bmin + i * spacing
                cuts += [np.append(-axis, -(bmin[a] + lo[a] * spacing[a])),
                         np.append(axis, bmin[a] + hi[a] * spacing[a])]
            else:
                cuts += [frame.halfspace(-axis, -lo[a]), frame.halfspace(axis, hi[a])]
    for nx, ny, nz, d in clipping.planes:          # n · x >= d kept: (-n) · x <= -d
        cuts.append(frame.halfspace((-nx, -ny, -nz), -d))
    return cuts


def _near_cut(frame, camera, spacing, corners):
    """``[half-space]`` of the points at least the near depth in front of the eye, or ``[]`` where
    no corner of the box is nearer (then it cuts nothing)."""
    eye = frame.points(camera.eye)
    forward = np.asarray(frame.vectors(camera.view_direction), np.float64)
    near = NEAR_FRACTION * float(spacing.min())
    if np.min((corners - eye) @ forward) >= near:
        return []
    return [np.append(-forward, -(forward @ eye + near))]     # forward · p >= forward · eye + near


def _shading(lighting, data, spacing, scalar_range, frame, camera):
    """``(node gradients, light in the box frame, shade parameters)`` for the lit kernels."""
    if not isinstance(lighting, Lighting):
        raise InputError(f"lighting must be a slicer.model.lighting.Lighting or None, got "
                         f"{type(lighting).__name__}; build one with Lighting(...)")
    lo, hi = scalar_range
    light = frame.vectors(lighting.direction(camera))
    shade = np.array([lighting.ambient, lighting.diffuse, lighting.specular, lighting.shininess,
                      lighting.gradient_floor(spacing, lo, hi)])
    return node_gradients(data, spacing), light, shade


def reference_mip(volume, camera, *, scalar_range=None, tf_domain=None, step=None, clipping=None):
    """Maximum intensity projection of the normalised scalar, sampled finely.

    Parameters
    ----------
    volume, camera :
        As for :func:`render_reference`.
    scalar_range : None, "data" or (lo, hi)
        Resolved like :func:`render_reference`; None needs ``tf_domain``.
    tf_domain : (lo, hi), optional
        The TF's domain (the range used when ``scalar_range`` is None).
    step : float, optional
        Sample spacing along the ray; default ``min(spacing) / 16``.
    clipping : slicer.model.options.Clipping, optional
        Only the ray's chord through the visible region is sampled (as :func:`render_reference`).

    Returns
    -------
    mip : (H, W) float64 ndarray
        ``max clamp((s − lo)/(hi − lo), 0, 1)`` over the ray's samples inside the
        box; 0 where the ray misses.  Trilinear maxima inside a cell are resolved
        to O(step²).
    """
    _check_options(camera, 2, step, 1.0, 0)
    data, spacing, bmin, bmax = _volume_arrays(volume)

    if scalar_range is None and tf_domain is None:
        raise InputError("reference_mip needs tf_domain=(lo, hi) when scalar_range is None; "
                         "pass the TF's domain or scalar_range='data'")
    (lo, hi), _ = _resolve_range(volume, scalar_range, tf_domain)
    frame = _BoxFrame(volume)
    origins, directions = _box_rays(frame, camera)
    clip = _visible_halfspaces(frame, camera, clipping, spacing, bmin, bmax)
    h = float(step) if step is not None else float(spacing.min()) / 16.0
    out = np.zeros((camera.height, camera.width))
    _k.max_scalar_parallel(origins, directions, data, spacing, bmin, bmax, clip, 1.0 / (hi - lo),
                           -lo / (hi - lo), h, out)
    return out


def reference_iso(volume, camera, iso, *, lighting=None, scalar_range=None, clipping=None, step=None):
    """The surfaces of ``compositing="iso"`` on the CPU: exact crossings of the trilinear field.

    Parameters
    ----------
    volume, camera :
        As for :func:`render_reference`.
    iso : slicer.model.options.Isosurfaces, float or sequence of float
        Iso values (data units), colours and opacities.
    lighting : slicer.model.lighting.Lighting, optional
        Shading of the hits (default ``Lighting()``, as the GL renderer's "iso").
    scalar_range : None, "data" or (lo, hi)
        The range the values must lie in and the gradient floor is scaled by (None: "data").
    clipping : slicer.model.options.Clipping, optional
        Only the ray's chord through the visible region is searched.
    step : float, optional
        Sub-step of the march, world units; default ``min(spacing) / 16``.  Each sub-step
        that brackets a value is bisected to float64 round-off (60 halvings).

    Returns
    -------
    image : (H, W, 4) float64 ndarray
        Premultiplied RGBA: each hit contributes ``opacity (colour f + s)`` (Blinn-Phong
        factors at the hit) times the transmittance of the hits before it.
    info : dict
        ``hit_distance`` (H, W): ray parameter of the first hit from the camera ray's origin
        (world units, NaN where none); ``hit_points`` (H, W, 3): that hit in world
        coordinates; ``range``; ``step``.
    """
    iso = isosurfaces(iso)
    if iso is None:
        raise InputError("reference_iso needs iso values; pass iso=VALUE(S) or an Isosurfaces")
    _check_options(camera, 2, step, 1.0, 0)
    data, spacing, bmin, bmax = _volume_arrays(volume)
    (lo, hi), _ = _resolve_range(volume, "data" if scalar_range is None else scalar_range, None)
    iso.check_range(lo, hi)
    frame = _BoxFrame(volume)
    origins, directions = _box_rays(frame, camera)
    clip = _visible_halfspaces(frame, camera, clipping, spacing, bmin, bmax)
    grad, light, shade = _shading(Lighting() if lighting is None else lighting, data, spacing,
                                  (lo, hi), frame, camera)
    colors = np.column_stack([np.asarray(iso.colors, np.float64), iso.opacities])
    levels = np.asarray(iso.values, np.float64)
    h = float(step) if step is not None else float(spacing.min()) / 16.0
    image = np.zeros((camera.height, camera.width, 4))
    hits = np.zeros((camera.height, camera.width))
    _k.iso_parallel(origins, directions, data, grad, spacing, bmin, bmax, clip, levels, colors,
                    light, shade, h, 60, T_MIN, image, hits)
    points = frame.points_to_world(origins + hits[..., None] * directions)
    return image, {"hit_distance": hits, "hit_points": points, "range": (lo, hi), "step": h}
