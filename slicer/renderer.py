"""``slicer.renderer`` is :mod:`slicer.render.renderer` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.render.renderer``.
"""
import sys

from slicer.render import renderer

sys.modules[__name__] = renderer
