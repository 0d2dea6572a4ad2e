"""``slicer render``: one view of a volume, written as a PNG or a float32 ``.npy``.

The frame is drawn here (one :class:`~slicer.engine.renderer.Renderer`) or on a Dask cluster
(``--scheduler``/``--workers``, :mod:`slicer.engine.distributed`); a PNG may carry a colour bar
and orientation letters (:mod:`slicer.io.annotate`).
"""
from __future__ import annotations

import sys
import time

from preint.errors import InputError

from slicer.app.cli import scene
from slicer.app.cli.options import UNITS_EPILOG, add_output_options, add_render_options, add_volume_options
from slicer.app.cli.output import check_output, parse_background
from slicer.app.cli.report import fmt, report
from slicer.app.cli.types import COUNT
from slicer.io import image
from slicer.io.annotate import COLORBAR_HEIGHT, burn_colorbar, burn_letters
from slicer.engine import distributed as sd

__all__ = ["add_parser", "run"]


def add_parser(sub, formatter):
    """Add ``render`` to the subcommands ``sub``."""
    p = sub.add_parser("render", help="render one image (.png or .npy)", formatter_class=formatter,
                       epilog=UNITS_EPILOG,
                       description="Render one view of a volume.  The output format follows the "
                                   "suffix: .png (sRGB, composited over --background) or .npy "
                                   "(float32 premultiplied linear RGBA, row 0 at the top).")
    add_volume_options(p)
    add_render_options(p, tf_required=False)
    add_output_options(p)
    _add_annotation_options(p)
    _add_distributed_options(p)


def run(args):
    """Check, load, render, save and report; returns the exit status."""
    check_output(args.output, args.force, image.STILL_SUFFIXES, "a render")
    _check_annotations(args)
    background = parse_background(args.background)
    t0 = time.perf_counter()
    volume, tf, classification, sampling = scene.scene(args)
    camera = scene.camera(args, volume)
    t1 = time.perf_counter()
    frame = _render_frame(args, volume, camera, classification, sampling)
    rgba, info = frame.image, frame.info
    t2 = time.perf_counter()
    _save_render(args, rgba, background, camera, classification, info)
    t3 = time.perf_counter()
    what = (f"{args.output} ({camera.width}x{camera.height}, "
            + ("float32 premultiplied RGBA" if args.output.lower().endswith(".npy")
               else f"{args.bit_depth}-bit sRGB, background "
                    f"{'none (RGBA)' if background is None else fmt(background)}") + ")")
    report(volume, tf, {"table_path": args.table, "table": classification.table,
                        "window_level": scene.window_level(args), "clipping": sampling.clipping,
                        "level": sampling.level}, info,
           output=what,
           timings={"load": t1 - t0, "render": t2 - t1, "save": t3 - t2})
    return 0


def _add_annotation_options(p):
    g = p.add_argument_group("annotations (8-bit .png only, burned into the picture)")
    g.add_argument("--colorbar", action="store_true",
                   help="the TF's colour and colour x opacity (unit distance 1) along the bottom, "
                        "with the scalar range's ends")
    g.add_argument("--letters", action="store_true",
                   help="orientation letters (R/L/A/P/S/I, RAS+ world) at the edges")


def _add_distributed_options(p):
    d = p.add_argument_group("distributed rendering on Dask (docs/distributed.md; the "
                             "'distributed' extra)")
    d.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="render on the Dask cluster of this scheduler (tcp://host:8786), one "
                        "block of bricks per task, composited here")
    d.add_argument("--workers", type=COUNT, default=None, metavar="N",
                   help="start a local cluster of N worker processes (one thread each) instead")
    d.add_argument("--blocks", type=COUNT, nargs=3, default=None, metavar=("BX", "BY", "BZ"),
                   help="blocks along x, y, z (default 2 1 1); with --scheduler or --workers")


def _check_annotations(args):
    if (args.colorbar or args.letters) and (not args.output.lower().endswith(".png")
                                            or args.bit_depth != 8):
        raise InputError("--colorbar and --letters are burned into 8-bit pictures: write a .png "
                         "with --bit-depth 8")


def _render_frame(args, volume, camera, classification, sampling):
    """The frame: here (one Renderer), or on Dask with ``--scheduler``/``--workers``."""
    if args.scheduler is None and args.workers is None:
        if args.blocks is not None:
            raise InputError("--blocks needs --scheduler ADDRESS or --workers N; add one or drop --blocks")
        from slicer.engine.renderer import Renderer  # deferred: loads moderngl and Numba

        with Renderer() as renderer:
            return renderer.render(volume, camera, classification, sampling)
    if args.scheduler is not None and args.workers is not None:
        raise InputError("give --scheduler ADDRESS or --workers N, not both")
    source = volume
    if not args.volume.startswith(scene.SYNTHETIC_PREFIX):
        # Each worker opens the file itself, with the same reader options.
        options = {"shape": tuple(args.shape) if args.shape else None, "dtype": args.dtype,
                   "spacing": tuple(args.spacing) if args.spacing else None,
                   "endian": args.endian, "series": args.series}
        source = sd.volume_file(args.volume, **{k: v for k, v in options.items() if v is not None})
    blocks = tuple(args.blocks) if args.blocks else sd.DEFAULT_BLOCKS
    if args.scheduler is not None:
        frame = sd.render(source, camera, classification, sampling, client=args.scheduler,
                          blocks=blocks)
    else:
        frame = _local_cluster_frame(args.workers, (source, camera, classification, sampling), blocks)
    d = frame.info.distributed
    print(f"distributed: {len(d.tasks)} blocks on {len({t['pid'] for t in d.tasks})} worker(s), frame "
          f"{d.frame_ms:.0f} ms, compositing {d.composite_ms:.1f} ms", file=sys.stderr)
    return frame


def _local_cluster_frame(workers, parts, blocks):
    try:
        import distributed  # deferred: the distributed extra
    except ImportError:
        raise InputError("--workers needs dask.distributed; install the extra: "
                         "pip install 'preint-slicer[distributed]'") from None
    with sd.local_cluster(workers) as cluster, distributed.Client(cluster) as client:
        return sd.render(*parts, client=client, blocks=blocks)


def _save_render(args, rgba, background, camera, classification, info):
    """Write the render; with --colorbar/--letters through display pixels (8-bit PNG)."""
    if not (args.colorbar or args.letters):
        return image.save_image(args.output, rgba, background=background, bit_depth=args.bit_depth,
                                force=args.force)
    pixels = image.to_display(rgba, background=background)
    bar = args.colorbar and classification.tf is not None
    if bar:
        pixels = burn_colorbar(pixels, classification.tf, scalar_range=info.scalar_range)
    if args.letters:
        pixels = burn_letters(pixels, camera, bottom_margin=COLORBAR_HEIGHT + 12 if bar else 0)
    return image.save_png_pixels(args.output, pixels, force=args.force)
