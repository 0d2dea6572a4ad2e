"""Atomic output files: they appear complete or not at all, and a killed writer leaves nothing.

On Linux the data goes into an unnamed file (``O_TMPFILE``) in the target's directory, which
the kernel frees if the process dies; only a finished file gets a name, by
``linkat(/proc/self/fd/N, name, AT_SYMLINK_FOLLOW)``.  That link fails if ``name`` exists,
even as a dangling symlink: an atomic "create only if absent", so of two writers racing for
the same new name exactly one wins.  With ``force`` the file is linked under a random
temporary name and renamed over the target (a kill in between, a microsecond window, leaves
that name behind).

Elsewhere (other systems, file systems without ``O_TMPFILE``, or writers that need a real
name with the target's suffix: ``named=True``) the data goes into a hidden temporary
``.NAME.<hex>.tmp.SUFFIX`` beside the target, removed on any exception, at exit and on
SIGTERM; create-if-absent then uses ``link`` (or ``O_EXCL``), never check-then-rename.
"""
from __future__ import annotations

import atexit
import contextlib
import errno
import os
import secrets
import signal
import stat
import threading
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_path", "check_writable"]

#: Whether unnamed temporaries (Linux ``O_TMPFILE``, reached through ``/proc/self/fd``) are available.
HAVE_TMPFILE = hasattr(os, "O_TMPFILE") and os.path.isdir("/proc/self/fd")
_pending = set()             # named temporaries to remove on exit or SIGTERM
_lock = threading.Lock()
_previous_sigterm = None
_installed = False


@contextlib.contextmanager
def atomic_path(path, *, force=False, named=False):
    """Yield a path to write the output to; it becomes ``path`` only on success.

    Parameters
    ----------
    path : str or Path
        The final output file.
    force : bool
        Replace an existing ``path``.  Without it an existing file (or a dangling
        symlink) is an :class:`InputError`, raised before any work and again, atomically,
        when the output is put in place (another writer may have created it meanwhile).
    named : bool
        Yield a real file name beside the target with the target's suffix (for writers
        that pick a format by suffix or need a name, e.g. video encoders).  Otherwise, on
        Linux, the yielded path is ``/proc/self/fd/N`` of an unnamed file: open it for
        writing (``open(tmp, "wb")``), and give writers their format explicitly.

    The file is created like a plain ``open()`` would (mode 0666 less the umask).  On any
    exception, including KeyboardInterrupt, nothing is left and ``path`` is untouched; an
    ``OSError`` while writing (full disk, ...) becomes an :class:`InputError` naming ``path``.
    """
    path = Path(path)
    check_writable(path, force=force)
    if HAVE_TMPFILE and not named:
        try:
            fd = os.open(path.parent, os.O_TMPFILE | os.O_WRONLY, 0o666)
        except OSError as e:
            if e.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL, errno.ENOENT):
                raise _output_error(path, e) from None
            fd = None        # this file system has no O_TMPFILE
        if fd is not None:
            try:
                with _write_errors(path):
                    yield Path(f"/proc/self/fd/{fd}")
                _link_fd(fd, path, force)
            finally:
                os.close(fd)
            return
    tmp = _named_temporary(path)
    try:
        with _write_errors(path):
            yield tmp
        _place_named(tmp, path, force)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        with _lock:
            _pending.discard(str(tmp))


def check_writable(path, *, force=False):
    """Raise :class:`InputError` unless ``path`` may be written (call before long work).

    Checks that the directory exists and is writable, that ``path`` is not a directory,
    and, without ``force``, that nothing (not even a dangling symlink) is there.
    """
    path = Path(path)
    parent = path.parent
    if os.path.isdir(path):
        raise InputError(f"output path {str(path)!r} is a directory; give a file name")
    if not parent.is_dir():
        raise InputError(f"output directory {str(parent)!r} does not exist; create it first")
    if os.path.lexists(path):
        if not force:
            what = "is a dangling symlink" if not path.exists() else "already exists"
            raise InputError(f"output file {str(path)!r} {what}; pass --force (force=True) to replace it")
        mode = os.lstat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
            raise InputError(f"output path {str(path)!r} is not a regular file; give another name")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"output directory {str(parent)!r} is not writable; choose another directory "
                         "or fix its permissions")


@contextlib.contextmanager
def _write_errors(path):
    """A failed write (full disk, file-size limit, I/O error) as one InputError naming ``path``."""
    try:
        yield
    except InputError:
        raise
    except OSError as e:
        raise _output_error(path, e) from None


def _output_error(path, e):
    reason = e.strerror or str(e) or type(e).__name__
    return InputError(f"cannot write output file {str(path)!r} ({reason}); check the directory, "
                      "its permissions and free space")


def _exists_error(path):
    return InputError(f"output file {str(path)!r} was created by someone else while this one was "
                      "being written; pass --force (force=True) to replace it, or choose another name")


def _link_fd(fd, path, force):
    """Give the unnamed file ``fd`` the name ``path`` (see the module docstring)."""
    dir_fd = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        source = f"/proc/self/fd/{fd}"
        if not force:
            try:
                os.link(source, path.name, dst_dir_fd=dir_fd, follow_symlinks=True)
            except FileExistsError:
                raise _exists_error(path) from None
            except OSError as e:
                raise _output_error(path, e) from None
            return
        while True:
            tmp_name = f".{path.name}.{secrets.token_hex(6)}.tmp"
            try:
                os.link(source, tmp_name, dst_dir_fd=dir_fd, follow_symlinks=True)
                break
            except FileExistsError:
                continue
            except OSError as e:
                raise _output_error(path, e) from None
        try:
            os.rename(tmp_name, path.name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp_name, dir_fd=dir_fd)
            raise
    finally:
        os.close(dir_fd)


def _named_temporary(path):
    """Create ``.NAME.<hex>.tmp.SUFFIX`` beside ``path`` exclusively; remove it at exit/SIGTERM."""
    _install_cleanup()
    while True:
        tmp = path.parent / f".{path.stem}.{secrets.token_hex(6)}.tmp{path.suffix}"
        with _lock:
            _pending.add(str(tmp))
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            with _lock:
                _pending.discard(str(tmp))
        except OSError as e:
            with _lock:
                _pending.discard(str(tmp))
            raise _output_error(path, e) from None


def _place_named(tmp, path, force):
    if force:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path, follow_symlinks=False)       # atomic create-if-absent
    except FileExistsError:
        raise _exists_error(path) from None
    except OSError:
        # No hard links here (e.g. FAT): reserve the name exclusively, then rename over it.
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            raise _exists_error(path) from None
        os.replace(tmp, path)


def _remove_pending():
    with _lock:
        names = list(_pending)
        _pending.clear()
    for name in names:
        with contextlib.suppress(OSError):
            os.unlink(name)


def _on_sigterm(signum, frame):
    _remove_pending()
    previous = _previous_sigterm
    if callable(previous):
        previous(signum, frame)
        return
    # Die of SIGTERM as the default action would (exit status, parent's view).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def _install_cleanup():
    """Once per process: remove named temporaries at exit and on SIGTERM (main thread only)."""
    global _previous_sigterm, _installed
    with _lock:
        if _installed or threading.current_thread() is not threading.main_thread():
            return
        _installed = True
    atexit.register(_remove_pending)
    try:
        previous = signal.getsignal(signal.SIGTERM)
        if previous is None or previous == signal.SIG_IGN:   # set from C code, or ignored: leave it
            return
        _previous_sigterm = previous
        signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError):
        return
