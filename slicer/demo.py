"""``slicer.demo`` is :mod:`slicer.app.demo` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.app.demo``.
"""
import sys

from slicer.app import demo

sys.modules[__name__] = demo
