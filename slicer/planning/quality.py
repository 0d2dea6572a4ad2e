"""The quality target as numbers: an error against the converged image that sees local artifacts.

A frame is scored against its converged reference (the same scene at a much finer step) by two
numbers, both over the pixels the volume covers (reference alpha > ``coverage_alpha``, 1/255 by
default: what an 8-bit picture can show at all), both on the **four channels of the
premultiplied linear RGBA** (``docs/conventions.md``), peak 1.0:

* the PSNR, ``10 log10(1 / MSE)`` dB, the MSE the mean of the squared channel differences over
  the covered pixels' four channels: how wrong the picture is on average;
* the worst tile's RMS error: the image cut into ``tile`` × ``tile`` pixel tiles from the top
  left corner (partial tiles at the right and bottom edges included), each tile's RMS over its
  own covered pixels' four channels, the largest of them (tiles without covered pixels do not
  count): a band or a seam that a mean over a whole image dilutes.

:class:`QualityTarget` holds the two bounds (:data:`DEFAULT_TARGET`: 50 dB and 2/255),
:func:`frame_error` measures a frame and :func:`meets` compares.  Numpy only: no GL, no model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from preint.errors import InputError

__all__ = ["QualityTarget", "FrameError", "DEFAULT_TARGET", "DEFAULT_TILE", "DEFAULT_COVERAGE_ALPHA",
           "frame_error", "meets", "psnr_from_mse", "render_pair"]

#: Edge of the tiles whose worst RMS error a target bounds (pixels).
DEFAULT_TILE = 16
#: Reference alpha above which a pixel counts as covered by the volume (one 8-bit step).
DEFAULT_COVERAGE_ALPHA = 1.0 / 255.0
# The default target's two bounds; QualityTarget.at scales the tile bound from these.
_DEFAULT_PSNR_DB = 50.0
_DEFAULT_TILE_RMS = 2.0 / 255.0


def psnr_from_mse(mse, *, peak=1.0):
    """Peak signal-to-noise ratio ``10 log10(peak² / mse)`` in dB; ``inf`` for ``mse == 0``.

    Parameters
    ----------
    mse : float
        Mean squared error (>= 0).
    peak : float
        The signal's peak value (1.0 for premultiplied RGBA).

    Returns
    -------
    float
    """
    mse = float(mse)
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(peak * peak / mse)


def render_pair(image, reference):
    """Both renders as float64 arrays after checking they are comparable RGBA images.

    Parameters
    ----------
    image, reference : (H, W, 4) array_like
        Premultiplied linear RGBA renders of the same size, finite.

    Returns
    -------
    tuple of two (H, W, 4) float64 ndarrays

    Raises
    ------
    InputError
        For different shapes, a shape that is not ``(H, W, 4)``, or NaN/infinite values.
    """
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise InputError(f"images to compare must have the same shape, got {a.shape} and {b.shape}; "
                         "render both with the same camera")
    if a.ndim != 3 or a.shape[2] != 4:
        raise InputError(f"images must be (H, W, 4) RGBA renders, got shape {a.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InputError("an image to compare contains NaN or infinite values; check the render")
    return a, b


def _positive(name, value, *, upper=None):
    """``value`` as a float, or an InputError naming ``name`` unless finite, > 0 (and <= ``upper``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} must be a number") from None
    if not (math.isfinite(v) and v > 0.0) or (upper is not None and v > upper):
        bound = f" and at most {upper:g}" if upper is not None else ""
        raise InputError(f"{name}={value!r} must be a finite number above 0{bound}")
    return v


def _check_tile(tile):
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or tile < 1:
        raise InputError(f"tile={tile!r} must be a whole number of pixels >= 1")
    return int(tile)


def _check_coverage(coverage_alpha):
    try:
        v = float(coverage_alpha)
    except (TypeError, ValueError):
        v = math.nan
    if not 0.0 <= v < 1.0:
        raise InputError(f"coverage_alpha={coverage_alpha!r} must be a number in [0, 1): "
                         "pixels whose reference alpha is above it are scored")
    return v


@dataclass(frozen=True)
class QualityTarget:
    """What a frame must reach against its converged reference (see the module docstring).

    Parameters
    ----------
    psnr_db : float
        Least PSNR (dB) over the covered pixels, > 0.
    worst_tile_rms : float
        Largest RMS error allowed in any tile (premultiplied RGBA units), in (0, 1].
    tile : int
        Tile edge in pixels (default 16).
    coverage_alpha : float
        Reference alpha above which a pixel is scored, in [0, 1) (default 1/255).

    Raises
    ------
    InputError
        Naming the parameter that is out of range.

    Notes
    -----
    The ``quality`` knob's presets come from :meth:`at`: one PSNR, the tile bound scaled with it.
    """

    psnr_db: float
    worst_tile_rms: float
    tile: int = DEFAULT_TILE
    coverage_alpha: float = DEFAULT_COVERAGE_ALPHA

    def __post_init__(self):
        object.__setattr__(self, "psnr_db", _positive("psnr_db", self.psnr_db))
        object.__setattr__(self, "worst_tile_rms", _positive("worst_tile_rms", self.worst_tile_rms, upper=1.0))
        object.__setattr__(self, "tile", _check_tile(self.tile))
        object.__setattr__(self, "coverage_alpha", _check_coverage(self.coverage_alpha))

    @classmethod
    def at(cls, psnr_db, *, tile=DEFAULT_TILE, coverage_alpha=DEFAULT_COVERAGE_ALPHA):
        """The target of ``psnr_db`` with the worst-tile bound scaled as the default's.

        The rule keeps the ratio of the worst tile's RMS to the image's RMS that the default
        allows: at 50 dB the image RMS is ``10^(-50/20)`` = 0.81/255 and a tile may reach
        2/255, 2.48× that.  An error image scaled by ``k`` (what a finer or coarser step does
        to a converging render, to first order) scales the image RMS and every tile's RMS by
        the same ``k``, so one ratio asks the same *evenness* of the error at every level:
        ``worst_tile_rms = 2/255 · 10^((50 − psnr_db)/20)``, i.e. the worst tile's own PSNR
        is ``psnr_db − 7.89`` dB.  40 dB allows 6.32/255, 60 dB 0.63/255.  Capped at 1 (the
        largest possible RMS of premultiplied values).

        Parameters
        ----------
        psnr_db : float
            The PSNR bound (dB), > 0.
        tile, coverage_alpha
            As in the class.

        Returns
        -------
        QualityTarget
        """
        psnr_db = _positive("psnr_db", psnr_db)
        rms = min(1.0, _DEFAULT_TILE_RMS * 10.0 ** ((_DEFAULT_PSNR_DB - psnr_db) / 20.0))
        return cls(psnr_db, rms, tile=tile, coverage_alpha=coverage_alpha)


#: The default still-frame target: 50 dB over the covered pixels and no tile worse than 2/255.
DEFAULT_TARGET = QualityTarget(_DEFAULT_PSNR_DB, _DEFAULT_TILE_RMS)


@dataclass(frozen=True)
class FrameError:
    """A frame's error against its reference (:func:`frame_error`).

    Attributes
    ----------
    psnr_db : float
        PSNR (dB, peak 1) over the covered pixels' four channels; ``inf`` when they are exact
        or when nothing is covered.
    rms : float
        RMS error over the same values (0 when nothing is covered).
    worst_tile_rms : float
        The largest tile RMS (0 when nothing is covered).
    worst_tile : tuple of int or None
        ``(row, col)`` of that tile's top-left pixel (row 0 at the top); the first in row-major
        order on ties; None when nothing is covered.
    covered : int
        Number of covered pixels.
    tile : int
        The tile edge used (pixels).
    coverage_alpha : float
        The coverage threshold used.
    """

    psnr_db: float
    rms: float
    worst_tile_rms: float
    worst_tile: tuple | None
    covered: int
    tile: int
    coverage_alpha: float

    @property
    def empty(self):
        """Whether no pixel was covered (nothing was scored)."""
        return self.covered == 0


def _tile_sums(values, tile):
    """Sums of ``values`` ``(H, W)`` over ``tile`` × ``tile`` tiles, partial edge tiles included."""
    h, w = values.shape
    rows, cols = -(-h // tile), -(-w // tile)
    padded = np.zeros((rows * tile, cols * tile), dtype=np.float64)
    padded[:h, :w] = values
    return padded.reshape(rows, tile, cols, tile).sum(axis=(1, 3))


def frame_error(image, reference, *, tile=DEFAULT_TILE, coverage_alpha=DEFAULT_COVERAGE_ALPHA):
    """The PSNR over covered pixels and the worst tile's RMS error of ``image`` against ``reference``.

    Parameters
    ----------
    image, reference : (H, W, 4) array_like
        Premultiplied linear RGBA, ``reference`` the converged render of the same view.
    tile : int
        Tile edge in pixels; tiles start at the top-left pixel, the last row and column of
        tiles may be partial.
    coverage_alpha : float
        A pixel is covered when ``reference[..., 3] > coverage_alpha``; only covered pixels
        are scored (what the image shows where the reference is emptier is not counted).

    Returns
    -------
    FrameError
        With ``covered == 0`` (``psnr_db`` inf, RMS 0, ``worst_tile`` None) when nothing is
        covered.

    Raises
    ------
    InputError
        For images that are not comparable (:func:`render_pair`) or a bad ``tile`` or
        ``coverage_alpha``.
    """
    tile = _check_tile(tile)
    coverage_alpha = _check_coverage(coverage_alpha)
    a, b = render_pair(image, reference)
    covered = b[..., 3] > coverage_alpha
    n = int(covered.sum())
    if n == 0:
        return FrameError(math.inf, 0.0, 0.0, None, 0, tile, coverage_alpha)
    squared = np.where(covered, np.sum((a - b) ** 2, axis=-1), 0.0)     # (H, W): 4 channels summed
    mse = float(squared.sum()) / (4 * n)
    counts = _tile_sums(covered.astype(np.float64), tile)
    sums = _tile_sums(squared, tile)
    tile_ms = np.where(counts > 0, sums / np.maximum(4.0 * counts, 1.0), -1.0)
    worst = np.unravel_index(int(np.argmax(tile_ms)), tile_ms.shape)
    return FrameError(psnr_from_mse(mse), math.sqrt(mse), math.sqrt(float(tile_ms[worst])),
                      (int(worst[0]) * tile, int(worst[1]) * tile), n, tile, coverage_alpha)


def meets(error, target=DEFAULT_TARGET):
    """Whether a frame's error reaches ``target``: both bounds, PSNR and worst tile.

    Parameters
    ----------
    error : FrameError
    target : QualityTarget

    Returns
    -------
    bool
        True for an empty coverage (nothing was scored, nothing is wrong).

    Raises
    ------
    InputError
        When ``error`` was measured with another tile edge or coverage threshold than the
        target's (the numbers would not mean what the target bounds).
    """
    if (error.tile, error.coverage_alpha) != (target.tile, target.coverage_alpha):
        raise InputError(f"the error was measured with tile={error.tile}, coverage_alpha="
                         f"{error.coverage_alpha:g} but the target has tile={target.tile}, coverage_alpha="
                         f"{target.coverage_alpha:g}; measure with frame_error(..., tile={target.tile}, "
                         f"coverage_alpha={target.coverage_alpha!r})")
    return error.psnr_db >= target.psnr_db and error.worst_tile_rms <= target.worst_tile_rms
