"""``python -m slicer``: the slicer command line."""
import sys

from .cli import main

sys.exit(main())
