"""Image-error metrics for comparing renders with the CPU reference.

All inputs are renders as the project defines them (``docs/conventions.md``):
``(H, W, 4)`` float premultiplied linear RGBA over transparent black.

* :func:`rmse`, :func:`psnr`, :func:`max_abs`: over every pixel and all four
  channels of the premultiplied RGBA, no background (peak 1.0).  The quality target's
  measures (PSNR over the covered pixels, the worst tile) are
  :func:`slicer.planning.quality.frame_error`; both share its PSNR formula.
* :func:`delta_e`: what a viewer sees.  Both images are composited over an
  opaque background colour in linear light, clipped to the displayable range
  (as the sRGB encoding does), converted to CIELAB (D65 white, sRGB primaries)
  and compared with **CIEDE2000** (or CIE76 with ``formula="76"``).
* :func:`ring_amplitude`: the "wood-grain" measure, the amplitude of the
  error's sinusoidal component at the slice-ring frequency.
"""
from __future__ import annotations

import math

import numpy as np

from preint.errors import InputError
from slicer.planning.quality import psnr_from_mse, render_pair

__all__ = ["rmse", "psnr", "max_abs", "srgb_to_lab", "linear_to_lab", "ciede2000",
           "delta_e", "ring_amplitude", "ring_period_px", "error_field"]

# sRGB (IEC 61966-2-1) linear RGB -> CIE XYZ, D65; and the D65 reference white (Y = 1).
_RGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                        [0.2126729, 0.7151522, 0.0721750],
                        [0.0193339, 0.1191920, 0.9503041]])
_D65_WHITE = _RGB_TO_XYZ.sum(axis=1)  # (0.95047, 1.0, 1.08883): RGB white maps to the white point
# CIELAB constants (CIE 15): the cube root's linear segment below (6/29)^3.
_LAB_EPS = (6.0 / 29.0) ** 3
_LAB_KAPPA = (29.0 / 6.0) ** 2 / 3.0


def _pair(a, b):
    # One check of comparable renders for the benchmarks and the quality target.
    return render_pair(a, b)


def rmse(image, reference):
    """Root-mean-square difference over all pixels and the 4 RGBA channels (float)."""
    a, b = _pair(image, reference)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def psnr(image, reference, *, peak=1.0):
    """Peak signal-to-noise ratio in dB: ``10 log10(peak² / MSE)`` over RGBA (``inf`` if equal)."""
    a, b = _pair(image, reference)
    return psnr_from_mse(np.mean((a - b) ** 2), peak=peak)


def max_abs(image, reference):
    """Largest absolute difference of any channel of any pixel (float)."""
    a, b = _pair(image, reference)
    return float(np.max(np.abs(a - b)))


# -- colour -------------------------------------------------------------------------------------
def linear_to_lab(rgb):
    """Linear sRGB-primaries RGB (clipped to [0, 1]) to CIELAB under D65.

    Parameters
    ----------
    rgb : (..., 3) array_like
        Linear RGB; values outside [0, 1] are clipped (a display cannot show them).

    Returns
    -------
    (..., 3) float64 ndarray
        ``L*`` in [0, 100], ``a*``, ``b*``.
    """
    rgb = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    xyz = rgb @ _RGB_TO_XYZ.T / _D65_WHITE
    f = np.where(xyz > _LAB_EPS, np.cbrt(xyz), _LAB_KAPPA * xyz + 4.0 / 29.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]),
                     200.0 * (f[..., 1] - f[..., 2])], axis=-1)


def srgb_to_lab(srgb):
    """sRGB-encoded colours in [0, 1] (``(..., 3)``) to CIELAB (D65)."""
    v = np.clip(np.asarray(srgb, dtype=np.float64), 0.0, 1.0)
    linear = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    return linear_to_lab(linear)


def ciede2000(lab1, lab2):
    """CIEDE2000 colour difference (Sharma, Wu & Dalal 2005), ``kL = kC = kH = 1``.

    Parameters
    ----------
    lab1, lab2 : (..., 3) array_like
        CIELAB colours.

    Returns
    -------
    (...) float64 ndarray
    """
    lab1 = np.asarray(lab1, dtype=np.float64)
    lab2 = np.asarray(lab2, dtype=np.float64)
    L1, a1, b1 = np.moveaxis(lab1, -1, 0)
    L2, a2, b2 = np.moveaxis(lab2, -1, 0)
    c_bar = 0.5 * (np.hypot(a1, b1) + np.hypot(a2, b2))
    g = 0.5 * (1.0 - np.sqrt(c_bar ** 7 / (c_bar ** 7 + 25.0 ** 7)))
    a1p, a2p = (1.0 + g) * a1, (1.0 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360.0
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360.0
    both = (c1p * c2p) != 0.0  # the hue is undefined for a neutral colour
    dh = h2p - h1p
    dh = np.where(dh > 180.0, dh - 360.0, np.where(dh < -180.0, dh + 360.0, dh))
    dh = np.where(both, dh, 0.0)
    dL = L2 - L1
    dC = c2p - c1p
    dH = 2.0 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh) / 2.0)
    L_bar = 0.5 * (L1 + L2)
    cp_bar = 0.5 * (c1p + c2p)
    hsum = h1p + h2p
    h_bar = np.where(np.abs(h1p - h2p) <= 180.0, 0.5 * hsum,
                     np.where(hsum < 360.0, 0.5 * (hsum + 360.0), 0.5 * (hsum - 360.0)))
    h_bar = np.where(both, h_bar, hsum)
    t = (1.0 - 0.17 * np.cos(np.radians(h_bar - 30.0)) + 0.24 * np.cos(np.radians(2.0 * h_bar))
         + 0.32 * np.cos(np.radians(3.0 * h_bar + 6.0)) - 0.20 * np.cos(np.radians(4.0 * h_bar - 63.0)))
    d_theta = 30.0 * np.exp(-(((h_bar - 275.0) / 25.0) ** 2))
    r_c = 2.0 * np.sqrt(cp_bar ** 7 / (cp_bar ** 7 + 25.0 ** 7))
    s_l = 1.0 + 0.015 * (L_bar - 50.0) ** 2 / np.sqrt(20.0 + (L_bar - 50.0) ** 2)
    s_c = 1.0 + 0.045 * cp_bar
    s_h = 1.0 + 0.015 * cp_bar * t
    r_t = -np.sin(np.radians(2.0 * d_theta)) * r_c
    return np.sqrt((dL / s_l) ** 2 + (dC / s_c) ** 2 + (dH / s_h) ** 2
                   + r_t * (dC / s_c) * (dH / s_h))


def delta_e(image, reference, *, background=(1.0, 1.0, 1.0), formula="2000"):
    """Perceptual error of the displayed images: mean and max ΔE over pixels.

    Parameters
    ----------
    image, reference : (H, W, 4) float ndarray
        Premultiplied linear RGBA renders.
    background : 3 floats
        Linear RGB background both are composited over (default white, where
        the thin, faint parts of a render are most visible).
    formula : {"2000", "76"}
        CIEDE2000 (default) or CIE76 (Euclidean distance in CIELAB).

    Returns
    -------
    dict
        ``{"mean": float, "max": float, "formula": "CIEDE2000" | "CIE76"}``.
    """
    a, b = _pair(image, reference)
    bg = np.asarray(background, dtype=np.float64)
    if bg.shape != (3,) or not np.all((bg >= 0) & (bg <= 1)):
        raise InputError(f"background must be 3 linear RGB values in [0, 1], got {background!r}")
    # Straight from premultiplied: rgb + (1 − α) bg; the sRGB encoding clips to [0, 1] and is
    # undone exactly by the Lab conversion, so only the clip remains (inside linear_to_lab).
    lab_a = linear_to_lab(a[..., :3] + (1.0 - a[..., 3:4]) * bg)
    lab_b = linear_to_lab(b[..., :3] + (1.0 - b[..., 3:4]) * bg)
    if formula == "2000":
        d, name = ciede2000(lab_a, lab_b), "CIEDE2000"
    elif formula == "76":
        d, name = np.linalg.norm(lab_a - lab_b, axis=-1), "CIE76"
    else:
        raise InputError(f"formula {formula!r} is unknown; use \"2000\" or \"76\"")
    return {"mean": float(d.mean()), "max": float(d.max()), "formula": name}


# -- wood grain ---------------------------------------------------------------------------------
def error_field(image, reference, *, channel="alpha"):
    """A scalar ``(H, W)`` error image ``image − reference`` for :func:`ring_amplitude`.

    ``channel`` is ``"alpha"``, ``"luminance"`` (Rec. 709 weights of the
    premultiplied colour) or ``"mean"`` (mean of the four channels).
    """
    a, b = _pair(image, reference)
    d = a - b
    if channel == "alpha":
        return d[..., 3]
    if channel == "luminance":
        return d[..., :3] @ _RGB_TO_XYZ[1]
    if channel == "mean":
        return d.mean(axis=-1)
    raise InputError(f"channel {channel!r} is unknown; use \"alpha\", \"luminance\" or \"mean\"")


def ring_amplitude(error, *, period_px, angle_deg=0.0, mask=None):
    """Amplitude of the sinusoidal "wood-grain" component of an error image.

    Slice rings are stripes: the error oscillates with the slice spacing along
    one image direction and is roughly constant along the rings.  With pixel
    centres at ``(x, y) = (col, row)`` and ``u = x cos φ + y sin φ`` (``φ`` =
    ``angle_deg``: 0 means the error varies along image columns, i.e. vertical
    rings), the error over the pixels in ``mask`` is fitted in the least-squares
    sense by ``c + p cos(2π u / P) + q sin(2π u / P)`` (``P`` = ``period_px``)
    and the amplitude ``sqrt(p² + q²)`` is returned: the magnitude of the
    error's Fourier component at the ring frequency ``1/P`` cycles per pixel,
    in the error's units.  A sinusoid ``A cos(2π u/P + φ0)`` plus noise gives
    ``A`` (± noise / sqrt(pixels)); components at other frequencies contribute
    little when the fitted region spans several periods.

    Parameters
    ----------
    error : (H, W) array_like
        Signed error, e.g. :func:`error_field` of a render and its reference.
    period_px : float
        Ring period in pixels (> 2 to be resolvable; see :func:`ring_period_px`).
    angle_deg : float
        Direction ``φ`` across the rings in the image, degrees.
    mask : (H, W) bool array_like, optional
        Pixels to use (e.g. where the reference is not empty); default all.

    Returns
    -------
    float
    """
    err = np.asarray(error, dtype=np.float64)
    if err.ndim != 2:
        raise InputError(f"error must be an (H, W) image, got shape {err.shape}; use error_field()")
    if not (np.isfinite(period_px) and period_px > 0):
        raise InputError(f"period_px must be a positive number of pixels, got {period_px!r}")
    rows, cols = np.indices(err.shape, dtype=np.float64)
    phi = math.radians(angle_deg)
    u = cols * math.cos(phi) + rows * math.sin(phi)
    keep = np.ones(err.shape, bool) if mask is None else np.asarray(mask, bool)
    if keep.shape != err.shape or keep.sum() < 3:
        raise InputError(f"mask must be an (H, W) boolean image selecting at least 3 pixels, "
                         f"got shape {keep.shape} with {int(keep.sum())} selected")
    w = 2.0 * math.pi * u[keep] / period_px
    design = np.stack([np.ones_like(w), np.cos(w), np.sin(w)], axis=1)
    coef, *_ = np.linalg.lstsq(design, err[keep], rcond=None)
    return float(math.hypot(coef[1], coef[2]))


def ring_period_px(*, slab_spacing, tilt_deg, pixel_size):
    """Expected ring period (pixels) of a planar feature seen through view-aligned slabs.

    A thin layer (an iso-surface plane) whose normal makes the angle ``θ`` =
    ``tilt_deg`` with the view direction meets slab planes spaced
    ``slab_spacing`` along the view every ``slab_spacing / tan θ`` world units
    across the image, in the direction of the layer normal's projection.

    Parameters
    ----------
    slab_spacing : float
        Distance between slices along the view direction, world units.
    tilt_deg : float
        Angle between the layer normal and the view direction, in (0, 90) degrees.
    pixel_size : float
        World units per pixel at the layer (orthographic: ``view_height / height``).
    """
    if not 0.0 < tilt_deg < 90.0:
        raise InputError(f"tilt_deg must be in (0, 90) degrees, got {tilt_deg!r}")
    return slab_spacing / math.tan(math.radians(tilt_deg)) / pixel_size
