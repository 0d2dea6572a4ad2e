"""Orbit camera: the one definition of view, projection and pixel rays.

Conventions (shared by the GL renderer and the CPU reference renderer)
----------------------------------------------------------------------
* World space is right-handed, in the volume's spacing units (e.g. mm).
  The volume's box is centred on the origin (see :mod:`slicer.volume`).
* The camera orbits ``target`` (default: the origin).  With ``azimuth = 0``
  and ``elevation = 0`` the eye sits on the +z axis and looks down -z; image
  columns run along world +x, image rows run *down* along world -y (world +y
  is "up").  ``azimuth`` (degrees) turns the eye about world +y towards +x;
  ``elevation`` (degrees) lifts it towards +y; ``roll`` (degrees) turns the
  image counter-clockwise about the view axis.
* Images are ``(height, width, ...)`` arrays, row 0 at the top.  The centre of
  pixel ``(row, col)`` has normalised device coordinates
  ``x = 2 (col + 0.5) / width - 1`` and ``y = 1 - 2 (row + 0.5) / height``.
* Orthographic: the viewport spans ``view_height`` world units vertically
  (and ``view_height * width / height`` horizontally) and all rays are
  parallel to the view direction.  Perspective: ``fov`` is the full vertical
  field of view in degrees and rays start at the eye.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from preint.errors import InputError

PROJECTIONS = ("orthographic", "perspective")


@dataclass(frozen=True)
class Camera:
    """An orbit camera.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    azimuth, elevation, roll : float
        Orbit angles in degrees (see the module docstring for directions).
    distance : float
        Eye-to-target distance in world units.  For orthographic views it only
        places the eye (it must lie outside the volume).
    projection : {"orthographic", "perspective"}
    view_height : float
        Orthographic only: the world height covered by the image.
    fov : float
        Perspective only: full vertical field of view in degrees.
    target : tuple of 3 float
        The orbit centre in world coordinates.
    """

    width: int = 512
    height: int = 512
    azimuth: float = 0.0
    elevation: float = 0.0
    roll: float = 0.0
    distance: float = 4.0
    projection: str = "orthographic"
    view_height: float = 2.0
    fov: float = 30.0
    target: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("width", "height", "azimuth", "elevation", "roll", "distance", "view_height", "fov"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise InputError(f"{name} must be a number, got {type(value).__name__} {value!r}")
        if self.projection not in PROJECTIONS:
            raise InputError(
                f"projection must be one of {PROJECTIONS}, got {self.projection!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise InputError(f"{name} must be a positive whole number of pixels, got {value!r}")
        for name in ("azimuth", "elevation", "roll", "distance", "view_height", "fov"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.distance <= 0:
            raise InputError(f"distance must be > 0 world units, got {self.distance!r}")
        if self.view_height <= 0:
            raise InputError(f"view_height must be > 0 world units, got {self.view_height!r}")
        if not 0 < self.fov < 180:
            raise InputError(f"fov must be in (0, 180) degrees, got {self.fov!r}")
        object.__setattr__(self, "target", _point(self.target, "target"))

    # -- construction helpers -------------------------------------------------
    @classmethod
    def fit(cls, extent, *, zoom=1.0, margin=1.05, target=(0.0, 0.0, 0.0), **fields):
        """A camera whose view contains the whole box of size ``extent`` from any angle.

        The box's bounding sphere (radius ``R = |extent| / 2``, centred on
        ``target``: pass an oriented volume's ``center``) fills the image's
        shorter side, scaled by ``margin / zoom``.  ``fields`` are the other
        camera fields (``width``, ``height``, ``azimuth``, ``elevation``,
        ``roll``, ``projection``, ``fov``); ``distance`` and ``view_height``
        are chosen here.
        """
        try:
            extent = np.asarray(extent, dtype=np.float64)
        except (TypeError, ValueError):
            extent = np.zeros(0)
        if extent.shape != (3,) or not np.all(np.isfinite(extent)) or np.any(extent < 0):
            raise InputError(f"extent must be 3 finite non-negative lengths, got {extent!r}")
        for name, value in (("zoom", zoom), ("margin", margin)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a finite number > 0, got {value!r}")
        bad = set(fields) - {"width", "height", "azimuth", "elevation", "roll", "projection", "fov"}
        if bad:
            raise InputError(f"Camera.fit got unknown option(s) {', '.join(sorted(bad))}; it takes "
                             "width, height, azimuth, elevation, roll, projection, fov, zoom, margin, target")
        base = cls(**fields, target=target)
        radius = max(0.5 * float(np.linalg.norm(extent)), 1e-12)
        aspect = min(1.0, base.width / base.height)
        half = radius * margin / zoom
        if base.projection == "perspective":
            half_tan = math.tan(math.radians(base.fov) / 2)
            # The sphere must fit the narrower half-angle.
            return replace(base, distance=half / math.sin(math.atan(half_tan * aspect)))
        return replace(base, distance=3.0 * radius + 1.0, view_height=2.0 * half / aspect)

    def replace(self, **changes) -> "Camera":
        """A copy with some fields changed (e.g. ``cam.replace(azimuth=30)``)."""
        return replace(self, **changes)

    # -- geometry ---------------------------------------------------------------
    @property
    def aspect(self) -> float:
        return self.width / self.height

    def basis(self):
        """``(right, up, back)`` unit vectors in world space; ``back`` points at the eye."""
        az, el, ro = (math.radians(a) for a in (self.azimuth, self.elevation, self.roll))
        back = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        right = np.array([math.cos(az), 0.0, -math.sin(az)])
        up = np.cross(back, right)
        c, s = math.cos(ro), math.sin(ro)
        # Counter-clockwise image rotation by `roll`: rotate the basis the other way.
        right, up = c * right - s * up, s * right + c * up
        return right, up, back

    @property
    def eye(self) -> np.ndarray:
        return np.asarray(self.target, dtype=np.float64) + self.distance * self.basis()[2]

    @property
    def view_direction(self) -> np.ndarray:
        """Unit vector from the eye towards the target."""
        return -self.basis()[2]

    def view_matrix(self) -> np.ndarray:
        """4x4 world-to-eye matrix (eye space looks down -z, +y up), row-major float64."""
        right, up, back = self.basis()
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = right, up, back
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    def projection_matrix(self, near: float, far: float) -> np.ndarray:
        """4x4 OpenGL-style projection matrix (clip z in [-1, 1]), row-major float64."""
        if not 0 < near < far:
            raise InputError(f"need 0 < near < far, got near={near}, far={far}")
        m = np.zeros((4, 4))
        if self.projection == "orthographic":
            half_h = self.view_height / 2
            half_w = half_h * self.aspect
            m[0, 0], m[1, 1] = 1 / half_w, 1 / half_h
            m[2, 2], m[2, 3] = -2 / (far - near), -(far + near) / (far - near)
            m[3, 3] = 1
        else:
            f = 1 / math.tan(math.radians(self.fov) / 2)
            m[0, 0], m[1, 1] = f / self.aspect, f
            m[2, 2], m[2, 3] = -(far + near) / (far - near), -2 * far * near / (far - near)
            m[3, 2] = -1
        return m

    def pixel_ndc(self):
        """NDC coordinates ``(x, y)`` of every pixel centre, each ``(height, width)``."""
        x = 2 * (np.arange(self.width) + 0.5) / self.width - 1
        y = 1 - 2 * (np.arange(self.height) + 0.5) / self.height
        return np.meshgrid(x, y)

    def rays(self):
        """World-space rays through every pixel centre.

        Returns
        -------
        origins : (height, width, 3) float64 ndarray
            Ray start points: on the image plane through the eye (orthographic)
            or the eye itself (perspective).
        directions : (height, width, 3) float64 ndarray
            Unit direction vectors.
        """
        right, up, back = self.basis()
        x, y = self.pixel_ndc()
        eye = self.eye
        if self.projection == "orthographic":
            half_h = self.view_height / 2
            half_w = half_h * self.aspect
            origins = eye + (x * half_w)[..., None] * right + (y * half_h)[..., None] * up
            directions = np.broadcast_to(-back, origins.shape).copy()
        else:
            t = math.tan(math.radians(self.fov) / 2)
            d = -back + (x * t * self.aspect)[..., None] * right + (y * t)[..., None] * up
            directions = d / np.linalg.norm(d, axis=-1, keepdims=True)
            origins = np.broadcast_to(eye, directions.shape).copy()
        return origins, directions


def _point(value, name):
    """A finite world point as a tuple of 3 floats."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be 3 finite world coordinates (x, y, z), got {value!r}")
    return tuple(float(v) for v in arr)
