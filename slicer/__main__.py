"""``python -m slicer``: the slicer command line."""
import os
import sys

try:
    from .cli import main

    status = main()
except KeyboardInterrupt:        # Ctrl-C while still importing
    print("slicer: interrupted; nothing was written", file=sys.stderr)
    status = 130
if status == 130:
    # Already reported in one line; CPython may re-raise the SIGINT at exit (see preint's
    # __main__), so leave with the promised status.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)
sys.exit(status)
