"""``slicer.frameplan`` is :mod:`slicer.plan.frameplan` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.plan.frameplan``.
"""
import sys

from slicer.plan import frameplan

sys.modules[__name__] = frameplan
