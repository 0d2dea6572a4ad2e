"""``slicer.image`` is :mod:`slicer.io.image` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.io.image``.
"""
import sys

from slicer.io import image

sys.modules[__name__] = image
