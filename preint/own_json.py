"""preint's own transfer-function JSON (``"format": "preint-tf"``): document to TF and TF to text.

The format is described in :mod:`preint.tfio` and ``docs/transfer-functions.md``.  It has a
module of its own, below :mod:`preint.tfio` (files of every format) and :mod:`preint.presets`
(the built-in TFs, stored in this format), so that the two need not import each other.
"""
from __future__ import annotations

import json

import numpy as np

from .errors import InputError
from .transfer import TransferFunction

__all__ = ["finite_number", "from_doc", "to_text"]

_KEYS = {"format", "version", "name", "description", "domain", "domain_units", "units", "unit_distance",
         "points"}


def finite_number(v, where, what):
    """JSON value ``v`` as a float, or an :class:`InputError` naming ``where`` and ``what`` if not finite."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise InputError(f"{where}{what} must be a finite number, got {json.dumps(v)}; fix it")
    return float(v)


def from_doc(doc, where, unit_distance):
    """The transfer function of a parsed own-format document.

    Parameters
    ----------
    doc : object
        What ``json.loads`` gave for the file.
    where : str
        Prefix of every error message, naming the file or preset (e.g. ``"TF file 'a.json': "``).
    unit_distance : float or None
        World units the points' opacities refer to; None: the document's ``unit_distance``, else 1.

    Returns
    -------
    TransferFunction
    """
    if not isinstance(doc, dict):
        raise InputError(f"{where}the top level must be a JSON object; see docs/transfer-functions.md")
    if doc.get("format") != "preint-tf":
        raise InputError(f"{where}key 'format' must be \"preint-tf\", got {json.dumps(doc.get('format'))}; "
                         f"fix it or pass the right format")
    if doc.get("version") != 1:
        raise InputError(f"{where}key 'version' is {json.dumps(doc.get('version'))} but this preint reads "
                         f"version 1; convert the file or upgrade preint")
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise InputError(f"{where}unknown key {unknown[0]!r}; use only {', '.join(sorted(_KEYS))}")
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            raise InputError(f"{where}key {key!r} must be a string; fix it")
    if "units" in doc and not (isinstance(doc["units"], dict) and all(isinstance(v, str) for v in doc["units"].values())):
        raise InputError(f"{where}key 'units' must be an object of strings, e.g. "
                         f"{{\"extinction\": \"per world unit\"}}; fix it")
    u = unit_distance
    if u is None:
        u = finite_number(doc.get("unit_distance", 1.0), where, "key 'unit_distance'")
        if u <= 0:
            raise InputError(f"{where}key 'unit_distance' must be > 0 world units, got {u:g}; fix it")
    domain = None
    if "domain" in doc:
        d = doc["domain"]
        if not (isinstance(d, list) and len(d) == 2):
            raise InputError(f"{where}key 'domain' must be [lo, hi]; fix it")
        domain = [finite_number(v, where, "key 'domain'") for v in d]
    units = doc.get("domain_units", "data")
    if units not in ("data", "percentile"):
        raise InputError(f"{where}key 'domain_units' must be \"data\" or \"percentile\", got "
                         f"{json.dumps(units)}; fix it")
    if units == "percentile" and domain is None:
        raise InputError(f"{where}a percentile TF needs key 'domain' (two percentiles, e.g. [1, 99]); add it")
    pts = doc.get("points")
    if not isinstance(pts, list):
        raise InputError(f"{where}key 'points' is missing or not a list; give a list of "
                         f"{{\"s\", \"color\", \"extinction\"}} objects")
    if len(pts) < 2:
        raise InputError(f"{where}key 'points' has {len(pts)} point(s) but a TF needs at least 2; add points")
    s, col, ext = [], [], []
    for k, pt in enumerate(pts):
        at = f"{where}points[{k}]"
        if not isinstance(pt, dict):
            raise InputError(f"{at} must be an object with keys s, color and extinction (or opacity); fix it")
        extra = sorted(set(pt) - {"s", "color", "extinction", "opacity"})
        if extra:
            raise InputError(f"{at} has unknown key {extra[0]!r}; use s, color and extinction or opacity")
        for key in ("s", "color"):
            if key not in pt:
                raise InputError(f"{at} is missing key {key!r}; add it")
        if ("extinction" in pt) == ("opacity" in pt):
            raise InputError(f"{at} needs exactly one of 'extinction' (per world unit) or 'opacity' "
                             f"(per unit_distance); give one")
        c = pt["color"]
        if not (isinstance(c, list) and len(c) == 3):
            raise InputError(f"{at} key 'color' must be [r, g, b] in 0..1; fix it")
        s.append(finite_number(pt["s"], f"{at} key ", "'s'"))
        col.append([finite_number(v, f"{at} key ", "'color'") for v in c])
        if "extinction" in pt:
            ext.append(finite_number(pt["extinction"], f"{at} key ", "'extinction'"))
        else:
            a = finite_number(pt["opacity"], f"{at} key ", "'opacity'")
            if not 0 <= a < 1:
                raise InputError(f"{at} key 'opacity' is {a:g} but must be in [0, 1) (1 is infinite extinction); "
                                 f"lower it below 1 or give 'extinction'")
            ext.append(float(-np.log1p(-a) / u))
    return TransferFunction(s, col, ext, name=doc.get("name"), domain=domain, domain_units=units, _where=where)


def to_text(tf):
    """The own-format JSON text of ``tf`` (extinction stored exactly, so it reads back equal)."""
    doc = {"format": "preint-tf", "version": 1}
    if tf.name:
        doc["name"] = tf.name
    doc["domain"] = list(tf.domain)
    if tf.domain_units != "data":
        doc["domain_units"] = tf.domain_units
    doc["units"] = {"extinction": "per world unit", "color": "linear RGB 0..1"}
    doc["points"] = [{"s": float(s), "color": [float(v) for v in c], "extinction": float(t)}
                     for s, c, t in zip(tf.scalars, tf.colors, tf.extinction)]
    return _dump(doc)


def _dump(doc):
    # One key, and one point, per line as in the shipped presets: readable diffs; json writes
    # floats with repr, so they read back exactly.  "points" comes last.
    head = "".join(f"  {json.dumps(k)}: {json.dumps(v)},\n" for k, v in doc.items() if k != "points")
    points = ",\n".join(f"    {json.dumps(p)}" for p in doc["points"])
    return f'{{\n{head}  "points": [\n{points}\n  ]\n}}\n'
