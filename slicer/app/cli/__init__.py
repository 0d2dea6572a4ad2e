"""The ``slicer`` command line: render, turntable, demo, view and info.

Every subcommand validates its options before any rendering starts and checks that the output
may be written (:func:`preint.atomic.check_writable`), so bad input costs nothing and never
leaves a half-written file.  Bad input (:class:`preint.errors.InputError`) and a missing OpenGL
driver (``slicer.gl.context.ContextError``) print one sentence on stderr and exit with status 2.
Heavy modules (Numba kernels, moderngl) are imported inside the commands that use them, so that
``--help`` and ``slicer info VOLUME`` load neither.
"""
from __future__ import annotations

import argparse
import math
import numbers
import re
import signal
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from preint.atomic import check_writable
from preint.errors import InputError, ignore_sigint, interrupted, stdout_closed, watch_sigint
from preint.tfio import load_tf

from slicer.app.demo import demo_scene, save_demo
from slicer.app.viewer import run_viewer
from slicer.io import image, synthetic
from slicer.io.annotate import COLORBAR_HEIGHT, burn_colorbar, burn_letters
from slicer.io.movie import load_camera_path, save_mp4
from slicer.io.readers import load_volume
from slicer.model.camera import PROJECTIONS, VIEWS, Camera
from slicer.model.lighting import Lighting, parse_light
from slicer.model.options import (COMPOSITING, CROP_UNITS, MAX_CLIP_PLANES, METHODS, SLICINGS, SPLITS, FILTERS,
                                  TABLE_METHODS, Classification, Clipping, Isosurfaces, Sampling,
                                  check_table)
from slicer.model.volume import Volume
from slicer.plan.clipping import removes_all
from slicer.render import distributed as sd

__all__ = ["build_parser", "main"]

_SAMPLING, _CLASSIFICATION = Sampling(), Classification()
SYNTHETIC_PREFIX = "synthetic:"

UNITS_EPILOG = """\
units and conventions:
  Lengths (spacing, slab spacing, table lengths) are world units: the units of
  the volume's voxel spacing (e.g. mm).  Extinction is per world unit.  Angles
  are degrees.  World = patient RAS+ mm for oriented volumes (an affine):
  they sit where it puts them, the camera aimed at their centre, and the
  named --view (default anterior: face on, superior up, the patient's left
  on the image right) sets the start; azimuth then turns the eye about the
  superior axis, elevation lifts it towards superior.  Unoriented volumes:
  box centred on the origin; at azimuth = elevation = 0 the eye is on +z
  looking down -z with world +y up; azimuth turns the eye about +y towards
  +x, elevation lifts it towards +y.  Roll turns the image counter-
  clockwise.  Shapes are written X Y Z.  Colours are linear RGB;
  --background also takes #rrggbb (an sRGB display colour).  PNGs are
  sRGB-encoded.
"""


# -- argument types -----------------------------------------------------------------------------
def _pack_arg(text):
    """--slabs-per-fragment: a whole number >= 1 or "auto"."""
    return "auto" if text == "auto" else _positive_int(text)


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def _positive_float(text):
    value = _finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _nonnegative_float(text):
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number >= 0")
    return value


def _finite_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return value


def _table_size(text):
    return text if text == "auto" else _samples(text)


def _length_samples(text):
    """--length-samples: a whole number >= 2 or "auto"."""
    return text if text == "auto" else _samples(text)


def _samples(text):
    value = _positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 2 (samples of the TF)")
    return value


def _fov(text):
    value = _finite_float(text)
    if not 0 < value < 180:
        raise argparse.ArgumentTypeError(f"{text!r} must be in (0, 180) degrees")
    return value


# -- parser ---------------------------------------------------------------------------------------
def _add_volume_options(p, *, required=True):
    nargs = None if required else "?"
    p.add_argument("volume", metavar="VOLUME", nargs=nargs,
                   help="volume file (.npy, .raw, .nii/.nii.gz, .mgz, .nrrd, ...) or a built-in "
                        "synthetic volume: synthetic:marschner_lobb, synthetic:phantom, "
                        "synthetic:ct_head (a head CT in HU)")
    g = p.add_argument_group("raw volume options")
    g.add_argument("--shape", nargs=3, type=_positive_int, metavar=("X", "Y", "Z"),
                   help="voxel counts of a raw file, x y z (x fastest in the file)")
    g.add_argument("--dtype", choices=("uint8", "uint16", "int16", "float32"),
                   help="voxel type of a raw file")
    g.add_argument("--spacing", nargs=3, type=_positive_float, metavar=("SX", "SY", "SZ"),
                   help="voxel spacing in world units (e.g. mm); overrides the file's")
    g.add_argument("--endian", choices=("little", "big"), help="byte order of a raw file")
    g.add_argument("--series", metavar="UID",
                   help="DICOM: the SeriesInstanceUID to read from a folder holding several series")
    z = p.add_argument_group("volumes of 4D/5D files and multi-phase series; Zarr / OME-Zarr "
                             "options (docs/volumes.md)")
    z.add_argument("--channel", type=_channel, metavar="C",
                   help="the channel to render (index from 0, or an OME-Zarr label): OME-Zarr, "
                        "NIfTI (5th dimension), MINC (vector_dimension), NRRD (a list/vector "
                        "axis), MetaImage (ElementNumberOfChannels), VTK .vti/.pvti (a point-data "
                        "array, by name or index), DICOM (EchoNumbers); needed when there are "
                        "several")
    z.add_argument("--time", type=int, metavar="T",
                   help="the time point to render (index from 0): OME-Zarr, NIfTI (4th "
                        "dimension: fMRI, diffusion), MGH (frames), MINC (time), NRRD (an axis of "
                        "kind time), MetaImage (NDims 4), DICOM (phases by TemporalPositionIdentifier, "
                        "TriggerTime or AcquisitionNumber); needed when there are several")
    z.add_argument("--pyramid-level", type=int, metavar="K", dest="pyramid_level",
                   help="OME-Zarr: draw pyramid level K (0 finest; default: the level whose "
                        "voxels project to about one pixel)")


def _add_render_options(p, *, tf_required=True):
    g = p.add_argument_group("transfer function and compositing")
    g.add_argument("--tf", required=tf_required, metavar="TF|PRESET",
                   help="transfer-function file or built-in preset name (over/under; mip, minip "
                        "and xray need none)")
    g.add_argument("--table", metavar="TABLE",
                   help="a baked pre-integration table file (its domain is the scalar range)")
    g.add_argument("--method", choices=METHODS, default=_SAMPLING.method,
                   help="preint: pre-integrated slabs; riemann: one TF sample per slice "
                        "(default: %(default)s)")
    g.add_argument("--slicing", choices=SLICINGS, default=_SAMPLING.slicing,
                   help="3d: view-aligned slices of a 3D texture; 2d: object-aligned stacks "
                        "(default: %(default)s)")
    g.add_argument("--compositing", choices=COMPOSITING, default=_SAMPLING.compositing,
                   help="over: back-to-front; under: front-to-back; mip/minip: maximum/minimum "
                        "intensity; xray: attenuation only; iso: shaded surfaces at the --iso "
                        "values (default: %(default)s)")
    s = g.add_mutually_exclusive_group()
    s.add_argument("--slices", type=_positive_int, metavar="N",
                   help="number of slabs across the volume's depth along the view direction "
                        "(3d) or the stack axis (2d)")
    s.add_argument("--rate", type=_positive_float, metavar="R",
                   help="slices per voxel, relative to the smallest spacing (default 1)")
    g.add_argument("--slabs-per-fragment", type=_pack_arg, default=_SAMPLING.slabs_per_fragment,
                   metavar="N|auto",
                   help="slabs each fragment integrates in the shader, 1 to 16: every N-th plane "
                        "is drawn and its fragments walk the N slabs behind it (N + 1 scalar "
                        "fetches instead of 2N, one fragment's fixed cost instead of N), the same "
                        "image to float rounding; measured 1.5-2.3x faster at N = 4 on llvmpipe; "
                        "auto: 4, or 1 with --adaptive or --texel-exact (default: %(default)s)")
    g.add_argument("--table-size", type=_table_size, default=_CLASSIFICATION.table_size, metavar="N|auto",
                   help="TF samples per table axis when the renderer bakes; auto: from the TF's "
                        "narrowest feature (4 samples across it), 256 for smooth TFs up to 1024, "
                        "with fewer lengths (--length-samples auto) where the table would pass 2^23 texels "
                        "(default: %(default)s)")
    g.add_argument("--table-method", choices=TABLE_METHODS, default=_CLASSIFICATION.table_method,
                   help="exact: with self-attenuation; approx: Engel et al. 2001 integral "
                        "functions (default: %(default)s)")
    g.add_argument("--length-samples", type=_length_samples, default=_CLASSIFICATION.length_samples,
                   metavar="N|auto",
                   help="length nodes of the 3D table the renderer bakes, from the frame's "
                        "longest slab down; auto: 32, fewer for an auto-sized table over 2^23 "
                        "texels (default: %(default)s); a number is kept as given")
    g.add_argument("--range", nargs="+", metavar="LO HI|data", dest="scalar_range",
                   help="scalar range the table covers: two numbers in data units, or 'data' "
                        "for the volume's min and max (default: the TF's domain)")
    g.add_argument("--window", type=_positive_float, metavar="W",
                   help="mip/minip/xray grey scale: window width in data units (e.g. HU), with "
                        "--level; the range is level -/+ window/2")
    g.add_argument("--level", type=_finite_float, metavar="L",
                   help="mip/minip/xray grey scale: window centre in data units, with --window")
    _add_split_option(g)
    _add_filter_option(g)
    _add_iso_options(p)
    _add_shading_options(p)
    _add_brick_options(p)
    _add_clip_options(p)
    _add_camera_options(p)


def _add_split_option(g):
    g.add_argument("--split", choices=SPLITS, default=_SAMPLING.split,
                   help="preint and iso: nodes cuts each slab where its ray crosses a node plane "
                        "(exact for the trilinear kinks); none: one linear segment per slab "
                        "(default: %(default)s)")


def _add_filter_option(g):
    g.add_argument("--filter", choices=FILTERS, default=_SAMPLING.filter,
                   help="reconstruction between voxels (3d slicing; docs/filters.md): linear: "
                        "trilinear; cubic: interpolating cubic B-spline (prefiltered float32 "
                        "coefficients, 4 bytes per voxel on the GPU; removes trilinear terracing, "
                        "costs 8 texture fetches per sample); bspline: cubic B-spline of the raw "
                        "data, smoothing without the prefilter (default: %(default)s)")
    g.add_argument("--texel-exact", action="store_true",
                   help="with --filter linear (3d): trilinear filtering in the shader, float32 "
                        "weights, so that streamed bricks and --workers/--scheduler block renders "
                        "equal the one-texture frame bit for bit (1.4-1.6x the frame time on llvmpipe)")


def _add_iso_options(p):
    i = p.add_argument_group("isosurfaces, with --compositing iso (docs/isosurfaces.md)")
    i.add_argument("--iso", type=_finite_float, action="append", metavar="V",
                   help="iso value in the data's units (the raw scalar, e.g. HU for a CT, as "
                        "--range); repeat for several surfaces (at most 8)")
    i.add_argument("--iso-color", type=_rgb, action="append", metavar="R,G,B",
                   help="linear RGB in [0, 1] of each --iso surface, in the same order, or once "
                        "for all (default: ivory, then a palette)")
    i.add_argument("--iso-opacity", type=_finite_float, action="append", metavar="A",
                   help="opacity in [0, 1]: once for all surfaces or once per --iso (default 1: "
                        "the nearest surface covers the rest; below 1 they blend in depth order)")


def _rgb(text):
    try:
        rgb = tuple(float(v) for v in text.split(","))
    except ValueError:
        rgb = ()
    if len(rgb) != 3 or not all(0.0 <= v <= 1.0 for v in rgb):
        raise argparse.ArgumentTypeError(f"{text!r} is not R,G,B with each in [0, 1] (e.g. 0.9,0.8,0.7)")
    return rgb


def _isosurfaces(args):
    """The :class:`slicer.model.options.Isosurfaces` of --iso/--iso-color/--iso-opacity, or None."""
    given = [name for name in ("iso", "iso_color", "iso_opacity") if getattr(args, name, None)]
    if args.compositing != "iso":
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


def _add_shading_options(p):
    li = p.add_argument_group("shading, jitter and density (docs/lighting.md)")
    li.add_argument("--shading", action=argparse.BooleanOptionalAction, default=False,
                    help="Blinn-Phong shading from gradient normals, over/under (always on "
                         "with --compositing iso, whose surfaces take these options too) "
                         "(default: off)")
    li.add_argument("--ambient", type=_nonnegative_float, default=0.3, metavar="KA",
                    help="ambient coefficient with --shading (default: %(default)s)")
    li.add_argument("--diffuse", type=_nonnegative_float, default=0.7, metavar="KD",
                    help="diffuse coefficient with --shading (default: %(default)s)")
    li.add_argument("--specular", type=_nonnegative_float, default=0.3, metavar="KS",
                    help="white specular coefficient with --shading (default: %(default)s)")
    li.add_argument("--shininess", type=_positive_float, default=32.0, metavar="N",
                    help="specular exponent >= 1 with --shading (default: %(default)s)")
    li.add_argument("--light", default="headlight", metavar="headlight|view:X,Y,Z|world:X,Y,Z",
                    help="direction towards the light: from the camera, or a vector in view "
                         "(right, up, back) or world coordinates (default: %(default)s)")
    li.add_argument("--jitter", action="store_true",
                    help="stochastic jittering of the slice positions per pixel (trades slice "
                         "rings for noise)")
    li.add_argument("--seed", type=int, default=_SAMPLING.seed, metavar="N",
                    help="seed of the jitter noise (default: %(default)s)")
    li.add_argument("--density", action="store_true",
                    help="density model: extinction times the normalised scalar")


def _add_brick_options(p):
    b = p.add_argument_group("bricks, skipping and early termination (docs/bricks.md)")
    b.add_argument("--bricks", type=int, default=None, metavar="CELLS",
                   help="draw the volume as bricks of CELLS cells per edge (3d slicing; "
                        "default: unbricked)")
    b.add_argument("--no-skip-empty", dest="skip_empty", action="store_false",
                   help="with --bricks, draw bricks that cannot change the image too")
    b.add_argument("--termination", action="store_true",
                   help="early ray termination (over/under): stop where opacity >= 1 - 1/512")
    b.add_argument("--adaptive", type=_finite_float, default=None, metavar="TOL",
                   help="with --bricks, adaptive per-brick slab spacing: each brick draws every m-th "
                        "plane (m a power of two up to --adaptive-max) whose error bound stays under "
                        "TOL, in optical depth per segment (dimensionless: extinction per world unit "
                        "times world units; e.g. 0.01), over the brick's scalar range (default: "
                        "uniform spacing; docs/bricks.md)")
    b.add_argument("--adaptive-max", type=int, default=_SAMPLING.adaptive_max, metavar="M",
                   help="with --adaptive, the largest slab multiple m, a power of two "
                        "(default: %(default)s)")
def _add_clip_options(p):
    g = p.add_argument_group("crop box and clip planes (docs/conventions.md, 'Clipping')")
    g.add_argument("--crop", nargs=6, type=_finite_float, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
                   help="keep only this box: node indices along the volume's x, y, z axes "
                        "(0 .. n-1, fractions allowed), or world coordinates with --crop-units world")
    g.add_argument("--crop-units", choices=CROP_UNITS, default="voxel",
                   help="units of --crop: 'voxel' (node indices) or 'world' (world/patient "
                        "coordinates, world units, e.g. mm) (default: %(default)s)")
    g.add_argument("--clip", nargs=4, type=_finite_float, action="append", metavar=("NX", "NY", "NZ", "D"),
                   help="keep the part with NX*x + NY*y + NZ*z >= D (world coordinates, world units; "
                        f"the normal points into what stays); repeat for up to {MAX_CLIP_PLANES} planes")


def _clipping(args):
    """The :class:`slicer.model.options.Clipping` of --crop/--crop-units/--clip, or None."""
    crop, planes = getattr(args, "crop", None), getattr(args, "clip", None) or []
    if crop is None and not planes:
        return None
    try:
        return Clipping(crop=crop, crop_units=args.crop_units, planes=planes)
    except InputError as err:       # name the command-line options, not the API's
        text = str(err).replace("crop=", "--crop ").replace("planes[", "--clip[")
        raise InputError(text.replace("planes has", "--clip is given")) from None


def _check_clipping_keeps(clipping, volume):
    """Refuse a --crop bound or --clip plane that cuts away the whole volume (an empty image)."""
    cut = removes_all(clipping, volume)
    if cut is None:
        return
    kind, i = cut
    if kind == "plane":
        raise InputError(f"--clip {_fmt(tuple(clipping.planes[i]))} keeps nothing of volume "
                         f"{volume.name!r} (world {_world_box(volume)}); flip the normal or move D")
    axis, name = "xyz"[i // 2], ("X0", "X1", "Y0", "Y1", "Z0", "Z1")[i]
    if clipping.crop_units == "voxel":
        where = f"voxel {axis} runs 0 .. {volume.shape_xyz[i // 2] - 1}"
    else:
        where = f"world {_world_box(volume)}"
    raise InputError(f"--crop {name}={clipping.crop[i]:g} ({clipping.crop_units} units) leaves "
                     f"nothing of volume {volume.name!r} ({where}); give bounds inside the volume")


def _add_camera_options(p):
    c = p.add_argument_group("camera (docs/conventions.md)")
    c.add_argument("--projection", choices=PROJECTIONS, default="orthographic")
    c.add_argument("--view", choices=tuple(VIEWS), default=None,
                   help="a named view, as seen by an observer at that side of the patient "
                        "(default: anterior for oriented volumes; unoriented volumes keep the "
                        "world camera unless a view is given, their axes taken as R, A, S)")
    c.add_argument("--azimuth", type=_finite_float, default=0.0, metavar="DEG",
                   help="turn the eye about the orbit axis (superior with a view, else world +y), "
                        "degrees (default: 0)")
    c.add_argument("--elevation", type=_finite_float, default=0.0, metavar="DEG",
                   help="lift the eye towards the orbit axis, degrees (default: 0)")
    c.add_argument("--roll", type=_finite_float, default=0.0, metavar="DEG",
                   help="turn the image counter-clockwise, degrees (default: 0)")
    c.add_argument("--zoom", type=_positive_float, default=1.0,
                   help="magnification; 1 fits the volume's projected box with a 5%% margin "
                        "(a turntable: over all its frames; the viewer: the bounding sphere) "
                        "(default: 1)")
    c.add_argument("--fov", type=_fov, default=30.0, metavar="DEG",
                   help="perspective: full vertical field of view, degrees (default: 30)")
    c.add_argument("--size", nargs=2, type=_positive_int, default=(512, 512), metavar=("W", "H"),
                   help="image size in pixels (default: 512 512)")


def _add_output_options(p, *, default=None, bit_depth=True):
    o = p.add_argument_group("output")
    o.add_argument("-o", "--output", required=default is None, default=default, metavar="PATH",
                   help="output file" + (f" (default: {default})" if default else ""))
    o.add_argument("--background", nargs="+", default=["0", "0", "0"], metavar="R G B|#rrggbb",
                   help="colour behind the volume: linear R G B in 0..1, #rrggbb, or 'none' for "
                        "a transparent PNG (default: black)")
    if bit_depth:
        o.add_argument("--bit-depth", type=int, choices=(8, 16), default=8,
                       help="PNG bits per channel (default: %(default)s)")
    o.add_argument("--force", action="store_true", help="overwrite an existing output file")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage block is ``--help``'s job); exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message}; see {self.prog} --help\n")


def build_parser():
    """The ``slicer`` argument parser (subcommands render, turntable, demo, view, info)."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="slicer", formatter_class=fmt, epilog=UNITS_EPILOG,
        description="Render volumes by texture slicing with pre-integrated compositing.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("render", help="render one image (.png or .npy)", formatter_class=fmt,
                       epilog=UNITS_EPILOG,
                       description="Render one view of a volume.  The output format follows the "
                                   "suffix: .png (sRGB, composited over --background) or .npy "
                                   "(float32 premultiplied linear RGBA, row 0 at the top).")
    _add_volume_options(p)
    _add_render_options(p, tf_required=False)
    _add_output_options(p)
    _add_annotation_options(p)
    _add_distributed_options(p)

    p = sub.add_parser("turntable", help="an animation orbiting the volume (.gif, APNG .png or .mp4)",
                       formatter_class=fmt, epilog=UNITS_EPILOG,
                       description="Render frames at azimuths from --azimuth through a full turn "
                                   "(360 degrees, last frame excluded so the loop is seamless) "
                                   "about the orbit axis: superior for oriented volumes or a "
                                   "--view, else world +y.  One framing holds for every frame.")
    _add_volume_options(p)
    _add_render_options(p, tf_required=False)
    _add_output_options(p, bit_depth=False)
    p.add_argument("--frames", type=_positive_int, default=36, help="number of frames (default: 36)")
    p.add_argument("--fps", type=_positive_float, default=12.0,
                   help="frames per second (default: 12)")
    p.add_argument("--loop", type=int, default=0, help="repeats, 0 = forever (default: 0)")
    _add_movie_parser(sub, fmt)

    _add_demo_view_info(sub, fmt)
    for p in (parser, *sub.choices.values()):
        # Accept "-1e3" as a number, as argparse does "-1" and "-1.5" (python >= 3.13 does).
        p._negative_number_matcher = NEGATIVE_NUMBER
    return parser


#: Tokens that are negative numbers, not options: -1, -1.5, -.5, -1e3, -2.5E-4.
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _add_demo_view_info(sub, fmt):
    p = sub.add_parser("demo", help="Riemann vs pre-integrated, side by side (needs no input)",
                       formatter_class=fmt,
                       description="Render the built-in Marschner-Lobb volume with the 'spikes' "
                                   "preset twice at the same slice count, Riemann sum and "
                                   "pre-integrated, and write one labelled image.")
    p.add_argument("-o", "--output", default="demo.png", metavar="PATH",
                   help="output PNG (default: demo.png)")
    p.add_argument("--size", type=_positive_int, default=320, metavar="S",
                   help="size of each panel in pixels (default: 320)")
    p.add_argument("--slices", type=_positive_int, default=None, metavar="N",
                   help="slices for both methods (default: one per voxel)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")

    p = sub.add_parser("view", help="interactive window (needs the 'view' extra: glfw)",
                       formatter_class=fmt, epilog=UNITS_EPILOG + VIEW_KEYS,
                       description="Open a window; drag to orbit, scroll to zoom.")
    _add_volume_options(p, required=False)
    p.add_argument("--demo", action="store_true", help="view the built-in demo volume and preset")
    _add_render_options(p, tf_required=False)
    p.add_argument("--background", nargs="+", default=["0", "0", "0"], metavar="R G B|#rrggbb",
                   help="colour behind the volume (default: black)")
    p.add_argument("--frames", type=_positive_int, default=None, metavar="N",
                   help="draw N frames and exit (for scripts and tests)")
    p.add_argument("--script", default=None, metavar="EVENTS",
                   help="events to play before drawing, ';'-separated: 'drag DX DY', 'wheel N', "
                        "'key K', and for the panels 'mouse X Y', 'down [0|1]', 'up [0|1]', 'undo' "
                        "(e.g. \"drag 40 0; key 2; key p\")")
    p.add_argument("--screenshot", default=None, metavar="PATH",
                   help="PNG written by the 's' key, and after the last of --frames")
    p.add_argument("--force", action="store_true", help="overwrite an existing screenshot")
    _add_panel_option(p)

    p = sub.add_parser("info", help="describe a volume (and TF), or the OpenGL driver",
                       formatter_class=fmt, epilog=UNITS_EPILOG,
                       description="Without VOLUME: the OpenGL context slicer would use.")
    _add_volume_options(p, required=False)
    p.add_argument("--tf", metavar="TF|PRESET", help="also describe a transfer function")


def _add_movie_parser(sub, fmt):
    p = sub.add_parser("movie", help="a movie along a keyframed camera path (.mp4, .gif or APNG .png)",
                       formatter_class=fmt, epilog=UNITS_EPILOG + MOVIE_EPILOG,
                       description="Render the frames of a camera path (JSON keyframes, see below; "
                                   "without --path: a turntable) and write them as a movie.  MP4 "
                                   "frames keep exactly the --size given (even numbers).")
    _add_volume_options(p)
    _add_render_options(p, tf_required=False)
    _add_output_options(p, bit_depth=False)
    p.add_argument("--path", default=None, metavar="JSON", help="camera path keyframes (see below)")
    p.add_argument("--frames", type=_positive_int, default=None,
                   help="number of frames (default: the path's, or 36 for a turntable)")
    p.add_argument("--fps", type=_positive_float, default=None,
                   help="frames per second (default: the path's, or 12)")
    p.add_argument("--loop", type=int, default=0, help="GIF/APNG repeats, 0 = forever (default: 0)")


MOVIE_EPILOG = """
camera path JSON (slicer.io.movie):
  {"fps": 24, "frames": 48, "interpolation": "smooth",
   "keyframes": [{"t": 0, "azimuth": 0, "elevation": 10, "zoom": 1},
                 {"t": 1, "azimuth": 180, "elevation": 30, "zoom": 1.6}]}
  fields azimuth, elevation, roll (degrees), zoom; interpolation linear or smooth
"""


def _add_annotation_options(p):
    g = p.add_argument_group("annotations (8-bit .png only, burned into the picture)")
    g.add_argument("--colorbar", action="store_true",
                   help="the TF's colour and colour x opacity (unit distance 1) along the bottom, "
                        "with the scalar range's ends")
    g.add_argument("--letters", action="store_true",
                   help="orientation letters (R/L/A/P/S/I, RAS+ world) at the edges")


def _check_annotations(args):
    if (args.colorbar or args.letters) and (not args.output.lower().endswith(".png")
                                            or args.bit_depth != 8):
        raise InputError("--colorbar and --letters are burned into 8-bit pictures: write a .png "
                         "with --bit-depth 8")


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


def _add_panel_option(p):
    p.add_argument("--panels", action=argparse.BooleanOptionalAction, default=None,
                   help="Dear ImGui panels: TF editor over the histogram, options, readout "
                        "(default: on when imgui-bundle is installed, the 'view' extra)")


def _panels(choice):
    """--panels: True/False as given; None: on when imgui-bundle imports."""
    if choice is not None:
        return choice
    try:
        import imgui_bundle  # noqa: F401  # deferred: the view extra, optional
    except ImportError:
        return False
    return True


VIEW_KEYS = """
viewer controls:
  drag: orbit   wheel: zoom   2/3: 2D/3D slicing   p/r: pre-integrated/Riemann
  c: cycle compositing   +/-: more/fewer slices   l: lighting   j: jitter
  i: isosurfaces on/off   ,/.: move the iso values down/up (1% of the data range)
  k: clip plane facing you through the centre   [/]: move it nearer/farther
  s: screenshot   q/Esc: quit   (zoom in far enough to fly into the volume)
"""


# -- option conversion (validation at the edge) -------------------------------------------------
def _background(values):
    if len(values) == 1 and values[0].lower() == "none":
        return None
    return image.parse_color(values, name="--background")


def _scalar_range(values):
    if values is None:
        return None
    if len(values) == 1 and values[0].lower() == "data":
        return "data"
    if len(values) != 2:
        raise InputError(f"--range takes two numbers LO HI or the word 'data', got "
                         f"{' '.join(values)!r}")
    try:
        lo, hi = (float(v) for v in values)
    except ValueError:
        raise InputError(f"--range {' '.join(values)!r} is not two numbers; write e.g. "
                         f"--range 0 255 or --range data") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"--range {lo:g} {hi:g} needs finite LO < HI; swap or widen them")
    return (lo, hi)


def _load_volume(args):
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
    return load_volume(spec, shape=tuple(args.shape) if args.shape else None, dtype=args.dtype,
                       spacing=tuple(args.spacing) if args.spacing else None, endian=args.endian,
                       series=args.series, **{k: v for k, v in zarr.items() if v is not None})


def _channel(text):
    """--channel: an index when it is a whole number, else a label."""
    return int(text) if text.strip().lstrip("-").isdigit() else text


def _load_tf(spec):
    return load_tf(spec)


def _window_level(args):
    """``(level - window/2, level + window/2)`` from --window/--level, or None when not given."""
    if args.window is None and args.level is None:
        return None
    if args.window is None or args.level is None:
        raise InputError("--window and --level go together; give both (e.g. --window 80 --level 40)")
    if args.compositing not in ("mip", "minip", "xray"):
        raise InputError(f"--window/--level set the grey scale of mip, minip and xray, not "
                         f"--compositing {args.compositing}; use --range LO HI to stretch a TF")
    if args.scalar_range is not None:
        raise InputError("--window/--level and --range both set the scalar range; give one of them")
    return (args.level - 0.5 * args.window, args.level + 0.5 * args.window)


def _tf_for(args):
    """The --tf transfer function; None for mip/minip/xray without --tf (they need none)."""
    if args.tf:
        return _load_tf(args.tf)
    if args.compositing in ("over", "under") and not getattr(args, "table", None):
        raise InputError(f"--compositing {args.compositing} needs --tf TF|PRESET (a file or a preset "
                         f"such as ct-bone); mip, minip and xray need none")
    return None


def _outside_note(volume, tf, lo, hi, *, density=False):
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


def _load_table(path):
    """A baked :class:`preint.table.PreintTable` from ``path``."""
    from preint.table import PreintTable  # deferred: loads the Numba kernels

    if not Path(path).is_file():
        raise InputError(f"table file {path!r} does not exist; bake one with 'preint bake' or "
                         f"drop --table")
    return PreintTable.load(path)


def _camera_fields(args):
    """The :meth:`slicer.model.camera.Camera.fit` options of the camera group."""
    width, height = args.size
    return dict(width=width, height=height, view=args.view, azimuth=args.azimuth,
                elevation=args.elevation, roll=args.roll, projection=args.projection,
                fov=args.fov, zoom=args.zoom)


def _camera(args, volume):
    """One render's camera: the named view (anterior for oriented volumes), box framing."""
    return Camera.fit(volume, **_camera_fields(args))


def _turntable_cameras(args, volume):
    """``--frames`` cameras a turn about the orbit axis apart, one framing for all of them."""
    return Camera.turntable(volume, args.frames, **_camera_fields(args))


def _render_options(args):
    """``(Classification, Sampling)`` from the command line (the TF and table are set after loading)."""
    sampling = replace(_SAMPLING, method=args.method, slicing=args.slicing,
                       compositing=args.compositing, slices=args.slices,
                       rate=_SAMPLING.rate if args.rate is None else args.rate,
                       jitter=args.jitter, seed=args.seed, split=args.split,
                       clipping=_clipping(args), bricks=args.bricks, skip_empty=args.skip_empty,
                       termination=args.termination, filter=args.filter,
                       level=getattr(args, "pyramid_level", None),
                       adaptive=getattr(args, "adaptive", None),
                       adaptive_max=getattr(args, "adaptive_max", _SAMPLING.adaptive_max),
                       texel_exact=getattr(args, "texel_exact", False),
                       slabs_per_fragment=getattr(args, "slabs_per_fragment", _SAMPLING.slabs_per_fragment))
    classification = replace(_CLASSIFICATION, table_size=args.table_size,
                             table_method=args.table_method,
                             scalar_range=_window_level(args) or _scalar_range(args.scalar_range),
                             length_samples=args.length_samples, lighting=_lighting(args),
                             density=args.density, iso=_isosurfaces(args))
    return classification, sampling


def _with_tf(classification, tf, table_path):
    """The classification with the loaded TF and, from ``table_path``, the table."""
    table = None
    if table_path:
        table = _load_table(table_path)
        check_table(table, tf, where=f"table file {table_path!r}")
    return replace(classification, tf=tf, table=table)


def _lighting(args):
    """The :class:`slicer.model.lighting.Lighting` of --shading and its options, or None."""
    light = parse_light(args.light)      # checked even without --shading: a typo is an error
    if not args.shading and args.compositing != "iso":     # surfaces are always shaded
        return None
    return Lighting(ambient=args.ambient, diffuse=args.diffuse, specular=args.specular,
                    shininess=args.shininess, light=light)


def _fmt(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    return str(value)


def _report(volume, tf, options, info, *, timings, output, out=None):
    """One short block on stderr: what was rendered and how, for the user to check and quote."""
    out = sys.stderr if out is None else out
    nx, ny, nz = volume.shape_xyz
    lines = [f"volume   {volume.name or args_name(volume)}: {nx}x{ny}x{nz} {volume.data.dtype}, "
             f"spacing {_fmt(tuple(volume.spacing))}, extent {_fmt(tuple(volume.extent))} "
             f"world units"]
    lines += _note_lines(volume)
    if info.get("level") is not None:          # the level drawn: its own voxels are counted
        volume = _level_line(lines, volume.levels[info["level"]], info["level"], options)
    lo, hi = info.get("scalar_range") or (float("nan"), float("nan"))
    outside, warning = _outside_note(volume, tf if info.get("method") else None, lo, hi,
                                     density=bool(info.get("density")))
    source = ("--window/--level" if options.get("window_level")
              else info.get("scalar_range_source", "?"))
    lines.append(f"range    [{lo:.6g}, {hi:.6g}] from {source}; {outside}")
    if warning:
        lines.append(f"warning  {warning}")
    lines.append(_method_line(tf, options, info))
    axis = f", stack axis {info['stack_axis']}" if info.get("stack_axis") else ""
    lines.append(f"slices   {info.get('slices')} slabs, spacing {_fmt(info.get('slab_spacing'))} "
                 f"world units, longest slab {_fmt(info.get('max_slab_length'))}{axis}"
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
                      f"(world {_fmt(li['light_world'])})")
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
                 f"({nx}x{ny}x{nz}, spacing {_fmt(tuple(volume.spacing))}; "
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
        parts.append(f"crop {_fmt(clipping.crop)} ({clipping.crop_units} units)")
    parts += [f"keep {_fmt(p[:3])} . p >= {p[3]:.6g} (world)" for p in clipping.planes]
    return "; ".join(parts)


def args_name(volume):
    return Path(str(getattr(volume, "source", "") or "volume")).name


# -- commands ---------------------------------------------------------------------------------------
def _check_output(path, force, suffixes, what):
    """Refuse, before any work, an output that cannot be written (suffix, existence, directory)."""
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        raise InputError(f"output file {path!r} has suffix {suffix or '(none)'!r}; {what} must end "
                         f"in {' or '.join(suffixes)}")
    check_writable(path, force=force)
    _probe_directory(path)


def _probe_directory(path):
    """Create and drop an unnamed file beside ``path``: the directory really takes new files.

    Permission bits do not tell (root, read-only mounts, /proc); a real file does.
    """
    parent = Path(path).parent
    try:
        tempfile.TemporaryFile(dir=parent).close()
    except OSError as exc:
        raise InputError(f"cannot write output file {str(path)!r}: its directory {str(parent)!r} takes "
                         f"no new files ({exc.strerror or type(exc).__name__}); choose another "
                         "directory") from None


def _add_distributed_options(p):
    d = p.add_argument_group("distributed rendering on Dask (docs/distributed.md; the "
                             "'distributed' extra)")
    d.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="render on the Dask cluster of this scheduler (tcp://host:8786), one "
                        "block of bricks per task, composited here")
    d.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="start a local cluster of N worker processes (one thread each) instead")
    d.add_argument("--blocks", type=_positive_int, nargs=3, default=None, metavar=("BX", "BY", "BZ"),
                   help="blocks along x, y, z (default 2 1 1); with --scheduler or --workers")


def _render_frame(args, volume, camera, classification, sampling):
    """The frame: here (one Renderer), or on Dask with ``--scheduler``/``--workers``."""
    if args.scheduler is None and args.workers is None:
        if args.blocks is not None:
            raise InputError("--blocks needs --scheduler ADDRESS or --workers N; add one or drop --blocks")
        from slicer.render.renderer import Renderer  # deferred: loads moderngl and Numba

        with Renderer() as renderer:
            return renderer.render(volume, camera, classification, sampling)
    if args.scheduler is not None and args.workers is not None:
        raise InputError("give --scheduler ADDRESS or --workers N, not both")
    source = volume
    if not args.volume.startswith(SYNTHETIC_PREFIX):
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
        frame = _local_cluster_frame(sd, args.workers, (source, camera, classification, sampling), blocks)
    d = frame.info.distributed
    print(f"distributed: {len(d.tasks)} blocks on {len({t['pid'] for t in d.tasks})} worker(s), frame "
          f"{d.frame_ms:.0f} ms, compositing {d.composite_ms:.1f} ms", file=sys.stderr)
    return frame


def _local_cluster_frame(sd, workers, scene, blocks):
    try:
        import distributed  # deferred: the distributed extra
    except ImportError:
        raise InputError("--workers needs dask.distributed; install the extra: "
                         "pip install 'preint-slicer[distributed]'") from None
    with sd.local_cluster(workers) as cluster, distributed.Client(cluster) as client:
        return sd.render(*scene, client=client, blocks=blocks)


def cmd_render(args):
    _check_output(args.output, args.force, image.STILL_SUFFIXES, "a render")
    _check_annotations(args)
    background = _background(args.background)
    classification, sampling = _render_options(args)
    t0 = time.perf_counter()
    tf = _tf_for(args)
    volume = _load_volume(args)
    _check_clipping_keeps(sampling.clipping, volume)
    classification = _with_tf(classification, tf, args.table)
    camera = _camera(args, volume)
    t1 = time.perf_counter()
    frame = _render_frame(args, volume, camera, classification, sampling)
    rgba, info = frame.image, frame.info
    t2 = time.perf_counter()
    _save_render(args, rgba, background, camera, classification, info)
    t3 = time.perf_counter()
    what = (f"{args.output} ({camera.width}x{camera.height}, "
            + ("float32 premultiplied RGBA" if args.output.lower().endswith(".npy")
               else f"{args.bit_depth}-bit sRGB, background "
                    f"{'none (RGBA)' if background is None else _fmt(background)}") + ")")
    _report(volume, tf, {"table_path": args.table, "table": classification.table,
                         "window_level": _window_level(args), "clipping": sampling.clipping,
                         "level": sampling.level}, info,
            output=what,
            timings={"load": t1 - t0, "render": t2 - t1, "save": t3 - t2})
    return 0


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


def cmd_turntable(args):
    return _animate(args, "turntable", lambda args, volume: (_turntable_cameras(args, volume), args.fps))


def _animate(args, what, cameras_for):
    """``slicer turntable`` and ``slicer movie``: check, load, render each camera's frame, save, report.

    ``cameras_for(args, volume) -> (cameras, fps)``.
    """
    from slicer.render.renderer import Renderer  # deferred: loads moderngl and Numba

    _check_output(args.output, args.force, MOVIE_SUFFIXES, f"a {what}")
    image.check_animation_timing(12.0 if args.fps is None else args.fps, args.loop, fps_name="--fps",
                                 loop_name="--loop")
    background = _background(args.background)
    if background is None and args.output.lower().endswith((".gif", ".mp4")):
        raise InputError("--background none needs an APNG (.png): GIF and MP4 cannot store "
                         "partial transparency")
    classification, sampling = _render_options(args)
    t0 = time.perf_counter()
    tf = _tf_for(args)
    volume = _load_volume(args)
    _check_clipping_keeps(sampling.clipping, volume)
    classification = _with_tf(classification, tf, args.table)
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
    _report(volume, tf, {"table_path": args.table, "table": classification.table,
                         "window_level": _window_level(args), "clipping": sampling.clipping,
                         "level": sampling.level},
            frame.info, output=out,
            timings={"load": t1 - t0, "render": t2 - t1, "per frame": (t2 - t1) / len(frames),
                     "save": t3 - t2})
    return 0


MOVIE_SUFFIXES = (".gif", ".png", ".apng", ".mp4")


def _check_movie_size(output, camera):
    if output.lower().endswith(".mp4") and (camera.width % 2 or camera.height % 2):
        raise InputError(f"an MP4 (H.264, yuv420p) needs an even width and height, not "
                         f"{camera.width}x{camera.height}; give an even --size (frames are never "
                         "rescaled) or write a .gif or .png")


def _save_movie(output, frames, *, fps, loop, background, force):
    if output.lower().endswith(".mp4"):
        return save_mp4(output, frames, fps=fps, background=background, force=force)
    return image.save_animation(output, frames, fps=fps, loop=loop, background=background, force=force)


def _movie_cameras(args, volume):
    """The movie's cameras and fps: along ``--path``, or a turntable from ``--azimuth``."""
    if args.path is None:
        return Camera.turntable(volume, args.frames or 36, **_camera_fields(args)), args.fps or 12.0
    path = load_camera_path(args.path, frames=args.frames, fps=args.fps)
    base = _camera(args, volume)
    return path.cameras(volume, view=args.view, width=base.width, height=base.height,
                        projection=base.projection, fov=base.fov), path.fps


def cmd_movie(args):
    return _animate(args, "movie", _movie_cameras)


def cmd_demo(args):
    _check_output(args.output, args.force, (".png",), "the demo")
    t0 = time.perf_counter()
    info = save_demo(args.output, size=args.size, slices=args.slices, force=args.force)
    dt = time.perf_counter() - t0
    print(f"demo     {info['volume']} with TF {info['tf']}, {info['slices']} slices each, "
          f"{info['size']}x{info['size']} px panels\n"
          f"panels   {' | '.join(info['labels'])}\n"
          f"time     {dt:.2f} s\n"
          f"wrote    {args.output}", file=sys.stderr)
    return 0


def cmd_view(args):
    if args.demo and args.volume:
        raise InputError("give either VOLUME or --demo, not both")
    if not args.demo and not args.volume:
        raise InputError("slicer view needs a VOLUME file or --demo")
    if args.screenshot:
        _check_output(args.screenshot, args.force, (".png",), "--screenshot")
    background = _background(args.background)
    if background is None:
        raise InputError("the viewer needs an opaque --background colour, not 'none'")
    classification, sampling = _render_options(args)
    if args.demo:
        volume, tf = demo_scene()
        if args.tf:
            tf = _load_tf(args.tf)
    else:
        if not args.tf:
            raise InputError("slicer view VOLUME needs --tf TF|PRESET")
        volume, tf = _load_volume(args), _load_tf(args.tf)
        _check_clipping_keeps(sampling.clipping, volume)
        for line in _note_lines(volume):        # what the reader did, before the window opens
            print(line, file=sys.stderr)
    classification = _with_tf(classification, tf, args.table)
    camera = _camera(args, volume)
    return run_viewer(volume, classification, sampling, camera=camera, background=background,
                      zoom=args.zoom, frames=args.frames, script=args.script, screenshot=args.screenshot,
                      force=args.force, panels=_panels(args.panels))


def cmd_info(args):
    if args.volume is None:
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
    volume = _load_volume(args)
    nx, ny, nz = volume.shape_xyz
    # A pyramid's range is read from its coarsest level (chunk by chunk), not the finest.
    lo, hi = volume.levels[-1].data_range
    of = f" (of level {len(volume.levels) - 1}, the coarsest)" if len(volume.levels) > 1 else ""
    print(f"volume   {volume.name or args_name(volume)} ({volume.source})\n"
          f"shape    {nx} x {ny} x {nz} (x y z) {volume.data.dtype}, "
          f"{volume.data.nbytes / 2**20:.3g} MiB{', lazy' if volume.lazy else ''}\n"
          + "".join(f"level {k}  {'x'.join(map(str, v.shape_xyz))}, spacing {_fmt(tuple(v.spacing))}\n"
                    for k, v in enumerate(volume.levels) if len(volume.levels) > 1) +
          f"spacing  {_fmt(tuple(volume.spacing))} world units\n"
          f"extent   {_fmt(tuple(volume.extent))} (box {_fmt(tuple(volume.box_min))} to "
          f"{_fmt(tuple(volume.box_max))})\n"
          f"range    [{lo:.6g}, {hi:.6g}]{of}")
    block = _block_line(volume.metadata)
    if block:
        print(block)
    for line in _note_lines(volume):
        print(line)
    print(_orientation_lines(volume))
    if args.tf:
        tf = _load_tf(args.tf)
        tlo, thi = tf.domain
        (rlo, rhi), _ = volume.resolve_range(None, tf.domain, domain_units=tf.domain_units)
        outside, warning = _outside_note(volume, tf, rlo, rhi)
        units = (f" percentiles = [{rlo:.6g}, {rhi:.6g}] of this volume"
                 if tf.domain_units == "percentile" else "")
        print(f"tf       {tf.name or tf.source}: {len(tf)} points, domain [{tlo:.6g}, {thi:.6g}]{units}, "
              f"max extinction {float(tf.extinction.max()):.6g} per world unit; {outside}")
        if warning:
            print(f"warning  {warning}")
    return 0


def _note_lines(volume):
    """What the reader did that the user should know (a resampled tilt, a missing spacing, ...)."""
    return [f"note     {n}" for n in volume.notes]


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
    lo, hi = _world_bounds(volume)
    matrix = "\n".join(("voxel->world " if k == 0 else " " * 13) + row(r) for k, r in enumerate(volume.affine))
    return (f"{head}\n{matrix}\n"
            f"centre   {_fmt(tuple(volume.center))} world\n"
            f"world    {_fmt(tuple(lo))} to {_fmt(tuple(hi))} (box extent {_fmt(tuple(hi - lo))})")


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
    words = {"R": "right", "L": "left", "A": "anterior", "P": "posterior", "S": "superior",
             "I": "inferior"}
    return [words[c] for c in volume.axis_codes]


def _world_box(volume):
    lo, hi = _world_bounds(volume)
    return f"{_fmt(tuple(lo))} to {_fmt(tuple(hi))}"


def _world_bounds(volume):
    """Axis-aligned world bounds of the box's 8 corners (first to last node)."""
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    m = volume.box_to_world
    corners = (signs * volume.box_max) @ m[:3, :3].T + m[:3, 3]
    return corners.min(axis=0), corners.max(axis=0)


COMMANDS = {"render": cmd_render, "turntable": cmd_turntable, "movie": cmd_movie, "demo": cmd_demo,
            "view": cmd_view, "info": cmd_info}


def main(argv=None):
    """Run the ``slicer`` command line; returns the exit status (0 ok, 2 bad input, 130 Ctrl-C)."""
    command = "slicer"
    watch_sigint()
    try:
        args = build_parser().parse_args(argv)
        command = f"slicer {args.command}"
        status = COMMANDS[args.command](args) or 0
        if argv is None:      # the real command line, finished: a late Ctrl-C ends nothing
            ignore_sigint()
            sys.stdout.flush()            # a closed pipe shows here, not in the exit's flush
        return status
    except (KeyboardInterrupt, RuntimeError) as exc:
        if not interrupted(exc):    # a RuntimeError not caused by Ctrl-C (see watch_sigint)
            raise
        # Outputs are atomic (preint.atomic): an interrupted write leaves nothing behind.  A
        # SIGINT seen by Numba's threads can be raised again on the way out: ignore further ones.
        if argv is None:           # the real command line, not a call from Python
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"{command}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except InputError as exc:          # slicer.gl.context.ContextError is one too
        message = " ".join(str(exc).split()) or "invalid input (no reason given)"
        print(f"{command}: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:            # `slicer info x | head -1`: the reader has what it wanted
        return stdout_closed()


if __name__ == "__main__":
    sys.exit(main())
