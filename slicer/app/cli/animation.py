"""The frames of ``slicer turntable`` and ``slicer movie``: rendered one by one, then saved.

Both commands check their output, load the scene, render a frame per camera (with a progress
bar on stderr) and write a GIF, an APNG or an MP4; they differ only in their cameras.
"""
from __future__ import annotations

import sys
import time

from preint.errors import InputError

from slicer.app.cli import scene
from slicer.app.cli.output import check_output, parse_background
from slicer.app.cli.report import report
from slicer.io import image
from slicer.io.movie import save_mp4

__all__ = ["MOVIE_SUFFIXES", "animate"]


MOVIE_SUFFIXES = (".gif", ".png", ".apng", ".mp4")


def animate(args, what, cameras_for):
    """``slicer turntable`` and ``slicer movie``: check, load, render each camera's frame, save, report.

    ``cameras_for(args, volume) -> (cameras, fps)``.
    """
    from slicer.engine.renderer import Renderer  # deferred: loads moderngl and Numba

    check_output(args.output, args.force, MOVIE_SUFFIXES, f"a {what}")
    image.check_animation_timing(12.0 if args.fps is None else args.fps, args.loop, fps_name="--fps",
                                 loop_name="--loop")
    background = parse_background(args.background)
    if background is None and args.output.lower().endswith((".gif", ".mp4")):
        raise InputError("--background none needs an APNG (.png): GIF and MP4 cannot store "
                         "partial transparency")
    t0 = time.perf_counter()
    volume, tf, classification, sampling = scene.scene(args)
    cameras, fps = cameras_for(args, volume)
    if fps != args.fps:          # from a camera path's file
        image.check_animation_timing(fps, args.loop, fps_name="the camera path's fps",
                                     loop_name="--loop")
    _check_movie_size(args.output, cameras[0])
    t1 = time.perf_counter()
    frames, bar = [], _progress(len(cameras), what)
    try:
        with Renderer() as renderer:
            for camera in cameras:
                frame = renderer.render(volume, camera, classification, sampling)
                frames.append(frame.image)
                bar.update(1)
    finally:
        bar.close()
    t2 = time.perf_counter()
    _save_movie(args.output, frames, fps=fps, loop=args.loop, background=background, force=args.force)
    t3 = time.perf_counter()
    out = f"{args.output} ({len(frames)} frames {cameras[0].width}x{cameras[0].height} at {fps:g} fps)"
    report(volume, tf, {"table_path": args.table, "table": classification.table,
                        "window_level": scene.window_level(args), "clipping": sampling.clipping,
                        "level": sampling.level},
           frame.info, output=out,
           timings={"load": t1 - t0, "render": t2 - t1, "per frame": (t2 - t1) / len(frames),
                    "save": t3 - t2})
    return 0


def _check_movie_size(output, camera):
    if output.lower().endswith(".mp4") and (camera.width % 2 or camera.height % 2):
        raise InputError(f"an MP4 (H.264, yuv420p) needs an even width and height, not "
                         f"{camera.width}x{camera.height}; give an even --size (frames are never "
                         "rescaled) or write a .gif or .png")


def _save_movie(output, frames, *, fps, loop, background, force):
    if output.lower().endswith(".mp4"):
        return save_mp4(output, frames, fps=fps, background=background, force=force)
    return image.save_animation(output, frames, fps=fps, loop=loop, background=background, force=force)


def _progress(total, desc):
    """tqdm when installed (the 'bench' extra), else a plain counter on stderr."""
    try:
        from tqdm import tqdm  # deferred: the bench extra, optional
    except ImportError:
        tqdm = None
    if tqdm is not None:
        return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, leave=False)

    class Counter:
        def __init__(self):
            self.n = 0

        def update(self, k=1):
            self.n += k
            print(f"\r{desc}: {self.n}/{total}", end="", file=sys.stderr, flush=True)

        def close(self):
            print(file=sys.stderr)

    return Counter()
