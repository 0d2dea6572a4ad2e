"""Atomic output files: write to a temporary file beside the target, then rename."""
from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

from .errors import InputError


@contextlib.contextmanager
def atomic_path(path, *, force=False):
    """Yield a temporary path to write to; it replaces ``path`` only on success.

    Parameters
    ----------
    path : str or Path
        The final output file.
    force : bool
        Overwrite an existing ``path``.  Without it an existing file is an
        :class:`InputError`, raised before any work is done.

    The temporary file lives in the target's directory (so the final
    ``os.replace`` is atomic on POSIX) and keeps the target's suffix (so
    writers that choose a format by suffix still work).  On any exception it
    is removed and ``path`` is left untouched.
    """
    path = Path(path)
    check_writable(path, force=force)
    # Created like a plain open() would (mode 0666 less the umask; mkstemp would give 0600),
    # exclusively, under a name no other writer picks.
    while True:
        tmp = path.parent / f".{path.stem}.{secrets.token_hex(6)}.tmp{path.suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_writable(path, *, force=False):
    """Raise :class:`InputError` unless ``path`` may be written (call before long work)."""
    path = Path(path)
    if path.exists() and not force:
        raise InputError(f"output file {str(path)!r} already exists; pass --force (force=True) to overwrite it")
    if path.is_dir():
        raise InputError(f"output path {str(path)!r} is a directory; give a file name")
    if not path.parent.is_dir():
        raise InputError(f"output directory {str(path.parent)!r} does not exist; create it first")
