"""``slicer info``: a volume (and a TF) described, or without VOLUME the OpenGL driver.

Describing a volume loads neither moderngl nor Numba (tests/test_layers.py checks).
"""
from __future__ import annotations

import numbers

from preint.tfio import load_tf

from slicer.app.cli import scene
from slicer.app.cli.options import UNITS_EPILOG, add_volume_options
from slicer.app.cli.report import args_name, fmt, note_lines, outside_note, world_bounds

__all__ = ["add_parser", "run"]


def add_parser(sub, formatter):
    """Add ``info`` to the subcommands ``sub``."""
    p = sub.add_parser("info", help="describe a volume (and TF), or the OpenGL driver",
                       formatter_class=formatter, epilog=UNITS_EPILOG,
                       description="Without VOLUME: the OpenGL context slicer would use.")
    add_volume_options(p, required=False)
    p.add_argument("--tf", metavar="TF|PRESET", help="also describe a transfer function")


def run(args):
    """Print the description on stdout; returns the exit status."""
    if args.volume is None:
        return _describe_gl()
    volume = scene.load_volume(args)
    nx, ny, nz = volume.shape_xyz
    # A pyramid's range is read from its coarsest level (chunk by chunk), not the finest.
    lo, hi = volume.levels[-1].data_range
    of = f" (of level {len(volume.levels) - 1}, the coarsest)" if len(volume.levels) > 1 else ""
    print(f"volume   {volume.name or args_name(volume)} ({volume.source})\n"
          f"shape    {nx} x {ny} x {nz} (x y z) {volume.data.dtype}, "
          f"{volume.data.nbytes / 2**20:.3g} MiB{', lazy' if volume.lazy else ''}\n"
          + "".join(f"level {k}  {'x'.join(map(str, v.shape_xyz))}, spacing {fmt(tuple(v.spacing))}\n"
                    for k, v in enumerate(volume.levels) if len(volume.levels) > 1) +
          f"spacing  {fmt(tuple(volume.spacing))} world units\n"
          f"extent   {fmt(tuple(volume.extent))} (box {fmt(tuple(volume.box_min))} to "
          f"{fmt(tuple(volume.box_max))})\n"
          f"range    [{lo:.6g}, {hi:.6g}]{of}")
    block = _block_line(volume.metadata)
    if block:
        print(block)
    for line in note_lines(volume):
        print(line)
    print(_orientation_lines(volume))
    if args.tf:
        _describe_tf(volume, load_tf(args.tf))
    return 0


def _describe_gl():
    """The OpenGL context's version and texture limits."""
    # deferred: loads moderngl, which `slicer info VOLUME` never needs
    from slicer.gl.context import context_info, create_context

    ctx = create_context()
    try:
        info = context_info(ctx)
    finally:
        ctx.release()
    print(f"OpenGL   {info['version']} ({info['renderer']}, {info['vendor']})\n"
          f"limits   3D texture {info['max_3d_texture_size']}, "
          f"2D texture {info['max_texture_size']}, "
          f"array layers {info['max_array_texture_layers']}")
    return 0


def _describe_tf(volume, tf):
    """The TF's points, domain (resolved on this volume) and the voxels outside it."""
    tlo, thi = tf.domain
    (rlo, rhi), _ = volume.resolve_range(None, tf.domain, domain_units=tf.domain_units)
    outside, warning = outside_note(volume, tf, rlo, rhi)
    units = (f" percentiles = [{rlo:.6g}, {rhi:.6g}] of this volume"
             if tf.domain_units == "percentile" else "")
    print(f"tf       {tf.name or tf.source}: {len(tf)} points, domain [{tlo:.6g}, {thi:.6g}]{units}, "
          f"max extinction {float(tf.extinction.max()):.6g} per world unit; {outside}")
    if warning:
        print(f"warning  {warning}")


def _orientation_lines(volume):
    """``slicer info``'s orientation: axis codes, oblique or not, voxel -> world, centre, extent."""
    def row(r):
        return "[" + " ".join(f"{v + 0.0:11.6g}" for v in r) + "]"     # + 0.0: no "-0"

    if not volume.oriented:
        head = ("orient   none (no affine): the box is centred on the origin, axes along world "
                "x y z; named views take them as R A S")
    else:
        head = (f"orient   {volume.axis_codes} (voxel axes i j k point {', '.join(_axis_words(volume))}), "
                f"{'oblique' if volume.oblique else 'not oblique'}; world = patient RAS+ mm")
    lo, hi = world_bounds(volume)
    matrix = "\n".join(("voxel->world " if k == 0 else " " * 13) + row(r) for k, r in enumerate(volume.affine))
    return (f"{head}\n{matrix}\n"
            f"centre   {fmt(tuple(volume.center))} world\n"
            f"world    {fmt(tuple(lo))} to {fmt(tuple(hi))} (box extent {fmt(tuple(hi - lo))})")


def _block_line(meta):
    """``block    time 2 of 5 (TriggerTime 350), channel 0 of 2``, or "" for a file of one block."""
    parts = []
    for option in ("time", "channel"):
        if option in meta and f"{option}_count" in meta:
            value = meta.get(option + "_value")
            value = f"{value:g}" if isinstance(value, numbers.Real) else repr(value)
            key = f" ({meta[option + '_key']} {value})" if option + "_key" in meta else ""
            parts.append(f"{option} {meta[option]} of {meta[option + '_count']}{key}")
    return "block    " + ", ".join(parts) if parts else ""


def _axis_words(volume):
    """The directions (right, anterior, ...) the voxel axes i, j, k point to."""
    words = {"R": "right", "L": "left", "A": "anterior", "P": "posterior", "S": "superior",
             "I": "inferior"}
    return [words[c] for c in volume.axis_codes]
