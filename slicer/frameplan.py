"""``slicer.frameplan`` is :mod:`slicer.planning.frameplan` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.planning.frameplan``.
"""
import sys

from slicer.planning import frameplan

sys.modules[__name__] = frameplan
