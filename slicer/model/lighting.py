"""Blinn-Phong local illumination of the emission-absorption model (see docs/lighting.md).

At a point with normal ``N = g / max(|g|, g_floor)`` (``g`` the trilinearly
interpolated node gradient of the raw scalar, see :mod:`slicer.numeric.gradients`),
light direction ``L`` (towards the light) and view direction ``V`` (towards
the eye, per ray), ``H = (L + V)/|L + V|``:

* emission factor ``f = k_a + k_d |N.L|`` multiplies the TF colour;
* white specular ``s = k_s |N.H|^shininess`` is emitted with the same extinction,

so the source term is ``tau (c f + s)``.  Two-sided ``|.|`` because a scalar
field's gradient sign says only which side is denser, not which way a surface
faces.  Where ``|g|`` falls below ``g_floor`` (``GRADIENT_FLOOR`` of ``t`` per
voxel, in raw units: :meth:`Lighting.gradient_floor`) ``N`` shrinks with it,
so ``f`` goes continuously to ``k_a`` and ``s`` to 0 in flat regions instead
of flickering with noise directions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from preint.errors import InputError
from preint.transfer import TransferFunction

__all__ = ["Lighting", "parse_light", "GRADIENT_FLOOR", "LIGHT_SPACES"]

#: Gradients shorter than this change of t per voxel (finest spacing) are treated as flat.
GRADIENT_FLOOR = 1e-3
LIGHT_SPACES = ("view", "world")


def _number(value, name, minimum=0.0):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or \
            not math.isfinite(value) or value < minimum:
        raise InputError(f"lighting {name}={value!r} must be a finite number >= {minimum:g}")
    return float(value)


def parse_light(text):
    """``"headlight"``, ``"view:X,Y,Z"`` or ``"world:X,Y,Z"`` -> the ``light`` of :class:`Lighting`."""
    text = str(text).strip()
    if text == "headlight":
        return "headlight"
    space, _, rest = text.partition(":")
    try:
        vec = tuple(float(v) for v in rest.split(","))
    except ValueError:
        vec = ()
    if space not in LIGHT_SPACES or len(vec) != 3:
        raise InputError(f"--light {text!r} is not understood; use headlight, view:X,Y,Z or world:X,Y,Z")
    if not all(math.isfinite(v) for v in vec) or not any(vec):
        raise InputError(f"--light {text!r} needs a finite non-zero direction X,Y,Z (towards the light)")
    return (space, vec)


@dataclass(frozen=True)
class Lighting:
    """Blinn-Phong parameters and the light.

    Parameters
    ----------
    ambient, diffuse, specular : float
        ``k_a``, ``k_d``, ``k_s`` (>= 0, unitless).
    shininess : float
        Specular exponent (>= 1).
    light : "headlight" or ("view" | "world", (x, y, z))
        Direction *towards* a directional light.  "headlight" is
        ``("view", (0, 0, 1))``: from the camera, along its view axis.  View
        space is the camera's (right, up, back) basis (``Camera.basis``).
    """

    ambient: float = 0.3
    diffuse: float = 0.7
    specular: float = 0.3
    shininess: float = 32.0
    light: object = "headlight"

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular"):
            object.__setattr__(self, name, _number(getattr(self, name), name))
        object.__setattr__(self, "shininess", _number(self.shininess, "shininess", 1.0))
        light = self.light
        if light != "headlight":
            ok = isinstance(light, tuple) and len(light) == 2 and light[0] in LIGHT_SPACES
            vec = np.asarray(light[1], dtype=np.float64) if ok else None
            if not ok or vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0:
                raise InputError(f"lighting light={light!r} must be 'headlight' or ('view'|'world', "
                                 "(x, y, z)) with a non-zero finite vector")
            object.__setattr__(self, "light", (light[0], tuple(float(v) for v in vec)))

    def direction(self, camera):
        """Unit world-space vector towards the light for ``camera``, shape (3,)."""
        if self.light == "headlight":
            space, vec = "view", (0.0, 0.0, 1.0)
        else:
            space, vec = self.light
        vec = np.asarray(vec, dtype=np.float64)
        if space == "view":
            right, up, back = camera.basis()
            vec = vec[0] * right + vec[1] * up + vec[2] * back
        return vec / np.linalg.norm(vec)

    def gradient_floor(self, spacing, lo, hi):
        """``g_floor`` in raw scalar units per world unit for a volume's spacing and range."""
        return GRADIENT_FLOOR * abs(hi - lo) / float(min(spacing))


def density_tf(tf, table_size):
    """The density model ``χ' = χ ρ`` (``ρ = t``) as a TF: extinction times ``t`` at the table samples.

    With emission ``c τ`` scaling extinction and emission by the data value is
    the TF ``(c, τ t)``.  It is applied at the ``table_size`` samples
    ``t_i = i/(n-1)`` (so ``τ t`` is piecewise linear between samples, like
    every TF here) and returned as a TF whose control points are those samples,
    so the tables, the Riemann texture and the reference all see the same numbers.
    """
    colors, extinction = tf.sample(table_size)
    t = np.arange(table_size) / (table_size - 1)
    return TransferFunction(tf.sample_positions(table_size), colors, extinction * t,
                            name=tf.name, source=tf.source, domain=tf.domain,
                            domain_units=getattr(tf, "domain_units", "data"))
