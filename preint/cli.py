"""The ``preint`` command: bake, inspect and picture pre-integration tables; list and convert TFs."""
from __future__ import annotations

import argparse
import re
import sys
import warnings
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .atomic import atomic_path, check_writable
from .errors import InputError, ignore_sigint, interrupted, reason, stdout_closed, watch_sigint
from .presets import get_preset, list_presets
from .table_size import auto_table_size
from .tfio import load_tf, save_tf

UNITS = """units:
  extinction   tau per world unit (world units = the volume's voxel-spacing units, e.g. mm)
  opacity      alpha of a slab --unit-distance world units thick: tau = -ln(1 - alpha)/u
  lengths      ray-segment lengths in world units (the distance between slices)
  scalars      the data's own units; the table spans the TF's domain [lo, hi]"""

#: Bakes with more entries (L * n * n) than this show a progress bar.
PROGRESS_ENTRIES = 1 << 22


class NumberParser(argparse.ArgumentParser):
    """An ArgumentParser that reads ``-1e3``, ``-.5``, ``-inf`` as values, not as options.

    argparse only knows ``-1`` and ``-1.5`` as negative numbers, so ``--domain -1e3 2e3``
    failed.  No option of these commands looks like a number, so nothing is shadowed.
    Subparsers inherit the class.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def build_parser():
    """The argument parser of the ``preint`` command (one subparser per subcommand)."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = NumberParser(prog="preint", formatter_class=fmt, epilog=UNITS,
                                description="Exact pre-integrated transfer-function tables for the "
                                            "emission-absorption model.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("bake", formatter_class=fmt, epilog=UNITS, help="bake a pre-integration table from a TF",
                       description="Bake the table rgba[k, i, j]: premultiplied colour and opacity of a ray "
                                   "segment of length lengths[k] with the scalar running linearly from TF "
                                   "sample i (front) to sample j (back).")
    b.add_argument("tf", metavar="TF", help="transfer-function file (.json own or ParaView, .1dt, .png, .csv) "
                                            "or preset name (see `preint presets`)")
    b.add_argument("-o", "--output", required=True, metavar="OUT", help="output table (.npz, .npy, .raw, .png)")
    b.add_argument("--size", type=_size, default=256, metavar="N|auto",
                   help="TF samples n per axis; auto: from the TF's narrowest feature, 4 samples "
                        "across it, a power of two in 256..1024 (preint.table_size; the slicer "
                        "renderer's default) (default 256)")
    g = b.add_mutually_exclusive_group()
    g.add_argument("--length", type=float, metavar="D", help="segment length in world units (2D table)")
    g.add_argument("--length-range", type=float, nargs=2, metavar=("DMIN", "DMAX"),
                   help="segment lengths in world units for a 3D table (with --num-lengths)")
    b.add_argument("--num-lengths", type=int, metavar="L", help="number of lengths L in --length-range")
    b.add_argument("--method", choices=("exact", "approx"), default="exact",
                   help="exact (self-attenuation included) or approx (Engel et al. 2001); default exact")
    b.add_argument("--unit-distance", type=float, metavar="U",
                   help="world units that the TF file's opacities refer to (default: the file's, else 1)")
    b.add_argument("--domain", type=float, nargs=2, metavar=("LO", "HI"),
                   help="rescale the TF onto this scalar range (places .1dt/.png samples, default [0, 1])")
    b.add_argument("--name", help="which preset of a multi-preset ParaView file (default the first)")
    b.add_argument("--bit-depth", type=int, choices=(8, 16), default=8, help="PNG output only (default 8)")
    b.add_argument("--format", choices=("npz", "npy", "raw", "png"), help="output format (default: suffix)")
    b.add_argument("--force", action="store_true", help="overwrite an existing output file")

    s = sub.add_parser("show", formatter_class=fmt, epilog=UNITS, help="draw a table as a PNG picture",
                       description="Picture a table: per selected length, the colour composited over a "
                                   "checkerboard and the alpha channel, s_f (front) down, s_b (back) across.")
    s.add_argument("table", metavar="TABLE")
    s.add_argument("-o", "--output", required=True, metavar="PNG", help="output picture (.png)")
    s.add_argument("--lengths", type=int, nargs="+", metavar="K",
                   help="length indices k to draw (default: all of a 2D table; first, middle, last of a 3D one)")
    s.add_argument("--force", action="store_true", help="overwrite an existing output file")

    i = sub.add_parser("info", formatter_class=fmt, epilog=UNITS, help="print a table's metadata")
    i.add_argument("table", metavar="TABLE")

    sub.add_parser("presets", help="list the built-in transfer functions")

    c = sub.add_parser("convert", formatter_class=fmt, epilog=UNITS, help="convert a TF between formats",
                       description="Read any supported TF and write it as own JSON, ParaView JSON, .1dt or CSV.")
    c.add_argument("input", metavar="IN", help="TF file or preset name")
    c.add_argument("output", metavar="OUT")
    c.add_argument("--to", choices=("own", "paraview", "1dt", "csv"),
                   help="output format (default from OUT's suffix: .json own, .1dt, .csv)")
    c.add_argument("--unit-distance", type=float, metavar="U",
                   help="world units for opacities read and written (default 1)")
    c.add_argument("--name", help="which preset of a multi-preset ParaView file (default the first)")
    c.add_argument("--force", action="store_true", help="overwrite an existing output file")
    return p


def main(argv=None):
    """Run the ``preint`` command; returns the exit status (2 for bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: usage errors (2) and --help (0)
        return int(e.code or 0)
    watch_sigint()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            status = COMMANDS[args.command](args)
        for w in caught:
            print(f"preint: warning: {w.message}", file=sys.stderr)
        if argv is None:      # the real command line, finished: a late Ctrl-C ends nothing
            ignore_sigint()
            sys.stdout.flush()            # a closed pipe shows here, not in the exit's flush
        return status
    except (KeyboardInterrupt, RuntimeError) as e:
        if not interrupted(e):      # a RuntimeError not caused by Ctrl-C (see watch_sigint)
            raise
        # Outputs are atomic (preint.atomic): an interrupted write leaves nothing behind.
        # A SIGINT that arrived while Numba's threads ran can be raised a second time on the
        # way out (the process then dies of SIGINT): ignore further ones.
        ignore_sigint()
        print("preint: interrupted; nothing was written", file=sys.stderr)
        return 130
    except InputError as e:
        return _fail(str(e))
    except BrokenPipeError:            # `preint info t.npz | head -1`: the reader has what it wanted
        return stdout_closed()
    except MemoryError:
        return _fail("out of memory; use a smaller --size or fewer --num-lengths")
    except OSError as e:
        name = f"{e.filename}: " if e.filename else ""
        return _fail(f"{name}{reason(e)}; check the path, its permissions and free space")
    except ValueError as e:  # malformed files that the readers did not classify
        where = getattr(args, "table", None) or getattr(args, "tf", None) or getattr(args, "input", "")
        return _fail(f"{where}: {reason(e)}")


def _fail(message):
    print(f"preint: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


# ----------------------------------------------------------------------------- subcommands
def _bake(args):
    # deferred: preint.table compiles Numba kernels, which `preint presets` and --help do without
    from .table import bake, check_output

    if args.num_lengths is not None and args.length_range is None:
        raise InputError("--num-lengths needs --length-range DMIN DMAX; add it or use --length")
    if args.length_range is not None and args.num_lengths is None:
        raise InputError("--length-range needs --num-lengths L (the number of lengths, >= 2); add it")
    n_len = args.num_lengths if args.length_range is not None else 1
    # Suffix, existing files (sidecar included) and PNG's 2D limit, before the bake.
    check_output(args.output, format=args.format, force=args.force, num_lengths=n_len)
    tf = load_tf(args.tf, unit_distance=args.unit_distance, domain=args.domain, name=args.name)
    size = args.size
    if size == "auto":
        size, why = auto_table_size(tf)
        print(f"size {size}: {why}")
    big = n_len * size * size > PROGRESS_ENTRIES
    table = bake(tf, size=size, length=args.length,
                 length_range=tuple(args.length_range) if args.length_range else None,
                 num_lengths=args.num_lengths, method=args.method, progress=big)
    table.save(args.output, force=args.force, format=args.format, bit_depth=args.bit_depth)
    print(f"wrote {args.output}: {table.rgba.shape[0]} x {table.size} x {table.size} RGBA "
          f"({table.method}), TF {tf.name!r} over [{tf.domain[0]:g}, {tf.domain[1]:g}]")
    return 0


def _size(text):
    """``--size``: "auto" or a whole number (the bake checks its range)."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a whole number nor 'auto'") from None


def _load_table(path):
    from .table import PreintTable  # deferred: Numba, as in _bake

    if not Path(path).is_file():
        raise InputError(f"table file {str(path)!r} does not exist; bake one with `preint bake`")
    return PreintTable.load(path)


def _info(args):
    t = _load_table(args.table)
    L = t.rgba.shape[0]
    lo, hi = t.domain
    lines = [f"file: {args.table}",
             f"kind: {'3D' if t.is_3d else '2D'} table, shape {tuple(t.rgba.shape)} {t.rgba.dtype}",
             "axis order: rgba[k, i, j] = length lengths[k], front sample i (s_f), back sample j (s_b); "
             "premultiplied RGBA",
             f"size n: {t.size}",
             f"domain: [{lo:g}, {hi:g}] (TF scalar units), s_i = lo + i (hi - lo)/(n - 1)",
             f"lengths: {L} in world units, " + (f"{t.lengths[0]:g}" if L == 1 else
                                                  f"{t.lengths[0]:g} .. {t.lengths[-1]:g} (uniform)"),
             f"method: {t.method}",
             "units: extinction per world unit, lengths in world units"]
    for ch, name in enumerate("rgba"):
        v = t.rgba[..., ch]
        lines.append(f"range {name}: {float(v.min()):.6g} .. {float(v.max()):.6g}")
    for key, value in sorted(t.metadata.items()):
        lines.append(f"metadata {key}: {value}")
    print("\n".join(lines))
    return 0


def _select(t, ks):
    L = t.rgba.shape[0]
    if ks is None:
        return sorted({0, L // 2, L - 1}) if L > 1 else [0]
    for k in ks:
        if not 0 <= k < L:
            raise InputError(f"--lengths index {k} is out of range; the table has length indices 0..{L - 1}")
    return list(ks)


def _show(args):
    if Path(args.output).suffix.lower() != ".png":
        raise InputError(f"preint show writes a PNG picture but -o {args.output!r} has suffix "
                         f"{Path(args.output).suffix or '(none)'!r}; give a name ending in .png "
                         "(to save a table, use preint bake)")
    check_writable(args.output, force=args.force)
    t = _load_table(args.table)
    ks = _select(t, args.lengths)
    with atomic_path(args.output, force=args.force) as tmp:
        draw_table(t, ks, tmp)
    print(f"wrote {args.output}")
    return 0


def _presets(args):
    for name, desc in list_presets().items():
        tf = get_preset(name)
        lo, hi = tf.domain
        pct = " percentile" if tf.domain_units == "percentile" else ""
        print(f"{name:10s} [{lo:g}, {hi:g}]{pct}  {desc}")
    return 0


def _convert(args):
    check_writable(args.output, force=args.force)
    tf = load_tf(args.input, unit_distance=args.unit_distance, name=args.name)
    save_tf(tf, args.output, format=args.to, force=args.force,
            unit_distance=1.0 if args.unit_distance is None else args.unit_distance)
    print(f"wrote {args.output}: {len(tf)} control points over [{tf.domain[0]:g}, {tf.domain[1]:g}]")
    return 0


#: The subcommands' functions by name; each takes the parsed arguments and returns the exit status.
COMMANDS = {"bake": _bake, "show": _show, "info": _info, "presets": _presets, "convert": _convert}


# ----------------------------------------------------------------------------- pictures
def panel_images(t, k):
    """Colour-over-checkerboard and alpha images of length index ``k``: (n, n, 3) and (n, n), in 0..1."""
    rgba = np.asarray(t.rgba[k], dtype=np.float64)
    n = rgba.shape[0]
    cell = max(1, n // 16)
    idx = np.arange(n) // cell
    checker = np.where((idx[:, None] + idx[None, :]) % 2 == 0, 0.35, 0.65)
    # Premultiplied "over": colour + (1 - alpha) * background.
    over = rgba[..., :3] + (1.0 - rgba[..., 3:4]) * checker[..., None]
    return np.clip(over, 0, 1), np.clip(rgba[..., 3], 0, 1)


def draw_table(t, ks, path, *, use_matplotlib=None):
    """Write a PNG of table ``t`` at length indices ``ks``: one row per length, colour and alpha panels.

    With matplotlib (if installed, or ``use_matplotlib=True``) the picture is
    800 x 400·len(ks) pixels; the Pillow-only fallback is 704 x 330·len(ks).
    """
    if use_matplotlib is None:
        try:
            # deferred: matplotlib is an optional extra (Pillow draws without it)
            import matplotlib  # noqa: F401
            use_matplotlib = True
        except ImportError:
            use_matplotlib = False
    (_draw_matplotlib if use_matplotlib else _draw_pillow)(t, ks, path)


def _title(t, k):
    return f"length d = {float(t.lengths[k]):g} world units (k = {k}), {t.method}"


def _draw_matplotlib(t, ks, path):
    import matplotlib  # deferred: optional extra

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure  # deferred: optional extra, after the backend is chosen

    lo, hi = t.domain
    fig = Figure(figsize=(8, 4 * len(ks)), dpi=100)
    axes = fig.subplots(len(ks), 2, squeeze=False)
    for row, k in zip(axes, ks):
        over, alpha = panel_images(t, k)
        extent = (lo, hi, hi, lo)  # rows: s_f increasing downwards; columns: s_b
        row[0].imshow(over, extent=extent, interpolation="nearest")
        row[0].set_title(f"colour over checkerboard\n{_title(t, k)}", fontsize=8)
        im = row[1].imshow(alpha, extent=extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        row[1].set_title(f"alpha\n{_title(t, k)}", fontsize=8)
        fig.colorbar(im, ax=row[1], fraction=0.046, pad=0.04)
        for ax in row:
            ax.set_xlabel("s_b (back scalar)")
            ax.set_ylabel("s_f (front scalar)")
    fig.tight_layout()
    fig.savefig(path, format="png")


def _draw_pillow(t, ks, path):
    lo, hi = t.domain
    side, left, top, bottom, gap = 256, 60, 34, 40, 24
    cell_w, cell_h = left + side + gap, top + side + bottom
    img = Image.new("RGB", (2 * cell_w + gap, cell_h * len(ks)), "white")
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    for r, k in enumerate(ks):
        over, alpha = panel_images(t, k)
        for c, (pic, label) in enumerate(((over, "colour over checkerboard"), (alpha, "alpha"))):
            arr = (pic * 255 + 0.5).astype(np.uint8)
            tile = Image.fromarray(arr, "RGB" if arr.ndim == 3 else "L").resize((side, side), Image.NEAREST)
            x0, y0 = c * cell_w + left, r * cell_h + top
            img.paste(tile.convert("RGB"), (x0, y0))
            draw.text((x0, y0 - 30), label, fill="black", font=font)
            draw.text((x0, y0 - 16), _title(t, k), fill="black", font=font)
            draw.text((x0, y0 + side + 4), f"{lo:g}", fill="black", font=font)
            draw.text((x0 + side - 30, y0 + side + 4), f"{hi:g}", fill="black", font=font)
            draw.text((x0 + side // 2 - 40, y0 + side + 20), "s_b (back) ->", fill="black", font=font)
            draw.text((x0 - left + 2, y0), f"{lo:g}", fill="black", font=font)
            draw.text((x0 - left + 2, y0 + side - 12), f"{hi:g}", fill="black", font=font)
            draw.text((x0 - left + 2, y0 + side // 2), "s_f", fill="black", font=font)
            draw.text((x0 - left + 2, y0 + side // 2 + 12), "(front) v", fill="black", font=font)
    img.save(path, format="PNG")
