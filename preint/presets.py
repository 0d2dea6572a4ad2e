"""Built-in transfer functions, stored as preint JSON files in ``preint/presets/`` (package data)."""
from __future__ import annotations

import json
from importlib import resources

from .errors import InputError
from . import own_json

__all__ = ["get_preset", "list_presets"]


def _files():
    return {f.name[:-5]: f for f in resources.files("preint").joinpath("presets").iterdir()
            if f.name.endswith(".json")}


def list_presets():
    """Built-in preset names mapped to their one-line descriptions, sorted by name.

    Returns
    -------
    dict of str to str
    """
    return {name: json.loads(f.read_text(encoding="utf-8")).get("description", "")
            for name, f in sorted(_files().items())}


def get_preset(name):
    """The built-in transfer function ``name`` (see :func:`list_presets`).

    Returns
    -------
    TransferFunction
        With ``source = "preset:NAME"``.
    """
    files = _files()
    if name not in files:
        raise InputError(f"unknown preset {name!r}; choose one of {', '.join(sorted(files))}")
    doc = json.loads(files[name].read_text(encoding="utf-8"))
    tf = own_json.from_doc(doc, f"preset {name!r}: ", None)
    tf.source = f"preset:{name}"
    return tf
