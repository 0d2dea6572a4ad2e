"""``slicer.distributed`` is :mod:`slicer.render.distributed` (its home since the layered layout, docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports ``slicer.render.distributed``.
"""
import sys

from slicer.render import distributed

sys.modules[__name__] = distributed
