"""``slicer view``: the interactive window (:mod:`slicer.app.viewer`), with or without panels."""
from __future__ import annotations

import argparse
import sys

from preint.errors import InputError
from preint.tfio import load_tf

from slicer.app.cli import scene
from slicer.app.cli.options import UNITS_EPILOG, add_render_options, add_volume_options
from slicer.app.cli.output import check_output, parse_background
from slicer.app.cli.report import note_lines
from slicer.app.cli.types import COUNT
from slicer.app.demo import demo_scene
from slicer.app.viewer import run_viewer

__all__ = ["add_parser", "run", "VIEW_KEYS"]

VIEW_KEYS = """
viewer controls:
  drag: orbit   wheel: zoom   2/3: 2D/3D slicing   p/r: pre-integrated/Riemann
  c: cycle compositing   +/-: more/fewer slices   l: lighting   j: jitter
  i: isosurfaces on/off   ,/.: move the iso values down/up (1% of the data range)
  k: clip plane facing you through the centre   [/]: move it nearer/farther
  s: screenshot   q/Esc: quit   (zoom in far enough to fly into the volume)
"""


def add_parser(sub, formatter):
    """Add ``view`` to the subcommands ``sub``."""
    p = sub.add_parser("view", help="interactive window (needs the 'view' extra: glfw)",
                       formatter_class=formatter, epilog=UNITS_EPILOG + VIEW_KEYS,
                       description="Open a window; drag to orbit, scroll to zoom.")
    add_volume_options(p, required=False)
    p.add_argument("--demo", action="store_true", help="view the built-in demo volume and preset")
    add_render_options(p, tf_required=False)
    p.add_argument("--background", nargs="+", default=["0", "0", "0"], metavar="R G B|#rrggbb",
                   help="colour behind the volume (default: black)")
    p.add_argument("--frames", type=COUNT, default=None, metavar="N",
                   help="draw N frames and exit (for scripts and tests)")
    p.add_argument("--script", default=None, metavar="EVENTS",
                   help="events to play before drawing, ';'-separated: 'drag DX DY', 'wheel N', "
                        "'key K', and for the panels 'mouse X Y', 'down [0|1]', 'up [0|1]', 'undo' "
                        "(e.g. \"drag 40 0; key 2; key p\")")
    p.add_argument("--screenshot", default=None, metavar="PATH",
                   help="PNG written by the 's' key, and after the last of --frames")
    p.add_argument("--force", action="store_true", help="overwrite an existing screenshot")
    p.add_argument("--panels", action=argparse.BooleanOptionalAction, default=None,
                   help="Dear ImGui panels: TF editor over the histogram, options, readout "
                        "(default: on when imgui-bundle is installed, the 'view' extra)")


def run(args):
    """Open the window on VOLUME (or the demo) and run it; returns the exit status."""
    if args.demo and args.volume:
        raise InputError("give either VOLUME or --demo, not both")
    if not args.demo and not args.volume:
        raise InputError("slicer view needs a VOLUME file or --demo")
    if args.screenshot:
        check_output(args.screenshot, args.force, (".png",), "--screenshot")
    background = parse_background(args.background)
    if background is None:
        raise InputError("the viewer needs an opaque --background colour, not 'none'")
    classification, sampling = scene.render_options(args)
    if args.demo:
        volume, tf = demo_scene()
        if args.tf:
            tf = load_tf(args.tf)
    else:
        if not args.tf:
            raise InputError("slicer view VOLUME needs --tf TF|PRESET")
        volume, tf = scene.load_volume(args), load_tf(args.tf)
        scene.check_clipping_keeps(sampling.clipping, volume)
        for line in note_lines(volume):        # what the reader did, before the window opens
            print(line, file=sys.stderr)
    classification = scene.with_tf(classification, tf, args.table)
    camera = scene.camera(args, volume)
    return run_viewer(volume, classification, sampling, camera=camera, background=background,
                      zoom=args.zoom, frames=args.frames, script=args.script, screenshot=args.screenshot,
                      force=args.force, panels=_panels(args.panels))


def _panels(choice):
    """--panels: True/False as given; None: on when imgui-bundle imports."""
    if choice is not None:
        return choice
    try:
        import imgui_bundle  # noqa: F401  # deferred: the view extra, optional
    except ImportError:
        return False
    return True
