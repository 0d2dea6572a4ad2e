"""Movies: MP4 (H.264 through imageio-ffmpeg) and keyframed camera paths.

MP4 frames are written at exactly the rendered size: H.264 in yuv420p needs even
widths and heights, so an odd size is refused (never silently rescaled to a
multiple of 16, imageio-ffmpeg's default: ``macro_block_size=1`` here).

A camera path is a small JSON file::

    {"fps": 24, "frames": 48, "interpolation": "smooth",
     "keyframes": [{"t": 0, "azimuth": 0, "elevation": 10, "zoom": 1.0},
                   {"t": 1, "azimuth": 180, "elevation": 30, "zoom": 1.6},
                   {"t": 2, "azimuth": 360, "elevation": 10, "zoom": 1.0}]}

``t`` is any increasing time (frames are spread evenly from the first to the
last key, both included); the fields ``azimuth``, ``elevation``, ``roll``
(degrees) and ``zoom`` (:meth:`slicer.model.camera.Camera.fit`) are interpolated
``"linear"`` or ``"smooth"`` (Catmull-Rom through the keys); a field missing
from a key keeps the previous key's value (default 0, zoom 1).  Angles are
taken as written (0 -> 360 turns once).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preint.atomic import atomic_path
from preint.errors import InputError

from slicer.model.camera import Camera
from slicer.io.image import parse_color, to_display

__all__ = ["save_mp4", "CameraPath", "load_camera_path", "INTERPOLATIONS", "PATH_FIELDS"]

INTERPOLATIONS = ("linear", "smooth")
#: Interpolated camera fields and their defaults.
PATH_FIELDS = {"azimuth": 0.0, "elevation": 0.0, "roll": 0.0, "zoom": 1.0}


def save_mp4(path, frames, *, fps=12.0, background=(0.0, 0.0, 0.0), force=False, quality=8):
    """Write premultiplied linear RGBA frames as an H.264 MP4 at exactly their size.

    Parameters
    ----------
    path : str or Path
        Ends in ``.mp4``; written atomically.
    frames : sequence of (H, W, 4) float ndarray
        All one size, H and W even.
    fps : float
    background : sequence of 3 float
        Composited behind every frame (MP4 has no alpha).
    quality : float
        imageio-ffmpeg's quality, 0..10 (10 best).

    Returns
    -------
    pathlib.Path
    """
    try:
        import imageio_ffmpeg  # deferred: optional extra (movie), needed only for MP4
    except ImportError:
        raise InputError("MP4 output needs imageio-ffmpeg; install it with `pip install "
                         "preint-slicer[movie]`, or write a .gif or .png (APNG)") from None
    if background is None:
        raise InputError("an MP4 has no transparency; give a background colour (not 'none')")
    background = parse_color(background)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number of frames per second, got {fps!r}")
    frames = list(frames)
    if not frames:
        raise InputError("a movie needs at least one frame")
    height, width = np.shape(frames[0])[:2]
    if width % 2 or height % 2:
        raise InputError(f"an MP4 (H.264, yuv420p) needs an even width and height, but the frames "
                         f"are {width}x{height}; choose an even --size (e.g. "
                         f"{width + width % 2} {height + height % 2}) or write a .gif or .png")
    # named: ffmpeg is another process and cannot open our /proc/self/fd temporary.
    with atomic_path(path, force=force, named=True) as tmp:
        writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=float(fps), quality=quality,
                                             codec="libx264", macro_block_size=1,
                                             output_params=["-f", "mp4"])
        writer.send(None)
        try:
            for index, frame in enumerate(frames):
                if np.shape(frame)[:2] != (height, width):
                    raise InputError(f"frame {index} is {np.shape(frame)[1]}x{np.shape(frame)[0]} but "
                                     f"frame 0 is {width}x{height}; render every frame at one size")
                writer.send(np.ascontiguousarray(to_display(frame, background=background)[..., :3]))
        finally:
            writer.close()
    return Path(path)


@dataclass(frozen=True)
class CameraPath:
    """Keyframes of camera fields (see the module docstring)."""

    times: np.ndarray
    values: dict
    frames: int
    fps: float
    interpolation: str = "smooth"

    def sample(self):
        """``{field: (frames,) float64}`` at the frame times (first and last key included)."""
        t = np.linspace(self.times[0], self.times[-1], self.frames)
        return {name: _interpolate(self.times, v, t, self.interpolation) for name, v in self.values.items()}

    def cameras(self, volume, *, view=None, **camera):
        """One :class:`slicer.model.camera.Camera` per frame (``Camera.fit`` to ``volume``;
        ``view``: the named view the angles start from; ``camera``: width, height,
        projection, fov).  Sphere framing: the scale stays put along the path, so
        only the keyframes' zoom changes it."""
        fields = self.sample()
        return [Camera.fit(volume, view=view, framing="sphere", zoom=float(fields["zoom"][k]),
                           azimuth=float(fields["azimuth"][k]), elevation=float(fields["elevation"][k]),
                           roll=float(fields["roll"][k]), **camera)
                for k in range(self.frames)]


def _interpolate(times, values, t, how):
    if how == "linear" or len(times) < 3:
        return np.interp(t, times, values)
    # Catmull-Rom (non-uniform times: finite-difference tangents), per key interval.
    slopes = np.gradient(values, times)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = times[k + 1] - times[k]
    s = (t - times[k]) / h
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    return h00 * values[k] + h10 * h * slopes[k] + h01 * values[k + 1] + h11 * h * slopes[k + 1]


def load_camera_path(path, *, frames=None, fps=None):
    """Read a camera-path JSON file; ``frames``/``fps`` override the file's."""
    where = f"camera path {str(path)!r}"
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{where} cannot be read ({exc.strerror or exc}); check the path") from None
    except ValueError as exc:
        raise InputError(f"{where} is not valid JSON ({exc}); fix the file") from None
    keys = doc.get("keyframes") if isinstance(doc, dict) else None
    if not isinstance(keys, list) or len(keys) < 2 or not all(isinstance(k, dict) for k in keys):
        raise InputError(f"{where} needs a \"keyframes\" list of at least 2 objects with \"t\"")
    how = doc.get("interpolation", "smooth")
    if how not in INTERPOLATIONS:
        raise InputError(f"{where} interpolation {how!r} is unknown; use \"linear\" or \"smooth\"")
    times = np.array([_number(k.get("t"), where, "t") for k in keys])
    if np.any(np.diff(times) <= 0):
        raise InputError(f"{where} keyframe times \"t\" must increase strictly")
    values = {}
    for name, default in PATH_FIELDS.items():
        column, last = [], default
        for key in keys:
            last = _number(key.get(name, last), where, name)
            column.append(last)
        values[name] = np.array(column)
    if np.any(values["zoom"] <= 0):
        raise InputError(f"{where} zoom must be > 0 in every keyframe")
    frames = frames if frames is not None else doc.get("frames", 36)
    fps = fps if fps is not None else doc.get("fps", 12.0)
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise InputError(f"{where} frames must be a whole number >= 2, got {frames!r}")
    fps = _number(fps, where, "fps")
    if fps <= 0:
        raise InputError(f"{where} fps must be > 0, got {fps!r}")
    return CameraPath(times, values, frames, fps, how)


def _number(value, where, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where} field {name!r} must be a finite number, got {value!r}")
    return float(value)
