"""The OpenGL layer: context, limits, shader sources and variants, textures and table caches,
draw passes and blending, depth marks (termination, bound skipping), streamed windows.

The only layer below ``render`` that imports moderngl.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
