"""The transfer-function model: emitted colour and extinction as functions of the scalar.

Units (see ``docs/conventions.md``)
-----------------------------------
* Scalars are in the data's own units (e.g. Hounsfield units for CT).
* Colours are linear RGB in 0..1 (the emitted colour, not premultiplied).
* Extinction τ is per *world unit* (the units of the voxel spacing).  Opacity
  ``α`` given for a *unit distance* ``u`` converts as ``τ = −ln(1 − α)/u``,
  so ``α = 1`` (infinite extinction) cannot be represented.

Between control points colour and extinction are linear in the scalar; beyond
the first and last control point they are constant (clamped).  The *domain*
``[lo, hi]`` is the scalar range a table covers; it is the control points'
range unless given explicitly (it may be wider, the ends are then constant, or
narrower, the outer control points are then cut off).

Data-relative domains
---------------------
``domain_units="percentile"`` makes the domain ``[lo, hi]`` percentiles
(0..100) of a volume's non-background voxels, resolved when the volume is
known (:func:`percentile_range`, :func:`resolve_domain`): the TF is then
stretched linearly over the data values at those two percentiles, as a
scalar range is (the control points between follow linearly; they are not
percentiles themselves).  ``domain_units="data"`` (the default) is the
data's own units.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

from .errors import InputError

__all__ = ["TransferFunction", "DOMAIN_UNITS", "PERCENTILE_SAMPLES", "percentile_range",
           "resolve_domain", "check_unit_distance", "sample_stride"]

#: Units of a TF's domain: the data's own units, or percentiles of the non-background voxels.
DOMAIN_UNITS = ("data", "percentile")
#: At most this many voxels are read (a strided sample) to resolve a percentile domain.
PERCENTILE_SAMPLES = 2 ** 20
#: "auto" background: voxels at or below min + this fraction of (max - min) of the sample.
BACKGROUND_FRACTION = 0.05


def _array(value, name, ndim, where):
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}{name} must be numeric; give an array of numbers") from None
    if arr.ndim != ndim:
        raise InputError(f"{where}{name} must have {ndim} dimension(s) but has shape {arr.shape}; "
                         f"give {'(K,)' if ndim == 1 else '(K, 3)'} values")
    bad = np.flatnonzero(~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)) if len(arr) else []
    if len(bad):
        raise InputError(f"{where}{name} of control point {bad[0]} is NaN or infinite; give finite values")
    return arr


class TransferFunction:
    """A piecewise-linear transfer function: colour and extinction per scalar.

    Parameters
    ----------
    scalars : (K,) array_like of float
        Control-point scalar positions, strictly increasing, ``K >= 2``.
    colors : (K, 3) array_like of float
        Emitted linear RGB colour at each control point, each in [0, 1].
    extinction : (K,) array_like of float
        Extinction coefficient τ at each control point, per world unit, >= 0.
    name : str, optional
        A short human-readable name (kept in table metadata).
    source : str, optional
        Where it came from: a file path or ``"preset:NAME"``.
    domain : (2,) sequence of float, optional
        Scalar range ``(lo, hi)`` covered by a table, ``lo < hi``.  Default:
        ``(scalars[0], scalars[-1])``.
    domain_units : {"data", "percentile"}
        ``"data"``: the domain and control points are in the data's units.
        ``"percentile"``: the domain is two percentiles (0 <= lo < hi <= 100)
        of the volume's non-background voxels, resolved at render time
        (:func:`resolve_domain`); the control points share the domain's scale.

    Raises
    ------
    InputError
        For fewer than two points, non-increasing scalars, colours outside
        [0, 1], negative, NaN or infinite values, or a bad domain.
    """

    def __init__(self, scalars, colors, extinction, *, name=None, source=None, domain=None,
                 domain_units="data", _where=""):
        w = _where
        s = _array(scalars, "scalars", 1, w)
        c = _array(colors, "colors", 2, w)
        t = _array(extinction, "extinction", 1, w)
        if len(s) < 2:
            raise InputError(f"{w}a transfer function needs at least 2 control points but has {len(s)}; add points")
        if c.shape != (len(s), 3) or t.shape != (len(s),):
            raise InputError(f"{w}scalars {s.shape}, colors {c.shape} and extinction {t.shape} disagree; "
                             f"give K scalars, (K, 3) colours and K extinctions")
        steps = np.flatnonzero(np.diff(s) <= 0)
        if len(steps):
            k = steps[0] + 1
            raise InputError(f"{w}scalar of control point {k} ({s[k]:g}) is not greater than the previous one "
                             f"({s[k - 1]:g}); sort the points and remove duplicates")
        bad = np.flatnonzero(((c < 0) | (c > 1)).any(axis=1))
        if len(bad):
            raise InputError(f"{w}colour of control point {bad[0]} ({', '.join(f'{v:g}' for v in c[bad[0]])}) "
                             f"is outside [0, 1]; give linear RGB in 0..1")
        bad = np.flatnonzero(t < 0)
        if len(bad):
            raise InputError(f"{w}extinction of control point {bad[0]} is negative ({t[bad[0]]:g}); "
                             f"give values >= 0 per world unit")
        if domain is None:
            lo, hi = s[0], s[-1]
        else:
            try:
                lo, hi = (float(v) for v in domain)
            except (TypeError, ValueError, OverflowError):
                raise InputError(f"{w}domain must be two numbers (lo, hi); got {domain!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InputError(f"{w}domain ({lo:g}, {hi:g}) must be finite with lo < hi; fix the domain")
        if domain_units not in DOMAIN_UNITS:
            raise InputError(f"{w}domain_units {domain_units!r} is unknown; use \"data\" or \"percentile\"")
        if domain_units == "percentile" and not (0.0 <= lo and hi <= 100.0):
            raise InputError(f"{w}a percentile domain ({lo:g}, {hi:g}) must lie within 0..100; fix the domain")
        self.domain_units = domain_units
        for arr in (s, c, t):
            arr.setflags(write=False)
        self.scalars, self.colors, self.extinction = s, c, t
        self.domain = (float(lo), float(hi))
        self.name = name
        self.source = source

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_opacity(cls, scalars, colors, opacity, *, unit_distance=1.0, name=None, source=None,
                     domain=None, domain_units="data", _where=""):
        """Build from opacity per unit distance instead of extinction.

        Parameters
        ----------
        opacity : (K,) array_like of float
            Opacity ``α`` of a slab ``unit_distance`` world units thick, in [0, 1).
        unit_distance : float
            The thickness ``u`` (world units, > 0) that ``opacity`` refers to;
            ``τ = −ln(1 − α)/u``.

        Other parameters are as for :class:`TransferFunction`.
        """
        a = _array(opacity, "opacity", 1, _where)
        u = check_unit_distance(unit_distance)
        bad = np.flatnonzero((a < 0) | (a >= 1))
        if len(bad):
            raise InputError(f"{_where}opacity of control point {bad[0]} is {a[bad[0]]:g} but must be in [0, 1) "
                             f"(1 means infinite extinction); lower it below 1, e.g. 0.999")
        return cls(scalars, colors, -np.log1p(-a) / u, name=name, source=source, domain=domain,
                   domain_units=domain_units, _where=_where)

    # -- evaluation ---------------------------------------------------------------
    def evaluate(self, s):
        """Colour and extinction at scalar(s) ``s``.

        Parameters
        ----------
        s : array_like of float, any shape ``S``
            Scalars in data units; values beyond the control points are clamped
            to the end values.

        Returns
        -------
        colors : (*S, 3) ndarray of float64
            Linear RGB in [0, 1].
        extinction : (*S,) ndarray of float64
            τ per world unit.
        """
        s = np.asarray(s, dtype=np.float64)
        flat = s.reshape(-1)
        col = np.stack([np.interp(flat, self.scalars, self.colors[:, ch]) for ch in range(3)], axis=-1)
        ext = np.interp(flat, self.scalars, self.extinction)
        return col.reshape(s.shape + (3,)), ext.reshape(s.shape)

    def sample_positions(self, n):
        """The ``n`` scalars ``s_i = lo + i (hi − lo)/(n − 1)`` a table of size ``n`` uses."""
        n = _check_size(n)
        lo, hi = self.domain
        # lo + i*step (not linspace's blend) so that the formula in the conventions holds bit for bit.
        return lo + np.arange(n) * ((hi - lo) / (n - 1))

    def sample(self, n):
        """The TF as a table of size ``n`` sees it.

        The TF is evaluated at ``s_i = lo + i (hi − lo)/(n − 1)``, ``i = 0..n−1``
        (``docs/conventions.md``); tables treat it as linear *between these
        samples*, so control-point detail narrower than ``(hi − lo)/(n − 1)``
        is smoothed (a spike between two samples may vanish): use a larger
        ``n`` to resolve it.

        Returns
        -------
        colors : (n, 3) ndarray of float64
        extinction : (n,) ndarray of float64, per world unit
        """
        return self.evaluate(self.sample_positions(n))

    def opacity(self, unit_distance=1.0):
        """Opacity ``1 − exp(−τ u)`` of each control point for a slab ``u`` world units thick, shape (K,)."""
        u = check_unit_distance(unit_distance)
        return -np.expm1(-self.extinction * u)

    # -- derived transfer functions -------------------------------------------------
    def with_domain(self, lo, hi, *, units=None):
        """A copy rescaled so that the current domain maps linearly onto ``[lo, hi]``.

        Control points move with the domain (as ParaView's "rescale to range").
        ``units`` is the new :attr:`domain_units` (default: unchanged); a
        percentile TF resolved against a volume is ``tf.with_domain(*resolve_domain(tf, data),
        units="data")``.
        """
        units = self.domain_units if units is None else units
        lo, hi = TransferFunction(self.scalars, self.colors, self.extinction, domain=(lo, hi),
                                  domain_units=units).domain  # validates lo, hi and units
        a, b = self.domain
        k = (hi - lo) / (b - a)
        if not np.isfinite(k):
            raise InputError(f"domain ({lo:g}, {hi:g}) is too wide to rescale onto; give a narrower domain")
        scalars = lo + (self.scalars - a) * k
        return TransferFunction(scalars, self.colors, self.extinction, name=self.name, source=self.source,
                                domain=(lo, hi), domain_units=units)

    def scaled(self, extinction_scale):
        """A copy with every extinction multiplied by ``extinction_scale`` (>= 0, finite)."""
        try:
            f = float(extinction_scale)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"extinction_scale must be a number, got {extinction_scale!r}") from None
        if not (np.isfinite(f) and f >= 0):
            raise InputError(f"extinction_scale must be finite and >= 0, got {extinction_scale!r}")
        return TransferFunction(self.scalars, self.colors, self.extinction * f, name=self.name,
                                source=self.source, domain=self.domain, domain_units=self.domain_units)

    # -- identity -------------------------------------------------------------------
    def digest(self):
        """SHA-256 hex digest of the TF's numbers (domain and control points; not name or source).

        The canonical serialisation is the ASCII tag ``preint-tf-1``, then the
        point count K as little-endian uint64, then little-endian float64:
        ``lo, hi``, the K scalars, the (K, 3) colours row by row, the K
        extinctions.  A percentile TF appends ``domain_units=percentile``
        (data-unit TFs keep the digests they always had).
        """
        h = hashlib.sha256(b"preint-tf-1")
        h.update(np.uint64(len(self.scalars)).astype("<u8").tobytes())
        for arr in (np.array(self.domain), self.scalars, self.colors, self.extinction):
            h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
        if self.domain_units != "data":
            h.update(f"domain_units={self.domain_units}".encode("ascii"))
        return h.hexdigest()

    def __len__(self):
        return len(self.scalars)

    def __eq__(self, other):
        if not isinstance(other, TransferFunction):
            return NotImplemented
        return self.digest() == other.digest()

    __hash__ = None

    def __repr__(self):
        lo, hi = self.domain
        pct = " percentile" if self.domain_units == "percentile" else ""
        return (f"TransferFunction(name={self.name!r}, points={len(self.scalars)}, domain=({lo:g}, {hi:g}){pct}, "
                f"max_extinction={self.extinction.max():g}/world unit)")


def check_unit_distance(u):
    """``u`` as a float number of world units, checked finite and > 0.

    Raises
    ------
    InputError
        When ``u`` is not a number, not finite or not positive.
    """
    try:
        u = float(u)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"unit_distance must be a number of world units, got {u!r}") from None
    if not (np.isfinite(u) and u > 0):
        raise InputError(f"unit_distance must be finite and > 0 world units, got {u:g}; pass e.g. 1.0")
    return u


def _check_size(n):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise InputError(f"size n must be an integer >= 2, got {n!r}")
    return int(n)


def percentile_range(data, percentiles, *, background="auto", max_samples=PERCENTILE_SAMPLES):
    """Data values at two percentiles of the non-background voxels, from a strided sample.

    Parameters
    ----------
    data : ndarray, any shape (a ``numpy.memmap`` is fine)
        The volume's scalars.  At most ``max_samples`` of them are read: every
        ``m``-th node along each axis with ``m = ceil((size / max_samples)^(1/ndim))``,
        so a large memory-mapped volume is never scanned whole.
    percentiles : (lo, hi) floats
        In 0..100, ``lo < hi``.
    background : "auto", None or float
        Voxels at or below this value are left out.  ``"auto"``: the sample's
        ``min + 0.05 (max - min)`` (MRI background and its noise); None: keep all.
    max_samples : int
        Upper bound on the voxels read (>= 1).

    Returns
    -------
    (lo, hi) : tuple of float
        In data units, ``lo < hi``.

    Raises
    ------
    InputError
        When nothing is left above the background or the two values coincide.
    """
    try:
        p_lo, p_hi = (float(v) for v in percentiles)
    except (TypeError, ValueError):
        raise InputError(f"percentiles must be two numbers (lo, hi) in 0..100, got {percentiles!r}") from None
    if not (0.0 <= p_lo < p_hi <= 100.0):
        raise InputError(f"percentiles ({p_lo:g}, {p_hi:g}) must satisfy 0 <= lo < hi <= 100; fix them")
    if isinstance(max_samples, bool) or not isinstance(max_samples, (int, np.integer)) or max_samples < 1:
        raise InputError(f"max_samples must be a whole number >= 1, got {max_samples!r}")
    data = np.asarray(data) if not isinstance(data, np.ndarray) else data
    if data.size == 0:
        raise InputError("cannot resolve a percentile domain of an empty volume")
    stride = sample_stride(data.shape, max_samples)
    sample = np.asarray(data[(slice(None, None, stride),) * data.ndim], dtype=np.float64).ravel()
    sample = sample[np.isfinite(sample)]
    if background is not None and sample.size:
        if isinstance(background, str):
            if background != "auto":
                raise InputError(f"background {background!r} is not understood; give \"auto\", None or a number")
            lo_v, hi_v = sample.min(), sample.max()
            background = lo_v + BACKGROUND_FRACTION * (hi_v - lo_v)
            keep = sample > background if hi_v > lo_v else np.ones(sample.shape, bool)
        else:
            keep = sample > float(background)
        sample = sample[keep]
    if sample.size == 0:
        raise InputError(f"no voxels lie above the background ({background!r}) to resolve a percentile "
                         "domain; give an explicit range (--range LO HI) or background=None")
    lo, hi = (float(v) for v in np.percentile(sample, [p_lo, p_hi]))
    if not lo < hi:
        raise InputError(f"the volume's percentiles {p_lo:g} and {p_hi:g} are both {lo:g}, so the "
                         "percentile domain is empty; give an explicit range (--range LO HI)")
    return lo, hi


def sample_stride(shape, max_samples):
    """Smallest stride m with at most ``max_samples`` nodes in ``data[::m, ::m, ...]``.

    The sample :func:`percentile_range` reads; callers holding lazy data read the same one.
    """
    size = math.prod(shape)
    stride = max(1, math.floor((size / max_samples) ** (1.0 / max(len(shape), 1))))
    while math.prod(-(-n // stride) for n in shape) > max_samples:
        stride += 1
    return stride


def resolve_domain(tf, data, **options):
    """The TF's domain in data units: its own, or its percentiles of ``data`` resolved.

    ``options`` go to :func:`percentile_range` (``background``, ``max_samples``).
    """
    if tf.domain_units == "percentile":
        return percentile_range(data, tf.domain, **options)
    return tuple(tf.domain)
