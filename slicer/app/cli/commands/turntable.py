"""``slicer turntable``: frames a full turn about the orbit axis, one framing for all of them."""
from __future__ import annotations

from slicer.app.cli import scene
from slicer.app.cli.animation import animate
from slicer.app.cli.options import UNITS_EPILOG, add_output_options, add_render_options, add_volume_options
from slicer.app.cli.types import COUNT, POSITIVE, WHOLE

__all__ = ["add_parser", "run"]


def add_parser(sub, formatter):
    """Add ``turntable`` to the subcommands ``sub``."""
    p = sub.add_parser("turntable", help="an animation orbiting the volume (.gif, APNG .png or .mp4)",
                       formatter_class=formatter, epilog=UNITS_EPILOG,
                       description="Render frames at azimuths from --azimuth through a full turn "
                                   "(360 degrees, last frame excluded so the loop is seamless) "
                                   "about the orbit axis: superior for oriented volumes or a "
                                   "--view, else world +y.  One framing holds for every frame.")
    add_volume_options(p)
    add_render_options(p, tf_required=False)
    add_output_options(p, bit_depth=False)
    p.add_argument("--frames", type=COUNT, default=36, help="number of frames (default: 36)")
    p.add_argument("--fps", type=POSITIVE, default=12.0,
                   help="frames per second (default: 12)")
    p.add_argument("--loop", type=WHOLE, default=0, help="repeats, 0 = forever (default: 0)")


def run(args):
    """Render and write the turntable; returns the exit status."""
    return animate(args, "turntable", lambda args, volume: (scene.turntable_cameras(args, volume), args.fps))
