"""What users run: the command line, the demo, the viewer window and its panels, the notebook
widget.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
