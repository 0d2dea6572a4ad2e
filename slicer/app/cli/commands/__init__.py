"""The ``slicer`` subcommands, one module each.

Each module has ``add_parser(subparsers, formatter)``, which adds its subcommand with the
option groups of :mod:`slicer.app.cli.options` it takes and its own options, and
``run(args) -> int``, which does the work and returns the exit status.
"""
from __future__ import annotations

from slicer.app.cli.commands import demo, info, movie, render, turntable, view

__all__ = ["COMMANDS"]

#: The subcommands by name, in the order ``slicer --help`` lists them.
COMMANDS = {"render": render, "turntable": turntable, "movie": movie, "demo": demo, "view": view,
            "info": info}
