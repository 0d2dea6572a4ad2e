"""``python3 -m preint``: the same as the ``preint`` command."""
import os
import sys

try:
    from .cli import main

    status = main()
except KeyboardInterrupt:        # Ctrl-C while still importing
    print("preint: interrupted; nothing was written", file=sys.stderr)
    status = 130
if status == 130:
    # Interrupted (Ctrl-C), already reported in one line.  Under ``-m`` CPython may still
    # re-raise the SIGINT at exit (a KeyboardInterrupt seen by code that Numba ran marks
    # it "unhandled"), so leave with the status the message promised.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)
sys.exit(status)
