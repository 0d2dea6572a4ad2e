"""``slicer.options`` is :mod:`slicer.model.options` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.model.options``.
"""
import sys

from slicer.model import options

sys.modules[__name__] = options
