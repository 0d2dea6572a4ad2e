"""``slicer movie``: the frames of a keyframed camera path (:mod:`slicer.io.movie`), or a turntable."""
from __future__ import annotations

from slicer.app.cli import scene
from slicer.app.cli.animation import animate
from slicer.app.cli.options import UNITS_EPILOG, add_output_options, add_render_options, add_volume_options
from slicer.app.cli.types import COUNT, POSITIVE, WHOLE

__all__ = ["add_parser", "run", "MOVIE_EPILOG"]

MOVIE_EPILOG = """
camera path JSON (slicer.io.movie):
  {"fps": 24, "frames": 48, "interpolation": "smooth",
   "keyframes": [{"t": 0, "azimuth": 0, "elevation": 10, "zoom": 1},
                 {"t": 1, "azimuth": 180, "elevation": 30, "zoom": 1.6}]}
  fields azimuth, elevation, roll (degrees), zoom; interpolation linear or smooth
"""


def add_parser(sub, formatter):
    """Add ``movie`` to the subcommands ``sub``."""
    p = sub.add_parser("movie", help="a movie along a keyframed camera path (.mp4, .gif or APNG .png)",
                       formatter_class=formatter, epilog=UNITS_EPILOG + MOVIE_EPILOG,
                       description="Render the frames of a camera path (JSON keyframes, see below; "
                                   "without --path: a turntable) and write them as a movie.  MP4 "
                                   "frames keep exactly the --size given (even numbers).")
    add_volume_options(p)
    add_render_options(p, tf_required=False)
    add_output_options(p, bit_depth=False)
    p.add_argument("--path", default=None, metavar="JSON", help="camera path keyframes (see below)")
    p.add_argument("--frames", type=COUNT, default=None,
                   help="number of frames (default: the path's, or 36 for a turntable)")
    p.add_argument("--fps", type=POSITIVE, default=None,
                   help="frames per second (default: the path's, or 12)")
    p.add_argument("--loop", type=WHOLE, default=0, help="GIF/APNG repeats, 0 = forever (default: 0)")


def run(args):
    """Render and write the movie; returns the exit status."""
    return animate(args, "movie", scene.movie_cameras)
