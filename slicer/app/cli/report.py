"""What the ``slicer`` commands print: the report of a frame, notes and numbers formatted alike.

:func:`report` writes one short block on stderr after a render, a turntable or a movie: the
volume, the range and the voxels outside it, the method, the slices, the table, shading and
clipping, the times and the output.  ``slicer info`` and the refusals of
:mod:`slicer.app.cli.scene` format their numbers and boxes with the same helpers.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

__all__ = ["fmt", "report", "args_name", "note_lines", "outside_note", "world_box", "world_bounds"]


def fmt(value):
    """A number (6 significant digits) or a tuple of them, as the report writes them."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(fmt(v) for v in value) + ")"
    return str(value)


def report(volume, tf, options, info, *, timings, output, out=None):
    """One short block on stderr: what was rendered and how, for the user to check and quote."""
    out = sys.stderr if out is None else out
    nx, ny, nz = volume.shape_xyz
    lines = [f"volume   {volume.name or args_name(volume)}: {nx}x{ny}x{nz} {volume.data.dtype}, "
             f"spacing {fmt(tuple(volume.spacing))}, extent {fmt(tuple(volume.extent))} "
             f"world units"]
    lines += note_lines(volume)
    if info.get("level") is not None:          # the level drawn: its own voxels are counted
        volume = _level_line(lines, volume.levels[info["level"]], info["level"], options)
    lo, hi = info.get("scalar_range") or (float("nan"), float("nan"))
    outside, warning = outside_note(volume, tf if info.get("method") else None, lo, hi,
                                    density=bool(info.get("density")))
    source = ("--window/--level" if options.get("window_level")
              else info.get("scalar_range_source", "?"))
    lines.append(f"range    [{lo:.6g}, {hi:.6g}] from {source}; {outside}")
    if warning:
        lines.append(f"warning  {warning}")
    lines.append(_method_line(tf, options, info))
    axis = f", stack axis {info['stack_axis']}" if info.get("stack_axis") else ""
    lines.append(f"slices   {info.get('slices')} slabs, spacing {fmt(info.get('slab_spacing'))} "
                 f"world units, longest slab {fmt(info.get('max_slab_length'))}{axis}"
                 + (f", {info['slabs_per_fragment']} per fragment"
                    if info.get("slabs_per_fragment", 1) > 1 else ""))
    table = info.get("table")
    if table:
        lo_len, hi_len = table.get("length_range", (float("nan"),) * 2)
        what = (f"baked {table.get('method')}" if table.get("source") == "baked"
                else f"from {options.get('table_path') or 'file'}")
        bake = (f", baked in {table['bake_ms']:.0f} ms"
                if "bake_ms" in table and table.get("source") == "baked" else "")
        if "back_bake_ms" in table:
            bake += f", back-weighted table {table['back_bake_ms']:.0f} ms"
        lines.append(f"table    {what}, {table.get('size')}x{table.get('size')} x "
                     f"{table.get('lengths')} lengths {lo_len:.4g}..{hi_len:.4g} world units{bake}")
        if table.get("size_rule"):
            lines.append(f"         size {table['size_rule']}")
    extras = _shading_extras(info)
    if extras:
        lines.append("shading  " + "; ".join(extras))
    if options.get("clipping") is not None:
        lines.append("clipping " + _describe_clipping(options["clipping"]))
    gpu = info.get("gpu_time_ms")
    times = [f"{k} {v:.3f} s" for k, v in timings.items()]
    if gpu is not None:
        times.append(f"gpu {gpu:.1f} ms")
    lines.append("time     " + ", ".join(times))
    lines.append(f"wrote    {output}")
    print("\n".join(lines), file=out)


def _shading_extras(info):
    """The report's "shading" items: lighting, jitter, filter, node split, density."""
    extras = []
    if info.get("lighting"):
        li = info["lighting"]
        extras.append(f"Blinn-Phong ka {li['ambient']:g} kd {li['diffuse']:g} ks {li['specular']:g} "
                      f"shininess {li['shininess']:g}, light {li['light']} "
                      f"(world {fmt(li['light_world'])})")
    if info.get("jitter") is not None:
        extras.append(f"jitter seed {info['jitter']}")
    if info.get("filter", "linear") != "linear":
        extras.append(f"{info['filter']} B-spline reconstruction")
    if info.get("texel_exact"):
        extras.append("trilinear filtering in the shader (texel-exact)")
    if info.get("split") == "nodes":
        extras.append("slabs split at node planes")
    if info.get("density"):
        extras.append("density model")
    steps = (info.get("bricks") or {}).get("steps")
    if steps:
        extras.append("adaptive spacing, bricks per slab multiple "
                      + ", ".join(f"m={m}: {n}" for m, n in steps.items()))
    return extras


def _method_line(tf, options, info):
    if info.get("method"):
        return (f"method   {info['method']}, {info.get('slicing')} slicing, "
                f"{info.get('compositing')} compositing, {_tf_name(tf, options)}")
    if info.get("iso"):
        return (f"method   iso surfaces at {', '.join(f'{v:.6g}' for v in info['iso'])} "
                f"(data units), {info.get('slicing')} slicing")
    return (f"method   {info.get('compositing')} of the normalised scalar (no TF), "
            f"{info.get('slicing')} slicing")


def _level_line(lines, volume, level, options):
    """Add the report's level line for the pyramid level drawn; return that level's volume."""
    nx, ny, nz = volume.shape_xyz
    lines.append(f"level    {level} of levels 0..{len(volume.metadata.get('levels', ())) - 1} "
                 f"({nx}x{ny}x{nz}, spacing {fmt(tuple(volume.spacing))}; "
                 f"{'forced' if options.get('level') is not None else 'level of detail'})")
    return volume


def _tf_name(tf, options):
    """The TF a frame used, for the report: the table's own when a table classified it."""
    table = options.get("table")
    if table is not None:
        meta = table.metadata
        baked = meta.get("tf_name") or meta.get("tf_source") or "not recorded"
        return f"TF {baked} (baked into the table)"
    return f"TF {tf.name or tf.source or '?'}"


def _describe_clipping(clipping):
    parts = []
    if clipping.crop is not None:
        parts.append(f"crop {fmt(clipping.crop)} ({clipping.crop_units} units)")
    parts += [f"keep {fmt(p[:3])} . p >= {p[3]:.6g} (world)" for p in clipping.planes]
    return "; ".join(parts)


def args_name(volume):
    """The name of a volume that has none: its file's."""
    return Path(str(getattr(volume, "source", "") or "volume")).name


def note_lines(volume):
    """What the reader did that the user should know (a resampled tilt, a missing spacing, ...)."""
    return [f"note     {n}" for n in volume.notes]


def outside_note(volume, tf, lo, hi, *, density=False):
    """Range-line text and an optional warning for voxels outside ``[lo, hi]``.

    Values beyond an end are drawn with the TF's value at that end; where that end
    is transparent (air below a CT preset's domain) nothing is drawn, which is
    normal and not counted.  Without a TF (mip/minip/xray) both ends count.
    """
    below, above = volume.fractions_outside(lo, hi)     # chunk by chunk for a lazy volume
    if tf is None:
        return f"{100 * (below + above):.3g}% of voxels outside (clamped to the ends)", None
    ext = tf.evaluate(tf.domain)[1]
    if density:
        ext = ext * np.array([0.0, 1.0])     # the density model scales extinction by t = 0..1
    sides = [(frac, side, end, tau) for frac, side, end, tau in
             ((below, "below", lo, ext[0]), (above, "above", hi, ext[1])) if frac > 0 and tau > 0]
    shown = sum(frac for frac, *_ in sides)
    text = f"{100 * shown:.3g}% of voxels outside at a non-transparent end"
    if not sides:
        return text, None
    what = "; ".join(f"{100 * frac:.3g}% {side} {end:.6g} (drawn with extinction {tau:.3g} per world "
                     f"unit)" for frac, side, end, tau in sides)
    return text, (f"{what}: clamped to the TF's end value; widen the range (--range LO HI) or use a "
                  f"TF whose domain covers the data")


def world_box(volume):
    """The world bounds of the volume's box, "(x, y, z) to (x, y, z)"."""
    lo, hi = world_bounds(volume)
    return f"{fmt(tuple(lo))} to {fmt(tuple(hi))}"


def world_bounds(volume):
    """Axis-aligned world bounds of the box's 8 corners (first to last node)."""
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    m = volume.box_to_world
    corners = (signs * volume.box_max) @ m[:3, :3].T + m[:3, 3]
    return corners.min(axis=0), corners.max(axis=0)
