"""``slicer.distributed`` is :mod:`slicer.engine.distributed` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.engine.distributed``.
"""
import sys

from slicer.engine import distributed

sys.modules[__name__] = distributed
