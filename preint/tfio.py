"""Read and write transfer functions: preint's own JSON, ParaView presets, ImageVis3D .1dt, PNG strips, CSV.

The full reference with examples is ``docs/transfer-functions.md``; in short:

``own`` (``.json``, written by default)
    ``{"format": "preint-tf", "version": 1, "name": str, "description": str,
    "domain": [lo, hi], "domain_units": "data" | "percentile", "units": {...},
    "unit_distance": u, "points": [...]}``
    where each point is ``{"s": scalar, "color": [r, g, b], "extinction": τ}``
    (τ per world unit) or ``{"s": .., "color": .., "opacity": α}`` (α for a
    slab ``unit_distance`` world units thick, default 1).  ``format``,
    ``version`` and ``points`` are required, everything else optional;
    unknown keys are errors (so typos are caught).  ``units`` is descriptive:
    ``{"scalar": "HU", "extinction": "per world unit", "color": "linear RGB 0..1"}``.
``paraview`` (``.json``)
    A ParaView colour-map preset file: a JSON array of objects (or one object)
    with ``"Name"``, ``"RGBPoints"`` (flat ``x, r, g, b, ...``), optional
    ``"Points"`` (flat ``x, α, midpoint, sharpness, ...``) and
    ``"ColorSpace"``.  Trailing commas, as in ParaView's shipped presets, are
    accepted.  Colour is interpolated in linear RGB whatever ``ColorSpace``
    says (a warning is issued for other spaces).  Midpoints are honoured
    exactly for sharpness 0 (an extra control point at the kink); other
    sharpness values are rejected.  Without ``"Points"`` extinction ramps
    linearly from 0 to :data:`PARAVIEW_DEFAULT_EXTINCTION` over the domain.
    ``α`` is per ParaView's "scalar opacity unit distance" (``unit_distance``,
    default 1 world unit).  Colour and opacity positions are merged: the
    control points are the union of both position sets, each interpolated.
``1dt`` (ImageVis3D)
    First line the count N, then N lines ``r g b a`` in 0..1, spread
    uniformly over [0, 1] (or ``domain=``); ``a`` is opacity per
    ``unit_distance``.
``png``
    An RGBA (or grey + alpha) strip, 8 or 16 bit: the first row's W pixels
    are W control points spread uniformly over [0, 1] (or ``domain=``), alpha
    is opacity per ``unit_distance``.  Read only.
``csv``
    A header ``scalar,r,g,b,extinction`` or ``scalar,r,g,b,opacity``, then one
    row per control point; lines starting with ``#`` are comments.

Every problem is an :class:`~preint.errors.InputError` naming the file and the
key or line.
"""
from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from . import own_json, png
from .atomic import atomic_path
from .errors import InputError, reason
from .presets import get_preset, list_presets
from .transfer import TransferFunction, check_unit_distance

__all__ = ["load_tf", "save_tf", "FORMATS", "PARAVIEW_DEFAULT_EXTINCTION"]

FORMATS = ("own", "paraview", "1dt", "png", "csv")
_WRITABLE = ("own", "paraview", "1dt", "csv")
_SUFFIX = {".json": "own", ".1dt": "1dt", ".png": "png", ".csv": "csv"}
#: Extinction (per world unit) at the top of the ramp used for ParaView presets without "Points".
PARAVIEW_DEFAULT_EXTINCTION = 0.1


# ----------------------------------------------------------------------------- public API
def load_tf(path, *, format=None, unit_distance=None, domain=None, name=None):
    """Read a transfer function from a file or a built-in preset.

    Parameters
    ----------
    path : str or Path
        A file, ``"preset:NAME"`` or a bare preset name (when no such file exists).
    format : {"own", "paraview", "1dt", "png", "csv"}, optional
        Default: from the suffix (``.json`` files are told apart by content).
    unit_distance : float, optional
        World units that opacities in the file refer to (``τ = −ln(1 − α)/u``).
        Default: the file's own ``unit_distance`` if it has one, else 1.
        When given it overrides the file's value.
    domain : (lo, hi), optional
        Rescale the TF onto this scalar range in data units (see
        :meth:`TransferFunction.with_domain`); for ``1dt`` and ``png``, whose
        native range is [0, 1], this places the samples.  A percentile TF
        becomes a data-unit TF over ``(lo, hi)``.
    name : str, optional
        ParaView files holding several presets: which one (default the first).

    Returns
    -------
    TransferFunction
        With ``source`` set to the path (or ``"preset:NAME"``).
    """
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise InputError(f"load_tf needs a file path or preset name (str or Path), got "
                         f"{type(path).__name__}; pass e.g. 'preset:ct-bone' or 'tf.json'")
    if format is not None and not isinstance(format, str):
        raise InputError(f"format must be a string such as 'own' or 'paraview', got {type(format).__name__}")
    if name is not None and not isinstance(name, str):
        raise InputError(f"name must be a preset name (a string), got {type(name).__name__}")
    if unit_distance is not None:
        unit_distance = check_unit_distance(unit_distance)
    text = str(path)
    p = Path(path)
    if not text or "\0" in text:
        raise InputError(f"TF path {text!r} is empty or holds a NUL character; give a file or preset name")
    if text.startswith("preset:") or (not p.exists() and text in list_presets()):
        tf = get_preset(text.removeprefix("preset:"))
    else:
        tf = _load_file(p, text, format, unit_distance, name)
    if domain is not None:
        try:
            lo, hi = domain
        except (TypeError, ValueError):
            raise InputError(f"domain must be a pair (lo, hi), got {domain!r}; give two numbers") from None
        tf = tf.with_domain(lo, hi, units="data")
    return tf


def _load_file(p, text, format, unit_distance, name):
    """The TF in file ``p`` (named ``text`` as given), every failure one InputError naming it."""
    if not p.exists():
        raise InputError(f"TF file {text!r} does not exist; give a transfer-function file or one of the "
                         f"presets ({', '.join(list_presets())})")
    if p.is_dir():
        raise InputError(f"TF path {text!r} is a directory; give a transfer-function file")
    fmt = _format_for(p, format, FORMATS)
    where = f"TF file {text!r}: "
    try:
        tf = _read_file(p, fmt, where, format, unit_distance, name)
    except InputError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, OverflowError, ArithmeticError, MemoryError,
            RecursionError, OSError) as e:
        # A corrupt file that no reader check names: still one sentence naming the file.
        raise InputError(f"{where}cannot be read as a {fmt} transfer function ({reason(e)}); "
                         "check the file") from None
    tf.source = text
    if tf.name is None:
        tf.name = p.stem
    return tf


def _read_file(p, fmt, where, format, unit_distance, name):
    if fmt == "png":
        return _read_png(p, where, unit_distance)
    try:
        body = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{where}is not UTF-8 text; give a {fmt} text file or pass the right format") from None
    except OSError as e:
        raise InputError(f"{where}cannot be read ({reason(e)}); "
                         "check its permissions") from None
    if fmt in ("own", "paraview"):
        return _read_json(body, where, format, unit_distance, name)
    if fmt == "1dt":
        return _read_1dt(body, where, unit_distance)
    return _read_csv(body, where, unit_distance)


def save_tf(tf, path, *, format=None, force=False, unit_distance=1.0, samples=None):
    """Write a transfer function atomically.

    Parameters
    ----------
    tf : TransferFunction
    path : str or Path
    format : {"own", "paraview", "1dt", "csv"}, optional
        Default from the suffix: ``.json`` → own, ``.1dt``, ``.csv``.
    force : bool
        Overwrite an existing file.
    unit_distance : float
        World units for the opacities written by ``paraview`` and ``1dt``
        (own and csv files store extinction, exactly).
    samples : int, optional
        ``1dt`` only: number of uniform samples.  Default: the control points
        themselves when they are uniformly spaced over the domain, else 256
        (then detail between samples is lost).
    """
    if not isinstance(tf, TransferFunction):
        raise InputError(f"save_tf needs a TransferFunction, got {type(tf).__name__}")
    u = check_unit_distance(unit_distance)
    p = Path(path)
    fmt = _format_for(p, format, _WRITABLE)
    if fmt != "own" and tf.domain_units != "data":
        raise InputError(f"{str(p)!r}: a {fmt} file cannot store a {tf.domain_units} domain; save as preint "
                         f"JSON (.json) or resolve it first (tf.with_domain(lo, hi, units=\"data\"))")
    if fmt == "own":
        text = own_json.to_text(tf)
    elif fmt == "paraview":
        text = _paraview_text(tf, u)
    elif fmt == "1dt":
        text = _1dt_text(tf, u, samples)
    else:
        text = _csv_text(tf)
    with atomic_path(p, force=force) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p


def _format_for(p, format, allowed):
    if format is not None:
        fmt = {"preint": "own", "preint-tf": "own"}.get(format, format)
        if fmt not in allowed:
            raise InputError(f"format {format!r} is not one of {', '.join(allowed)}; choose one of them")
        return fmt
    fmt = _SUFFIX.get(p.suffix.lower())
    if fmt is None or fmt not in allowed:
        raise InputError(f"cannot tell the format of {str(p)!r} from its suffix {p.suffix!r}; use "
                         f"{', '.join(s for s, f in _SUFFIX.items() if f in allowed)} or pass format=")
    return fmt


# ----------------------------------------------------------------------------- JSON (own + ParaView)
def strip_trailing_commas(text):
    """Remove commas directly before ``]`` or ``}`` outside JSON strings (ParaView writes them)."""
    out = []
    in_str = escape = False
    n = len(text)
    for i, ch in enumerate(text):
        if in_str:
            if escape:
                escape = False
            elif ch == "\\":
                escape = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch == ",":
            j = i + 1
            while j < n and text[j] in " \t\r\n":
                j += 1
            if j < n and text[j] in "]}":
                continue
        out.append(ch)
    return "".join(out)


def _read_json(body, where, format, unit_distance, name):
    try:
        doc = json.loads(strip_trailing_commas(body))
    except RecursionError:
        raise InputError(f"{where}JSON nested too deeply to be a transfer function; fix the file") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{where}not valid JSON at line {e.lineno} column {e.colno} ({e.msg}); "
                         f"fix the syntax") from None
    if format in ("own", "preint", "preint-tf") or (format is None and isinstance(doc, dict) and "format" in doc):
        return own_json.from_doc(doc, where, unit_distance)
    if format == "paraview" or isinstance(doc, list) or (isinstance(doc, dict) and "RGBPoints" in doc):
        return _paraview_from(doc, where, unit_distance, name)
    raise InputError(f"{where}is neither a preint TF (\"format\": \"preint-tf\") nor a ParaView preset "
                     f"(\"RGBPoints\"); check the file")


def _flat(preset, key, where, width):
    v = preset.get(key)
    if not isinstance(v, list) or len(v) % width or not v:
        raise InputError(f"{where}key {key!r} must be a flat list of {width}-tuples; fix it")
    arr = np.array([own_json.finite_number(x, f"{where}key {key!r} ", "entry") for x in v]).reshape(-1, width)
    if len(arr) < 2:
        raise InputError(f"{where}key {key!r} has a single point but a TF needs at least 2; add a point")
    steps = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if len(steps):
        k = steps[0] + 1
        raise InputError(f"{where}key {key!r} point {k} has x {arr[k, 0]:g}, not greater than the previous one; "
                         f"sort the points and separate equal positions")
    return arr


def _paraview_from(doc, where, unit_distance, name):
    presets = doc if isinstance(doc, list) else [doc]
    if not presets or not all(isinstance(p, dict) for p in presets):
        raise InputError(f"{where}a ParaView preset file must be a list of objects; fix the file")
    names = [p.get("Name") for p in presets]
    if name is None:
        preset = presets[0]
    elif name in names:
        preset = presets[names.index(name)]
    else:
        raise InputError(f"{where}no preset named {name!r}; choose one of {', '.join(map(str, names))}")
    where = f"{where}preset {preset.get('Name')!r}: " if preset.get("Name") else where
    if "RGBPoints" not in preset:
        raise InputError(f"{where}key 'RGBPoints' is missing (indexed/categorical colour maps are not "
                         f"supported); give RGBPoints")
    rgb = _flat(preset, "RGBPoints", where, 4)
    space = preset.get("ColorSpace", "RGB")
    if space != "RGB":
        warnings.warn(f"{where}ColorSpace {space!r}: colours are interpolated in linear RGB instead",
                      stacklevel=3)
    u = 1.0 if unit_distance is None else unit_distance
    if "Points" in preset:
        op = _flat(preset, "Points", where, 4)
        xs, alphas = _piecewise_nodes(op, where)
    else:
        xs = alphas = None
    positions = rgb[:, 0] if xs is None else np.union1d(rgb[:, 0], xs)
    col = np.stack([np.interp(positions, rgb[:, 0], rgb[:, 1 + c]) for c in range(3)], axis=-1)
    if xs is None:
        lo, hi = positions[0], positions[-1]
        ext = PARAVIEW_DEFAULT_EXTINCTION * (positions - lo) / (hi - lo)
        return TransferFunction(positions, col, ext, name=preset.get("Name"), _where=where)
    alpha = np.interp(positions, xs, alphas)
    return TransferFunction.from_opacity(positions, col, alpha, unit_distance=u, name=preset.get("Name"),
                                         _where=where)


def _piecewise_nodes(op, where):
    """ParaView opacity nodes as piecewise-linear points: a midpoint ``m`` != 0.5 at sharpness 0 is a kink
    at ``x1 + m (x2 − x1)`` where the value is halfway (VTK's definition of the midpoint)."""
    xs, alphas = [], []
    for k, (x, a, mid, sharp) in enumerate(op):
        xs.append(x)
        alphas.append(a)
        if k == len(op) - 1:
            break
        if sharp != 0:
            raise InputError(f"{where}key 'Points' node {k} has sharpness {sharp:g}; only 0 (linear) is "
                             f"supported, so set it to 0 or add control points instead")
        if not 0 < mid < 1:
            raise InputError(f"{where}key 'Points' node {k} has midpoint {mid:g} but it must be in (0, 1); fix it")
        if mid != 0.5:
            xs.append(x + mid * (op[k + 1, 0] - x))
            alphas.append(0.5 * (a + op[k + 1, 1]))
    return np.array(xs), np.array(alphas)


def _paraview_text(tf, u):
    rgbp = [float(v) for s, c in zip(tf.scalars, tf.colors) for v in (s, *c)]
    pts = [float(v) for s, a in zip(tf.scalars, tf.opacity(u)) for v in (s, a, 0.5, 0.0)]
    doc = [{"Name": tf.name or "preint", "ColorSpace": "RGB", "RGBPoints": rgbp, "Points": pts}]
    return json.dumps(doc, indent=1) + "\n"


# ----------------------------------------------------------------------------- .1dt
def _read_1dt(body, where, unit_distance):
    lines = body.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise InputError(f"{where}the file is empty; line 1 must hold the number of entries")
    try:
        n = int(lines[0].split()[0])
    except (ValueError, IndexError):
        raise InputError(f"{where}line 1 must be the number of entries, got {lines[0].strip()!r}; fix it") from None
    if n < 2:
        raise InputError(f"{where}line 1 says {n} entries but a TF needs at least 2; add entries")
    if len(lines) - 1 != n:
        raise InputError(f"{where}line 1 says {n} entries but {len(lines) - 1} lines follow; fix the count")
    rgba = np.empty((n, 4))
    for k, line in enumerate(lines[1:]):
        parts = line.split()
        try:
            if len(parts) != 4:
                raise ValueError
            rgba[k] = [float(v) for v in parts]
        except ValueError:
            raise InputError(f"{where}line {k + 2} must be four numbers 'r g b a', got {line.strip()!r}; "
                             f"fix it") from None
    return _from_rgba(rgba, where, unit_distance, "line", 2)


def _from_rgba(rgba, where, unit_distance, what, first):
    bad = np.flatnonzero(~np.isfinite(rgba).all(axis=1) | ((rgba < 0) | (rgba > 1)).any(axis=1))
    if len(bad):
        raise InputError(f"{where}{what} {bad[0] + first} has values outside 0..1 or not finite; "
                         f"give r g b a in 0..1")
    bad = np.flatnonzero(rgba[:, 3] >= 1)
    if len(bad):
        raise InputError(f"{where}{what} {bad[0] + first} has opacity 1, which is infinite extinction; "
                         f"lower it below 1 (e.g. 0.999)")
    n = len(rgba)
    return TransferFunction.from_opacity(np.arange(n) / (n - 1), rgba[:, :3], rgba[:, 3],
                                         unit_distance=1.0 if unit_distance is None else unit_distance,
                                         _where=where)


def _1dt_text(tf, u, samples):
    lo, hi = tf.domain
    if samples is None:
        uniform = np.linspace(lo, hi, len(tf.scalars))
        on_grid = (tf.scalars[0] == lo and tf.scalars[-1] == hi
                   and np.allclose(tf.scalars, uniform, rtol=0, atol=1e-12 * (hi - lo)))
        samples = len(tf.scalars) if on_grid else 256
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise InputError(f"samples must be an integer >= 2, got {samples!r}")
    col, ext = tf.sample(samples)
    alpha = -np.expm1(-ext * u)
    rows = [f"{samples}"] + [" ".join(repr(float(v)) for v in (*c, a)) for c, a in zip(col, alpha)]
    return "\n".join(rows) + "\n"


# ----------------------------------------------------------------------------- PNG strip
def _read_png(p, where, unit_distance):
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{where}cannot be read ({reason(e)}); check the path "
                         "and permissions") from None
    if data[:8] != png.SIGNATURE or len(data) < 33 or data[12:16] != b"IHDR":
        raise InputError(f"{where}is not a PNG file; give an RGBA PNG strip")
    if data[24] == 16:  # IHDR bit depth: Pillow cannot read 16-bit colour, our codec can
        row = _png16_first_row(data, where)
    else:
        try:
            with Image.open(p) as im:
                if "A" not in im.getbands() and "transparency" not in im.info:
                    raise InputError(f"{where}has no alpha channel (mode {im.mode}); save the strip as RGBA")
                row = np.asarray(im.convert("RGBA"))[0].astype(np.float64) / 255.0
        except InputError:
            raise
        except Exception as e:  # Pillow raises many types for broken files
            raise InputError(f"{where}cannot be decoded as PNG ({reason(e)}); re-save it as an RGBA PNG") from None
    if len(row) < 2:
        raise InputError(f"{where}is {len(row)} pixel(s) wide but a TF needs at least 2; use a wider strip")
    return _from_rgba(row, where, unit_distance, "pixel column", 0)


def _png16_first_row(data, where):
    """First row of a 16-bit grey+alpha or RGBA PNG as (W, 4) floats in 0..1."""
    pixels, _ = png.decode(data, where=where.strip().rstrip(":"))
    if pixels.shape[2] not in (2, 4):
        raise InputError(f"{where}has no alpha channel; save the strip as RGBA")
    px = pixels[0].astype(np.float64) / 65535.0
    if px.shape[1] == 2:
        px = np.column_stack([px[:, 0], px[:, 0], px[:, 0], px[:, 1]])
    return px


# ----------------------------------------------------------------------------- CSV
def _read_csv(body, where, unit_distance):
    rows = [(k + 1, line) for k, line in enumerate(body.splitlines())
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{where}is empty; give a header 'scalar,r,g,b,extinction' and rows")
    head_no, head = rows[0]
    cols = [c.strip().lower() for c in head.split(",")]
    if cols not in (["scalar", "r", "g", "b", "extinction"], ["scalar", "r", "g", "b", "opacity"]):
        raise InputError(f"{where}line {head_no} must be the header 'scalar,r,g,b,extinction' or "
                         f"'scalar,r,g,b,opacity', got {head.strip()!r}; fix it")
    vals = np.empty((len(rows) - 1, 5))
    for k, (no, line) in enumerate(rows[1:]):
        try:
            parts = [float(v) for v in line.split(",")]
            if len(parts) != 5:
                raise ValueError
        except ValueError:
            raise InputError(f"{where}line {no} must be five numbers, got {line.strip()!r}; fix it") from None
        vals[k] = parts
    lines = [no for no, _ in rows[1:]]
    if len(vals) < 2:
        raise InputError(f"{where}has {len(vals)} data row(s) but a TF needs at least 2; add rows")
    bad = np.flatnonzero(~np.isfinite(vals).all(axis=1))
    if len(bad):
        raise InputError(f"{where}line {lines[bad[0]]} has NaN or infinite values; give finite numbers")
    bad = np.flatnonzero(np.diff(vals[:, 0]) <= 0)
    if len(bad):
        raise InputError(f"{where}line {lines[bad[0] + 1]} has a scalar not greater than the line before; "
                         f"sort the rows and remove duplicates")
    bad = np.flatnonzero(((vals[:, 1:4] < 0) | (vals[:, 1:4] > 1)).any(axis=1))
    if len(bad):
        raise InputError(f"{where}line {lines[bad[0]]} has a colour outside 0..1; give linear RGB in 0..1")
    if cols[4] == "extinction":
        bad = np.flatnonzero(vals[:, 4] < 0)
        if len(bad):
            raise InputError(f"{where}line {lines[bad[0]]} has negative extinction; give values >= 0 per world unit")
        return TransferFunction(vals[:, 0], vals[:, 1:4], vals[:, 4], _where=where)
    bad = np.flatnonzero((vals[:, 4] < 0) | (vals[:, 4] >= 1))
    if len(bad):
        raise InputError(f"{where}line {lines[bad[0]]} has opacity {vals[bad[0], 4]:g} outside [0, 1); "
                         f"lower it below 1 (1 is infinite extinction)")
    return TransferFunction.from_opacity(vals[:, 0], vals[:, 1:4], vals[:, 4],
                                         unit_distance=1.0 if unit_distance is None else unit_distance,
                                         _where=where)


def _csv_text(tf):
    rows = ["# extinction per world unit; colour linear RGB 0..1", "scalar,r,g,b,extinction"]
    rows += [",".join(repr(float(v)) for v in (s, *c, t)) for s, c, t in zip(tf.scalars, tf.colors, tf.extinction)]
    return "\n".join(rows) + "\n"
