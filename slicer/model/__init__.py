"""The data model: volumes, cameras, option objects, frames and their info, lighting, lazy arrays.

No GL, no file formats, no frame planning: every other layer reads these types.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
