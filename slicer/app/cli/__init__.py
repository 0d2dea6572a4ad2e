"""The ``slicer`` command line: render, turntable, movie, demo, view and info.

Every subcommand validates its options before any rendering starts and checks that the output
may be written (:func:`preint.atomic.check_writable`), so bad input costs nothing and never
leaves a half-written file.  Bad input (:class:`preint.errors.InputError`) and a missing OpenGL
driver (``slicer.gl.context.ContextError``) print one sentence on stderr and exit with status 2.
Heavy modules (Numba kernels, moderngl) are imported inside the commands that use them, so that
``--help`` and ``slicer info VOLUME`` load neither.

The package, as pip lays out its own: :mod:`~slicer.app.cli.types` (the number parser),
:mod:`~slicer.app.cli.options` (the option groups the commands share),
:mod:`~slicer.app.cli.scene` (parsed options made into a volume, a classification, sampling and
cameras), :mod:`~slicer.app.cli.report` and :mod:`~slicer.app.cli.output` (what is printed and
written), :mod:`~slicer.app.cli.animation` (turntable and movie frames) and one module per
subcommand under :mod:`slicer.app.cli.commands`.
"""
from __future__ import annotations

import argparse
import signal
import sys

from preint.errors import InputError, ignore_sigint, interrupted, stdout_closed, watch_sigint

from slicer.app.cli.commands import COMMANDS
from slicer.app.cli.options import UNITS_EPILOG
from slicer.app.cli.types import NEGATIVE_NUMBER

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage block is ``--help``'s job); exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message}; see {self.prog} --help\n")


def build_parser():
    """The ``slicer`` argument parser (subcommands render, turntable, movie, demo, view, info)."""
    formatter = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="slicer", formatter_class=formatter, epilog=UNITS_EPILOG,
        description="Render volumes by texture slicing with pre-integrated compositing.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS.values():
        command.add_parser(sub, formatter)
    for p in (parser, *sub.choices.values()):
        # Accept "-1e3" as a number, as argparse does "-1" and "-1.5" (python >= 3.13 does).
        p._negative_number_matcher = NEGATIVE_NUMBER
    return parser


def main(argv=None):
    """Run the ``slicer`` command line; returns the exit status (0 ok, 2 bad input, 130 Ctrl-C)."""
    command = "slicer"
    watch_sigint()
    try:
        args = build_parser().parse_args(argv)
        command = f"slicer {args.command}"
        status = COMMANDS[args.command].run(args) or 0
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
