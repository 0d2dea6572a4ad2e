"""``slicer.notebook`` is :mod:`slicer.app.notebook` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.app.notebook``.
"""
import sys

from slicer.app import notebook

sys.modules[__name__] = notebook
