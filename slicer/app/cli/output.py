"""Where a ``slicer`` command writes: the output checked before any work, the background colour.

:func:`check_output` refuses a wrong suffix, an existing file without ``--force`` and a
directory that takes no new files, so that bad input costs nothing and never leaves a
half-written file (the writes themselves are atomic, :mod:`preint.atomic`).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from preint.atomic import check_writable
from preint.errors import InputError

from slicer.io import image

__all__ = ["check_output", "parse_background"]


def check_output(path, force, suffixes, what):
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


def parse_background(values):
    """--background: linear RGB (``R G B`` or ``#rrggbb``), or None for 'none' (transparent)."""
    if len(values) == 1 and values[0].lower() == "none":
        return None
    return image.parse_color(values, name="--background")
