"""``slicer.renderer`` is :mod:`slicer.engine.renderer` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.engine.renderer``.
"""
import sys

from slicer.engine import renderer

sys.modules[__name__] = renderer
