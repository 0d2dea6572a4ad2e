"""The error type for bad input, shared by both packages and their CLIs."""
import os
import signal
import sys
import threading


class InputError(ValueError):
    """Bad user input: a file, option or parameter that is wrong, with how to fix it.

    The message is one sentence that names the culprit (file, key, line or
    parameter), says what was wrong and how to fix it.  The CLIs print it on
    stderr and exit with status 2, without a traceback.
    """


def reason(exc):
    """A non-empty one-line reason for an exception, for "cannot be read (REASON)" messages.

    ``OSError`` gives its ``strerror``; exceptions without a message give their type name,
    so a message never shows an empty "()".
    """
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(str(text).split())


_SIGINT = {"seen": False}


def _on_sigint(signum, frame):
    _SIGINT["seen"] = True
    raise KeyboardInterrupt


def watch_sigint():
    """Record Ctrl-C (SIGINT still raises KeyboardInterrupt) for :func:`interrupted`.

    A library may turn the KeyboardInterrupt into another exception: Numba's compiler,
    interrupted on a first run, raises ``RuntimeError("no compiled object yet ...")``.
    CLIs call this first and report such an error as the interrupt it was.
    """
    _SIGINT["seen"] = False
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)


def interrupted(exc) -> bool:
    """True for a KeyboardInterrupt, or any exception raised after a SIGINT :func:`watch_sigint` saw."""
    return isinstance(exc, KeyboardInterrupt) or _SIGINT["seen"]


#: Exit status when the reader of stdout went away (128 + SIGPIPE, as a shell reports it).
BROKEN_PIPE = 141


def stdout_closed():
    """After a BrokenPipeError (``slicer info x | head -1``): send further output to devnull
    (so that the interpreter's final flush raises nothing) and return :data:`BROKEN_PIPE`."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):     # stdout is not a file (a capture): nothing to redirect
        pass
    finally:
        os.close(devnull)
    return BROKEN_PIPE


def ignore_sigint():
    """Ignore further Ctrl-C (main thread only): the command has finished or been interrupted,
    and a SIGINT during the interpreter's teardown would end it by the signal instead of its
    status (a finished turntable exited -2 instead of 0)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def leave(status):
    """End a ``python -m`` entry point with ``status``.

    130 (Ctrl-C, already reported in one line) leaves through ``os._exit``: under ``-m``
    CPython may re-raise the SIGINT at exit (a KeyboardInterrupt seen by code that Numba
    ran marks it "unhandled") and die of the signal instead of the promised status.  Any
    other status ignores further Ctrl-C first (:func:`ignore_sigint`).
    """
    ignore_sigint()
    if status == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(status)
