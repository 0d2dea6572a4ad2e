"""The CPU ground truth: converged float64 renders in the box frame, as the renderer draws.

:func:`render_reference` (emission-absorption, lit or not), :func:`reference_mip`,
:func:`reference_iso`; Numba kernels in :mod:`slicer.reference.kernels`.  Layer rule:
docs/architecture.md (tests/test_layers.py): it imports only :mod:`preint`, :mod:`slicer.numeric`
and :mod:`slicer.model`, never the planner or the GL code it is the ground truth for.
"""
from slicer.reference.rays import NotConvergedWarning, reference_iso, reference_mip, render_reference

__all__ = ["render_reference", "reference_mip", "reference_iso", "NotConvergedWarning"]
