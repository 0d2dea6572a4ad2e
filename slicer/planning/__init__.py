"""GL-free frame planning: the box frame, slice planes and proxy geometry, clipping, bricks,
adaptive spacing, block renders, levels of detail.

Builds on ``model``; no GL (``slicer.plan(...)`` works without a device).

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
