"""Where volumes and pictures come from and go to: the file readers (``readers``), image files,
movies, annotations burned into pictures, synthetic test volumes.

Builds on ``model``; no GL, no frame planning.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
