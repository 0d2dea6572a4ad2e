"""Orbit camera: the one definition of view, projection, named views and framing.

Conventions (shared by the GL renderer and the CPU reference renderer)
----------------------------------------------------------------------
* World space is right-handed, in the volume's spacing units (e.g. mm).
  Unoriented volumes have their box centred on the origin; oriented ones sit
  where their affine puts them, in RAS+ patient millimetres (+x the
  patient's right, +y anterior, +z superior; see :mod:`slicer.model.volume`).
* The camera orbits ``target`` (default: the box centre) in an *orbit frame*
  ``frame = (right0, up0, back0)``: three world unit vectors, right-handed.
  With ``azimuth = 0`` and ``elevation = 0`` the eye sits on ``back0`` and
  looks along ``-back0``; image columns run along ``right0``, image rows run
  *down* along ``-up0``.  ``azimuth`` (degrees) turns the eye about ``up0``
  towards ``right0``; ``elevation`` (degrees) lifts it towards ``up0``;
  ``roll`` (degrees) turns the image counter-clockwise about the view axis.
* The default frame is the world's: ``right0 = +x``, ``up0 = +y``,
  ``back0 = +z`` (the eye on +z looking down -z, world +y up): the behaviour
  of unoriented volumes.  :data:`PATIENT_FRAME` is the patient's: the eye
  in front of the face (``back0 = +y``, anterior), superior up
  (``up0 = +z``), so the patient's left (-x) is on the image right.  The
  named :data:`VIEWS` are azimuth/elevation presets in that frame, so
  azimuth orbits about the superior axis and elevation lifts towards it.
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

__all__ = ["Camera", "PROJECTIONS", "FRAMINGS", "VIEWS", "WORLD_FRAME", "PATIENT_FRAME", "view_angles"]

PROJECTIONS = ("orthographic", "perspective")
#: How :meth:`Camera.fit` sizes the view: the box's projection in this view, or its bounding sphere.
FRAMINGS = ("box", "sphere")
#: The world orbit frame (right0, up0, back0): eye on +z, +y up (unoriented volumes).
WORLD_FRAME = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: The patient orbit frame in RAS+ world: eye anterior (+y), superior (+z) up, patient's left (-x) right.
PATIENT_FRAME = ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
#: Named views as seen by an observer at that side of the patient: (azimuth, elevation) in
#: PATIENT_FRAME.  anterior: eye +y, up +z; posterior: eye -y, up +z; left: eye -x, up +z
#: (anterior on the image left); right: eye +x, up +z; superior: eye +z, up +y (anterior);
#: inferior: eye -z, up +y.
VIEWS = {"anterior": (0.0, 0.0), "posterior": (180.0, 0.0), "left": (90.0, 0.0),
         "right": (-90.0, 0.0), "superior": (180.0, 90.0), "inferior": (0.0, -90.0)}
_FIT_FIELDS = {"width", "height", "azimuth", "elevation", "roll", "projection", "fov", "frame"}


def view_angles(view) -> tuple:
    """``(azimuth, elevation)`` of a named view in :data:`PATIENT_FRAME` (see :data:`VIEWS`)."""
    if view not in VIEWS:
        raise InputError(f"view {view!r} is unknown; use one of {', '.join(VIEWS)}")
    return VIEWS[view]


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
    frame : 3 tuples of 3 float
        The orbit frame ``(right0, up0, back0)``: orthonormal, right-handed
        world directions of image right, image up and the eye at
        ``azimuth = elevation = roll = 0``.  :data:`WORLD_FRAME` (default) or
        :data:`PATIENT_FRAME` (named views of oriented volumes).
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
    frame: tuple = WORLD_FRAME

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
        object.__setattr__(self, "frame", _frame(self.frame))

    # -- construction helpers -------------------------------------------------
    @classmethod
    def fit(cls, box, *, view=None, zoom=1.0, margin=1.05, framing="box", azimuths=(), target=None,
            **fields):
        """A camera aimed at a box that frames it with a small margin.

        Parameters
        ----------
        box : Volume or (3,) float
            A :class:`~slicer.model.volume.Volume` (its extent, placed by its
            ``box_to_world``) or an extent ``(ex, ey, ez)``: an axis-aligned box
            centred on ``target`` (default the origin).
        view : str, optional
            A named view (:data:`VIEWS`): the camera gets :data:`PATIENT_FRAME`
            and the view's angles, to which ``azimuth``/``elevation`` are added.
            Default: ``"anterior"`` for an oriented Volume, else the ``frame``
            given (default :data:`WORLD_FRAME`) with the angles as given.
        zoom : float
            Magnification relative to the fitted view.
        margin : float
            Framing ``"box"``: the image's half-size over the projected box's
            half-size along the binding image axis (1.05: the box spans 95 %).
            ``"sphere"``: the bounding sphere's radius over the shorter half-side.
        framing : {"box", "sphere"}
            ``"box"``: fit the 8 projected box corners in this view (and in
            every azimuth of ``azimuths``); ``"sphere"``: fit the bounding
            sphere, a framing that holds for every view.
        azimuths : sequence of float
            More azimuths (like ``azimuth``: added to the view's) the box framing
            must hold for: a turntable's frames keep one framing (:meth:`turntable`).
        target : (3,) float, optional
            The orbit centre; default the box centre.
        **fields
            The other camera fields (``width``, ``height``, ``azimuth``,
            ``elevation``, ``roll``, ``projection``, ``fov``, ``frame``);
            ``distance`` and ``view_height`` are chosen here.
        """
        extent, box_to_world = _box(box, target)
        bad = set(fields) - _FIT_FIELDS
        if bad:
            raise InputError(f"Camera.fit got unknown option(s) {', '.join(sorted(bad))}; it takes "
                             "width, height, azimuth, elevation, roll, projection, fov, frame, view, "
                             "zoom, margin, framing, azimuths, target")
        _positive(zoom, "zoom"), _positive(margin, "margin")
        if framing not in FRAMINGS:
            raise InputError(f"framing {framing!r} is unknown; use one of {', '.join(FRAMINGS)}")
        if view is None and getattr(box, "oriented", False) and "frame" not in fields:
            view = "anterior"
        fields, offset = _view_fields(view, fields)
        centre = box_to_world[:3, 3] if target is None else target
        base = cls(**fields, target=centre)
        corners = _corners(extent, box_to_world)
        radius = max(float(np.max(np.linalg.norm(corners - base.target, axis=1))), 1e-12)
        if framing == "sphere":
            return _sphere_fit(base, radius, margin / zoom)
        cams = [base] + [base.replace(azimuth=float(a) + offset) for a in azimuths]
        if base.projection == "perspective":
            return replace(base, distance=max(_perspective_distance(c, corners, margin / zoom)
                                              for c in cams))
        half = max(_orthographic_half_height(c, corners, margin / zoom) for c in cams)
        return replace(base, distance=3.0 * radius + 1.0, view_height=2.0 * max(half, 1e-12))

    @classmethod
    def turntable(cls, box, frames, **options):
        """``frames`` cameras a full turn of azimuth apart, all with one box framing.

        ``options`` are :meth:`fit`'s; frame ``k`` has azimuth ``azimuth + 360 k / frames``
        (about the orbit frame's up axis: superior for named views), and the framing holds
        for every frame, so nothing is clipped over the turn.
        """
        if int(frames) != frames or frames < 1:
            raise InputError(f"frames must be a whole number >= 1, got {frames!r}")
        start = float(options.pop("azimuth", 0.0))
        steps = [start + 360.0 * k / frames for k in range(int(frames))]
        first = cls.fit(box, azimuth=start, azimuths=steps[1:], **options)
        return [first.replace(azimuth=first.azimuth + s - start) for s in steps]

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
        if self.frame != WORLD_FRAME:     # frame rows are world vectors: v_world = F^T v_frame
            f = np.array(self.frame)
            right, up, back = right @ f, up @ f, back @ f
        return right, up, back

    @property
    def orbit_axis(self) -> np.ndarray:
        """The world axis azimuth turns about (``frame[1]``: +y, or superior for named views)."""
        return np.array(self.frame[1])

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


def _frame(value):
    """An orbit frame as 3 tuples of 3 floats: orthonormal rows, right-handed."""
    try:
        f = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        f = np.zeros(0)
    if f.shape != (3, 3) or not np.all(np.isfinite(f)) or \
            not np.allclose(f @ f.T, np.eye(3), rtol=0, atol=1e-6) or np.linalg.det(f) < 0:
        raise InputError(f"frame must be 3 orthonormal world vectors (right0, up0, back0) with "
                         f"right0 x up0 = back0, got {value!r}; use WORLD_FRAME or PATIENT_FRAME")
    return tuple(tuple(float(v) for v in row) for row in f)


def _positive(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")


def _box(box, target):
    """``(extent, box_to_world)`` of a Volume, or of a bare extent centred on ``target`` (or the origin)."""
    if hasattr(box, "box_to_world") and hasattr(box, "extent"):
        return np.asarray(box.extent, dtype=np.float64), np.asarray(box.box_to_world, dtype=np.float64)
    try:
        extent = np.asarray(box, dtype=np.float64)
    except (TypeError, ValueError):
        extent = np.zeros(0)
    if extent.shape != (3,) or not np.all(np.isfinite(extent)) or np.any(extent < 0):
        raise InputError(f"extent must be 3 finite non-negative lengths (or a Volume), got {box!r}")
    m = np.eye(4)
    if target is not None:
        m[:3, 3] = _point(target, "target")
    return extent, m


def _view_fields(view, fields):
    """Camera fields with a named view's frame and angles; and the azimuth offset it adds."""
    if view is None:
        return dict(fields), 0.0
    if "frame" in fields:
        raise InputError("give either view or frame to Camera.fit, not both")
    az, el = view_angles(view)
    out = dict(fields, frame=PATIENT_FRAME)
    out["azimuth"] = az + float(fields.get("azimuth", 0.0))
    out["elevation"] = el + float(fields.get("elevation", 0.0))
    return out, az


def _corners(extent, box_to_world):
    """The 8 world corners of the box ``[-extent/2, extent/2]`` placed by ``box_to_world``, (8, 3)."""
    half = 0.5 * np.asarray(extent, dtype=np.float64)
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=np.float64)
    return (signs * half) @ box_to_world[:3, :3].T + box_to_world[:3, 3]


def _sphere_fit(base, radius, scale):
    """The bounding sphere (``radius`` about the target) fills the shorter side, times ``scale``."""
    aspect = min(1.0, base.width / base.height)
    half = radius * scale
    if base.projection == "perspective":
        half_tan = math.tan(math.radians(base.fov) / 2)
        # The sphere must fit the narrower half-angle.
        return replace(base, distance=half / math.sin(math.atan(half_tan * aspect)))
    return replace(base, distance=3.0 * radius + 1.0, view_height=2.0 * half / aspect)


def _orthographic_half_height(camera, corners, scale):
    """Half the view height that puts the farthest projected corner at NDC ``1 / scale``."""
    right, up, _ = camera.basis()
    q = corners - np.asarray(camera.target)
    return scale * max(float(np.max(np.abs(q @ up))), float(np.max(np.abs(q @ right))) / camera.aspect)


def _perspective_distance(camera, corners, scale):
    """The eye distance that puts the farthest projected corner at NDC ``1 / scale``.

    A corner ``q`` (from the target) lies at depth ``d - q.back``; it projects within NDC
    ``1/scale`` when ``d >= q.back + scale |q.right| / (t aspect)`` and likewise for up.
    """
    right, up, back = camera.basis()
    q = corners - np.asarray(camera.target)
    t = math.tan(math.radians(camera.fov) / 2)
    need = q @ back + scale * np.maximum(np.abs(q @ right) / (t * camera.aspect), np.abs(q @ up) / t)
    return max(float(np.max(need)), 1e-12)
