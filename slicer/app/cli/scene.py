"""Parsed ``slicer`` arguments made into a scene: the one place where options become objects.

The volume (a file through :func:`slicer.io.readers.load_volume`, or ``synthetic:NAME``), the
TF and the classification (table, scalar range, lighting, isosurfaces), the sampling (clipping
included) and the cameras.  Every refusal is an :class:`preint.errors.InputError` that names
the command-line options, not the API's.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from preint.errors import InputError
from preint.tfio import load_tf

from slicer.app.cli.options import DEFAULT_CLASSIFICATION, DEFAULT_SAMPLING
from slicer.app.cli.report import fmt, world_box
from slicer.app.cli.types import REAL
from slicer.io import readers, synthetic
from slicer.io.movie import load_camera_path
from slicer.model.camera import Camera
from slicer.model.compositing import MODES, spoken
from slicer.model.lighting import Lighting, parse_light
from slicer.model.options import Clipping, Isosurfaces, check_table
from slicer.model.volume import Volume
from slicer.planning.clipping import removes_all

__all__ = ["SYNTHETIC_PREFIX", "load_volume", "tf_for", "load_table", "with_tf", "render_options",
           "window_level", "scalar_range", "lighting", "isosurfaces", "clipping",
           "check_clipping_keeps", "camera_fields", "camera", "turntable_cameras", "movie_cameras"]

SYNTHETIC_PREFIX = "synthetic:"


def load_volume(args):
    """The volume named on the command line (a file or ``synthetic:NAME``)."""
    spec = args.volume
    if spec.startswith(SYNTHETIC_PREFIX):
        name = spec[len(SYNTHETIC_PREFIX):]
        makers = {"marschner_lobb": synthetic.marschner_lobb, "phantom": synthetic.phantom,
                  "ct_head": synthetic.ct_head}
        if name not in makers:
            raise InputError(f"unknown synthetic volume {spec!r}; use one of "
                             f"{', '.join(SYNTHETIC_PREFIX + k for k in makers)}")
        if args.shape or args.dtype or args.endian:
            raise InputError(f"--shape, --dtype and --endian are for raw files, not {spec!r}; "
                             f"drop them")
        given = [f"--{k}" for k in ("series", "channel", "time") if getattr(args, k, None) is not None]
        if given:
            one = len(given) == 1
            raise InputError(f"{', '.join(given)} {'selects' if one else 'select'} data inside a "
                             f"DICOM folder or Zarr store; the synthetic volume {spec!r} has one "
                             f"series, channel and time point; drop {'it' if one else 'them'}")
        volume = makers[name]()
        if args.spacing:
            volume = Volume(volume.data, spacing=tuple(args.spacing), name=volume.name,
                            source=volume.source, affine=volume.affine if volume.oriented else None,
                            metadata=volume.metadata)
        return volume
    zarr = {k: getattr(args, k, None) for k in ("channel", "time")}
    return readers.load_volume(spec, shape=tuple(args.shape) if args.shape else None, dtype=args.dtype,
                               spacing=tuple(args.spacing) if args.spacing else None,
                               endian=args.endian, series=args.series,
                               **{k: v for k, v in zarr.items() if v is not None})


def tf_for(args):
    """The --tf transfer function; None for mip/minip/xray without --tf (they need none)."""
    if args.tf:
        return load_tf(args.tf)
    if MODES[args.compositing].classifies and not getattr(args, "table", None):
        raise InputError(f"--compositing {args.compositing} needs --tf TF|PRESET (a file or a preset "
                         f"such as ct-bone); {_grey_modes()} need none")
    return None


def _grey_modes():
    """``mip, minip and xray``: the modes showing the normalised scalar as grey (their rows)."""
    return spoken(m.name for m in MODES.values() if m.grey)


def load_table(path):
    """A baked :class:`preint.table.PreintTable` from ``path``."""
    from preint.table import PreintTable  # deferred: loads the Numba kernels

    if not Path(path).is_file():
        raise InputError(f"table file {path!r} does not exist; bake one with 'preint bake' or "
                         f"drop --table")
    return PreintTable.load(path)


def with_tf(classification, tf, table_path):
    """The classification with the loaded TF and, from ``table_path``, the table."""
    table = None
    if table_path:
        table = load_table(table_path)
        check_table(table, tf, where=f"table file {table_path!r}")
    return replace(classification, tf=tf, table=table)


def render_options(args):
    """``(Classification, Sampling)`` from the command line (the TF and table are set after loading)."""
    sampling = replace(DEFAULT_SAMPLING, method=args.method, slicing=args.slicing,
                       compositing=args.compositing, slices=args.slices,
                       rate=DEFAULT_SAMPLING.rate if args.rate is None else args.rate,
                       jitter=args.jitter, seed=args.seed, split=args.split,
                       clipping=clipping(args), skip_empty=args.skip_empty,
                       bricks=DEFAULT_SAMPLING.bricks if args.bricks is None else args.bricks,
                       termination=args.termination, filter=args.filter,
                       level=getattr(args, "pyramid_level", None),
                       adaptive=getattr(args, "adaptive", None),
                       adaptive_max=getattr(args, "adaptive_max", DEFAULT_SAMPLING.adaptive_max),
                       texel_exact=getattr(args, "texel_exact", False),
                       slabs_per_fragment=getattr(args, "slabs_per_fragment",
                                                  DEFAULT_SAMPLING.slabs_per_fragment))
    classification = replace(DEFAULT_CLASSIFICATION, table_size=args.table_size,
                             table_method=args.table_method,
                             scalar_range=window_level(args) or scalar_range(args.scalar_range),
                             length_samples=args.length_samples, lighting=lighting(args),
                             density=args.density, iso=isosurfaces(args))
    return classification, sampling


def scene(args):
    """``(volume, tf, classification, sampling)`` of a rendering command: options checked
    before the volume is read, the TF (or table) joined to the classification after."""
    classification, sampling = render_options(args)
    tf = tf_for(args)
    volume = load_volume(args)
    check_clipping_keeps(sampling.clipping, volume)
    return volume, tf, with_tf(classification, tf, args.table), sampling


def window_level(args):
    """``(level - window/2, level + window/2)`` from --window/--level, or None when not given."""
    if args.window is None and args.level is None:
        return None
    if args.window is None or args.level is None:
        raise InputError("--window and --level go together; give both (e.g. --window 80 --level 40)")
    if not MODES[args.compositing].grey:
        raise InputError(f"--window/--level set the grey scale of {_grey_modes()}, not "
                         f"--compositing {args.compositing}; use --range LO HI to stretch a TF")
    if args.scalar_range is not None:
        raise InputError("--window/--level and --range both set the scalar range; give one of them")
    return (args.level - 0.5 * args.window, args.level + 0.5 * args.window)


def scalar_range(values):
    """--range: None, "data", or ``(lo, hi)`` of two numbers with finite ``lo < hi``."""
    if values is None:
        return None
    if len(values) == 1 and values[0].lower() == "data":
        return "data"
    if len(values) != 2:
        raise InputError(f"--range takes two numbers LO HI or the word 'data', got "
                         f"{' '.join(values)!r}")
    try:
        lo, hi = (REAL.parse(v) for v in values)
    except ValueError:
        raise InputError(f"--range {' '.join(values)!r} is not two numbers; write e.g. "
                         f"--range 0 255 or --range data") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"--range {lo:g} {hi:g} needs finite LO < HI; swap or widen them")
    return (lo, hi)


def lighting(args):
    """The :class:`slicer.model.lighting.Lighting` of --shading and its options, or None."""
    light = parse_light(args.light)      # checked even without --shading: a typo is an error
    if not args.shading and MODES[args.compositing].lighting != "always":    # surfaces: always shaded
        return None
    return Lighting(ambient=args.ambient, diffuse=args.diffuse, specular=args.specular,
                    shininess=args.shininess, light=light)


def isosurfaces(args):
    """The :class:`slicer.model.options.Isosurfaces` of --iso/--iso-color/--iso-opacity, or None."""
    given = [name for name in ("iso", "iso_color", "iso_opacity") if getattr(args, name, None)]
    if not MODES[args.compositing].iso:
        if given:
            raise InputError(f"--{given[0].replace('_', '-')} draws surfaces only with --compositing "
                             f"iso, not {args.compositing}; add --compositing iso or drop it")
        return None
    if not args.iso:
        raise InputError("--compositing iso needs at least one --iso V (an iso value in the data's "
                         "units, e.g. --iso 300 for bone in a CT)")
    opacity = args.iso_opacity
    return Isosurfaces(values=args.iso, colors=args.iso_color,
                       opacities=opacity[0] if opacity and len(opacity) == 1 else opacity)


def clipping(args):
    """The :class:`slicer.model.options.Clipping` of --crop/--crop-units/--clip, or None."""
    crop, planes = getattr(args, "crop", None), getattr(args, "clip", None) or []
    if crop is None and not planes:
        return None
    try:
        return Clipping(crop=crop, crop_units=args.crop_units, planes=planes)
    except InputError as err:       # name the command-line options, not the API's
        text = str(err).replace("crop=", "--crop ").replace("planes[", "--clip[")
        raise InputError(text.replace("planes has", "--clip is given")) from None


def check_clipping_keeps(clipping, volume):
    """Refuse a --crop bound or --clip plane that cuts away the whole volume (an empty image)."""
    cut = removes_all(clipping, volume)
    if cut is None:
        return
    kind, i = cut
    if kind == "plane":
        raise InputError(f"--clip {fmt(tuple(clipping.planes[i]))} keeps nothing of volume "
                         f"{volume.name!r} (world {world_box(volume)}); flip the normal or move D")
    axis, name = "xyz"[i // 2], ("X0", "X1", "Y0", "Y1", "Z0", "Z1")[i]
    if clipping.crop_units == "voxel":
        where = f"voxel {axis} runs 0 .. {volume.shape_xyz[i // 2] - 1}"
    else:
        where = f"world {world_box(volume)}"
    raise InputError(f"--crop {name}={clipping.crop[i]:g} ({clipping.crop_units} units) leaves "
                     f"nothing of volume {volume.name!r} ({where}); give bounds inside the volume")


def camera_fields(args):
    """The :meth:`slicer.model.camera.Camera.fit` options of the camera group."""
    width, height = args.size
    return dict(width=width, height=height, view=args.view, azimuth=args.azimuth,
                elevation=args.elevation, roll=args.roll, projection=args.projection,
                fov=args.fov, zoom=args.zoom)


def camera(args, volume):
    """One render's camera: the named view (anterior for oriented volumes), box framing."""
    return Camera.fit(volume, **camera_fields(args))


def turntable_cameras(args, volume):
    """``--frames`` cameras a turn about the orbit axis apart, one framing for all of them."""
    return Camera.turntable(volume, args.frames, **camera_fields(args))


def movie_cameras(args, volume):
    """The movie's cameras and fps: along ``--path``, or a turntable from ``--azimuth``."""
    if args.path is None:
        return Camera.turntable(volume, args.frames or 36, **camera_fields(args)), args.fps or 12.0
    path = load_camera_path(args.path, frames=args.frames, fps=args.fps)
    base = camera(args, volume)
    return path.cameras(volume, view=args.view, width=base.width, height=base.height,
                        projection=base.projection, fov=base.fov), path.fps
