"""``slicer.gpu`` is :mod:`slicer.gl.gpu` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.gl.gpu``.
"""
import sys

from slicer.gl import gpu

sys.modules[__name__] = gpu
