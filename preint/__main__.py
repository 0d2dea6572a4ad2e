"""``python3 -m preint``: the same as the ``preint`` command."""
import sys

from .errors import leave

try:
    from .cli import main

    status = main()
except KeyboardInterrupt:        # Ctrl-C while still importing
    print("preint: interrupted; nothing was written", file=sys.stderr)
    status = 130
leave(status)
