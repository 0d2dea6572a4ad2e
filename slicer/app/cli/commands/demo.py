"""``slicer demo``: Riemann sum and pre-integrated compositing side by side (:mod:`slicer.app.demo`)."""
from __future__ import annotations

import sys
import time

from slicer.app.cli.output import check_output
from slicer.app.cli.types import COUNT
from slicer.app.demo import save_demo

__all__ = ["add_parser", "run"]


def add_parser(sub, formatter):
    """Add ``demo`` to the subcommands ``sub``."""
    p = sub.add_parser("demo", help="Riemann vs pre-integrated, side by side (needs no input)",
                       formatter_class=formatter,
                       description="Render the built-in Marschner-Lobb volume with the 'spikes' "
                                   "preset twice at the same slice count, Riemann sum and "
                                   "pre-integrated, and write one labelled image.")
    p.add_argument("-o", "--output", default="demo.png", metavar="PATH",
                   help="output PNG (default: demo.png)")
    p.add_argument("--size", type=COUNT, default=320, metavar="S",
                   help="size of each panel in pixels (default: 320)")
    p.add_argument("--slices", type=COUNT, default=None, metavar="N",
                   help="slices for both methods (default: one per voxel)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")


def run(args):
    """Render and write the demo picture; returns the exit status."""
    check_output(args.output, args.force, (".png",), "the demo")
    t0 = time.perf_counter()
    info = save_demo(args.output, size=args.size, slices=args.slices, force=args.force)
    dt = time.perf_counter() - t0
    print(f"demo     {info['volume']} with TF {info['tf']}, {info['slices']} slices each, "
          f"{info['size']}x{info['size']} px panels\n"
          f"panels   {' | '.join(info['labels'])}\n"
          f"time     {dt:.2f} s\n"
          f"wrote    {args.output}", file=sys.stderr)
    return 0
