"""``slicer.synthetic`` is :mod:`slicer.io.synthetic` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.io.synthetic``.
"""
import sys

from slicer.io import synthetic

sys.modules[__name__] = synthetic
