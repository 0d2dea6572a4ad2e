"""CPU numerics on node arrays: gradients, the cubic B-spline prefilter, unshearing.

The lowest layer of ``slicer`` (above ``preint``): numpy and Numba kernels, no slicer types.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
