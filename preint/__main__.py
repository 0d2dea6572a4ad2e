"""``python3 -m preint``: the same as the ``preint`` command."""
import sys

from .cli import main

sys.exit(main())
