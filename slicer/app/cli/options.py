"""The option groups the ``slicer`` commands share, as functions adding them to a parser.

Each ``add_*`` function adds one argument group (or a few, in the order ``--help`` shows them);
a command's module (:mod:`slicer.app.cli.commands`) picks the groups it takes and adds its own
options.  Numbers are read by :mod:`slicer.app.cli.types`; :mod:`slicer.app.cli.scene` turns
the parsed options into a volume, a classification, sampling and a camera.
"""
from __future__ import annotations

import argparse

from slicer.app.cli.types import (COUNT, FINITE, FOV, NONNEGATIVE, POSITIVE, SAMPLES_OR_AUTO,
                                  SLABS_PER_FRAGMENT, WHOLE, channel, rgb)
from slicer.model.camera import PROJECTIONS, VIEWS
from slicer.model.compositing import MODES
from slicer.model.options import (COMPOSITING, CROP_UNITS, FILTERS, MAX_CLIP_PLANES, METHODS, SLICINGS,
                                  SPLITS, TABLE_METHODS, Classification, Sampling)

__all__ = ["UNITS_EPILOG", "DEFAULT_SAMPLING", "DEFAULT_CLASSIFICATION", "add_volume_options",
           "add_render_options", "add_iso_options", "add_shading_options", "add_brick_options",
           "add_clip_options", "add_camera_options", "add_output_options"]

#: The defaults the help shows and the scene starts from.
DEFAULT_SAMPLING, DEFAULT_CLASSIFICATION = Sampling(), Classification()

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


def add_volume_options(p, *, required=True):
    """VOLUME (optional unless ``required``) and the reader options: raw layout, DICOM series,
    channel, time point and pyramid level."""
    nargs = None if required else "?"
    p.add_argument("volume", metavar="VOLUME", nargs=nargs,
                   help="volume file (.npy, .raw, .nii/.nii.gz, .mgz, .nrrd, ...) or a built-in "
                        "synthetic volume: synthetic:marschner_lobb, synthetic:phantom, "
                        "synthetic:ct_head (a head CT in HU)")
    g = p.add_argument_group("raw volume options")
    g.add_argument("--shape", nargs=3, type=COUNT, metavar=("X", "Y", "Z"),
                   help="voxel counts of a raw file, x y z (x fastest in the file)")
    g.add_argument("--dtype", choices=("uint8", "uint16", "int16", "float32"),
                   help="voxel type of a raw file")
    g.add_argument("--spacing", nargs=3, type=POSITIVE, metavar=("SX", "SY", "SZ"),
                   help="voxel spacing in world units (e.g. mm); overrides the file's")
    g.add_argument("--endian", choices=("little", "big"), help="byte order of a raw file")
    g.add_argument("--series", metavar="UID",
                   help="DICOM: the SeriesInstanceUID to read from a folder holding several series")
    z = p.add_argument_group("volumes of 4D/5D files and multi-phase series; Zarr / OME-Zarr "
                             "options (docs/volumes.md)")
    z.add_argument("--channel", type=channel, metavar="C",
                   help="the channel to render (index from 0, or an OME-Zarr label): OME-Zarr, "
                        "NIfTI (5th dimension), MINC (vector_dimension), NRRD (a list/vector "
                        "axis), MetaImage (ElementNumberOfChannels), VTK .vti/.pvti (a point-data "
                        "array, by name or index), DICOM (EchoNumbers); needed when there are "
                        "several")
    z.add_argument("--time", type=WHOLE, metavar="T",
                   help="the time point to render (index from 0): OME-Zarr, NIfTI (4th "
                        "dimension: fMRI, diffusion), MGH (frames), MINC (time), NRRD (an axis of "
                        "kind time), MetaImage (NDims 4), DICOM (phases by TemporalPositionIdentifier, "
                        "TriggerTime or AcquisitionNumber); needed when there are several")
    z.add_argument("--pyramid-level", type=WHOLE, metavar="K", dest="pyramid_level",
                   help="OME-Zarr: draw pyramid level K (0 finest; default: the level whose "
                        "voxels project to about one pixel)")


def add_render_options(p, *, tf_required=True):
    """The options of a frame: the TF and compositing, then isosurfaces, shading, bricks,
    clipping and the camera (one argument group each)."""
    g = p.add_argument_group("transfer function and compositing")
    _add_tf_options(g, tf_required)
    _add_sampling_options(g)
    _add_table_options(g)
    _add_split_option(g)
    _add_filter_option(g)
    add_iso_options(p)
    add_shading_options(p)
    add_brick_options(p)
    add_clip_options(p)
    add_camera_options(p)


def _add_tf_options(g, required):
    """--tf and --table: what classifies the scalars."""
    g.add_argument("--tf", required=required, metavar="TF|PRESET",
                   help="transfer-function file or built-in preset name (over/under; mip, minip "
                        "and xray need none)")
    g.add_argument("--table", metavar="TABLE",
                   help="a baked pre-integration table file (its domain is the scalar range)")


def _add_sampling_options(g):
    """--method, --slicing, --compositing, --slices or --rate, --slabs-per-fragment."""
    g.add_argument("--method", choices=METHODS, default=DEFAULT_SAMPLING.method,
                   help="preint: pre-integrated slabs; riemann: one TF sample per slice; "
                        "not given: auto, chosen per frame (today preint)")
    g.add_argument("--slicing", choices=SLICINGS, default=DEFAULT_SAMPLING.slicing,
                   help="3d: view-aligned slices of a 3D texture; 2d: object-aligned stacks "
                        "(default: %(default)s)")
    g.add_argument("--compositing", choices=COMPOSITING, default=DEFAULT_SAMPLING.compositing,
                   help="; ".join(f"{m.name}: {m.summary}" for m in MODES.values())
                        + " (default: %(default)s)")
    s = g.add_mutually_exclusive_group()
    s.add_argument("--slices", type=COUNT, metavar="N",
                   help="number of slabs across the volume's depth along the view direction "
                        "(3d) or the stack axis (2d)")
    s.add_argument("--rate", type=POSITIVE, metavar="R",
                   help="slices per voxel, relative to the smallest spacing (not given: auto, "
                        "chosen per frame; today 1)")
    g.add_argument("--slabs-per-fragment", type=SLABS_PER_FRAGMENT,
                   default=DEFAULT_SAMPLING.slabs_per_fragment, metavar="N|auto",
                   help="slabs each fragment integrates in the shader, 1 to 16: every N-th plane "
                        "is drawn and its fragments walk the N slabs behind it (N + 1 scalar "
                        "fetches instead of 2N, one fragment's fixed cost instead of N), the same "
                        "image to float rounding; measured 1.5-2.3x faster at N = 4 on llvmpipe; "
                        "auto: 4, or 1 with --adaptive or --texel-exact (default: %(default)s)")


def _add_table_options(g):
    """--table-size, --table-method, --length-samples and the scalar range (--range, --window/--level)."""
    g.add_argument("--table-size", type=SAMPLES_OR_AUTO, default=DEFAULT_CLASSIFICATION.table_size,
                   metavar="N|auto",
                   help="TF samples per table axis when the renderer bakes; auto: from the TF's "
                        "narrowest feature (4 samples across it), 256 for smooth TFs up to 1024, "
                        "with fewer lengths (--length-samples auto) where the table would pass 2^23 texels "
                        "(default: %(default)s)")
    g.add_argument("--table-method", choices=TABLE_METHODS, default=DEFAULT_CLASSIFICATION.table_method,
                   help="exact: with self-attenuation; approx: Engel et al. 2001 integral "
                        "functions (default: %(default)s)")
    g.add_argument("--length-samples", type=SAMPLES_OR_AUTO, default=DEFAULT_CLASSIFICATION.length_samples,
                   metavar="N|auto",
                   help="length nodes of the 3D table the renderer bakes, from the frame's "
                        "longest slab down; auto: 32, fewer for an auto-sized table over 2^23 "
                        "texels (default: %(default)s); a number is kept as given")
    g.add_argument("--range", nargs="+", metavar="LO HI|data", dest="scalar_range",
                   help="scalar range the table covers: two numbers in data units, or 'data' "
                        "for the volume's min and max (default: the TF's domain)")
    g.add_argument("--window", type=POSITIVE, metavar="W",
                   help="mip/minip/xray grey scale: window width in data units (e.g. HU), with "
                        "--level; the range is level -/+ window/2")
    g.add_argument("--level", type=FINITE, metavar="L",
                   help="mip/minip/xray grey scale: window centre in data units, with --window")


def _add_split_option(g):
    g.add_argument("--split", choices=SPLITS, default=DEFAULT_SAMPLING.split,
                   help="preint and iso: nodes cuts each slab where its ray crosses a node plane "
                        "(exact for the trilinear kinks); none: one linear segment per slab; "
                        "not given: auto, chosen per frame (today none)")


def _add_filter_option(g):
    g.add_argument("--filter", choices=FILTERS, default=DEFAULT_SAMPLING.filter,
                   help="reconstruction between voxels (3d slicing; docs/filters.md): linear: "
                        "trilinear; cubic: interpolating cubic B-spline (prefiltered float32 "
                        "coefficients, 4 bytes per voxel on the GPU; removes trilinear terracing, "
                        "costs 8 texture fetches per sample); bspline: cubic B-spline of the raw "
                        "data, smoothing without the prefilter (default: %(default)s)")
    g.add_argument("--texel-exact", action="store_true",
                   help="with --filter linear (3d): trilinear filtering in the shader, float32 "
                        "weights, so that streamed bricks and --workers/--scheduler block renders "
                        "equal the one-texture frame bit for bit (1.4-1.6x the frame time on llvmpipe)")


def add_iso_options(p):
    """--iso, --iso-color and --iso-opacity (compositing "iso")."""
    i = p.add_argument_group("isosurfaces, with --compositing iso (docs/isosurfaces.md)")
    i.add_argument("--iso", type=FINITE, action="append", metavar="V",
                   help="iso value in the data's units (the raw scalar, e.g. HU for a CT, as "
                        "--range); repeat for several surfaces (at most 8)")
    i.add_argument("--iso-color", type=rgb, action="append", metavar="R,G,B",
                   help="linear RGB in [0, 1] of each --iso surface, in the same order, or once "
                        "for all (default: ivory, then a palette)")
    i.add_argument("--iso-opacity", type=FINITE, action="append", metavar="A",
                   help="opacity in [0, 1]: once for all surfaces or once per --iso (default 1: "
                        "the nearest surface covers the rest; below 1 they blend in depth order)")


def add_shading_options(p):
    """--shading and its coefficients and light, --jitter and --seed, --density."""
    li = p.add_argument_group("shading, jitter and density (docs/lighting.md)")
    li.add_argument("--shading", action=argparse.BooleanOptionalAction, default=False,
                    help="Blinn-Phong shading from gradient normals, over/under (always on "
                         "with --compositing iso, whose surfaces take these options too) "
                         "(default: off)")
    li.add_argument("--ambient", type=NONNEGATIVE, default=0.3, metavar="KA",
                    help="ambient coefficient with --shading (default: %(default)s)")
    li.add_argument("--diffuse", type=NONNEGATIVE, default=0.7, metavar="KD",
                    help="diffuse coefficient with --shading (default: %(default)s)")
    li.add_argument("--specular", type=NONNEGATIVE, default=0.3, metavar="KS",
                    help="white specular coefficient with --shading (default: %(default)s)")
    li.add_argument("--shininess", type=POSITIVE, default=32.0, metavar="N",
                    help="specular exponent >= 1 with --shading (default: %(default)s)")
    li.add_argument("--light", default="headlight", metavar="headlight|view:X,Y,Z|world:X,Y,Z",
                    help="direction towards the light: from the camera, or a vector in view "
                         "(right, up, back) or world coordinates (default: %(default)s)")
    li.add_argument("--jitter", action="store_true",
                    help="stochastic jittering of the slice positions per pixel (trades slice "
                         "rings for noise)")
    li.add_argument("--seed", type=WHOLE, default=DEFAULT_SAMPLING.seed, metavar="N",
                    help="seed of the jitter noise (default: %(default)s)")
    li.add_argument("--density", action="store_true",
                    help="density model: extinction times the normalised scalar")


def add_brick_options(p):
    """--bricks, --no-skip-empty, --termination, --adaptive and --adaptive-max."""
    b = p.add_argument_group("bricks, skipping and early termination (docs/bricks.md)")
    b.add_argument("--bricks", type=WHOLE, default=None, metavar="CELLS",
                   help="draw the volume as bricks of CELLS cells per edge (3d slicing; "
                        "not given: auto, chosen per frame; today unbricked)")
    b.add_argument("--no-skip-empty", dest="skip_empty", action="store_false",
                   help="with --bricks, draw bricks that cannot change the image too")
    b.add_argument("--termination", action="store_true", default=DEFAULT_SAMPLING.termination,
                   help="early ray termination (over/under): stop where opacity >= 1 - 1/512 "
                        "(not given: auto, chosen per frame; today off)")
    b.add_argument("--adaptive", type=FINITE, default=None, metavar="TOL",
                   help="with --bricks, adaptive per-brick slab spacing: each brick draws every m-th "
                        "plane (m a power of two up to --adaptive-max) whose error bound stays under "
                        "TOL, in optical depth per segment (dimensionless: extinction per world unit "
                        "times world units; e.g. 0.01), over the brick's scalar range (default: "
                        "uniform spacing; docs/bricks.md)")
    b.add_argument("--adaptive-max", type=WHOLE, default=DEFAULT_SAMPLING.adaptive_max, metavar="M",
                   help="with --adaptive, the largest slab multiple m, a power of two "
                        "(default: %(default)s)")


def add_clip_options(p):
    """--crop (with --crop-units) and --clip."""
    g = p.add_argument_group("crop box and clip planes (docs/conventions.md, 'Clipping')")
    g.add_argument("--crop", nargs=6, type=FINITE, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
                   help="keep only this box: node indices along the volume's x, y, z axes "
                        "(0 .. n-1, fractions allowed), or world coordinates with --crop-units world")
    g.add_argument("--crop-units", choices=CROP_UNITS, default="voxel",
                   help="units of --crop: 'voxel' (node indices) or 'world' (world/patient "
                        "coordinates, world units, e.g. mm) (default: %(default)s)")
    g.add_argument("--clip", nargs=4, type=FINITE, action="append", metavar=("NX", "NY", "NZ", "D"),
                   help="keep the part with NX*x + NY*y + NZ*z >= D (world coordinates, world units; "
                        f"the normal points into what stays); repeat for up to {MAX_CLIP_PLANES} planes")


def add_camera_options(p):
    """The camera: projection, named view, orbit angles, zoom, field of view, image size."""
    c = p.add_argument_group("camera (docs/conventions.md)")
    c.add_argument("--projection", choices=PROJECTIONS, default="orthographic")
    c.add_argument("--view", choices=tuple(VIEWS), default=None,
                   help="a named view, as seen by an observer at that side of the patient "
                        "(default: anterior for oriented volumes; unoriented volumes keep the "
                        "world camera unless a view is given, their axes taken as R, A, S)")
    c.add_argument("--azimuth", type=FINITE, default=0.0, metavar="DEG",
                   help="turn the eye about the orbit axis (superior with a view, else world +y), "
                        "degrees (default: 0)")
    c.add_argument("--elevation", type=FINITE, default=0.0, metavar="DEG",
                   help="lift the eye towards the orbit axis, degrees (default: 0)")
    c.add_argument("--roll", type=FINITE, default=0.0, metavar="DEG",
                   help="turn the image counter-clockwise, degrees (default: 0)")
    c.add_argument("--zoom", type=POSITIVE, default=1.0,
                   help="magnification; 1 fits the volume's projected box with a 5%% margin "
                        "(a turntable: over all its frames; the viewer: the bounding sphere) "
                        "(default: 1)")
    c.add_argument("--fov", type=FOV, default=30.0, metavar="DEG",
                   help="perspective: full vertical field of view, degrees (default: 30)")
    c.add_argument("--size", nargs=2, type=COUNT, default=(512, 512), metavar=("W", "H"),
                   help="image size in pixels (default: 512 512)")


def add_output_options(p, *, default=None, bit_depth=True):
    """-o/--output (required unless a ``default``), --background, --bit-depth, --force."""
    o = p.add_argument_group("output")
    o.add_argument("-o", "--output", required=default is None, default=default, metavar="PATH",
                   help="output file" + (f" (default: {default})" if default else ""))
    o.add_argument("--background", nargs="+", default=["0", "0", "0"], metavar="R G B|#rrggbb",
                   help="colour behind the volume: linear R G B in 0..1, #rrggbb, or 'none' for "
                        "a transparent PNG (default: black)")
    if bit_depth:
        o.add_argument("--bit-depth", type=WHOLE, choices=(8, 16), default=8,
                       help="PNG bits per channel (default: %(default)s)")
    o.add_argument("--force", action="store_true", help="overwrite an existing output file")
