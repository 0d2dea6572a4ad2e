"""``python -m slicer``: the slicer command line."""
import sys

from preint.errors import leave

try:
    from slicer.app.cli import main

    status = main()
except KeyboardInterrupt:        # Ctrl-C while still importing
    print("slicer: interrupted; nothing was written", file=sys.stderr)
    status = 130
leave(status)
