"""``slicer.lighting`` is :mod:`slicer.model.lighting` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.model.lighting``.
"""
import sys

from slicer.model import lighting

sys.modules[__name__] = lighting
