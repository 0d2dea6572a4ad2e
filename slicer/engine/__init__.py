"""The renderer: ``Renderer`` ties a frame's plan, GPU resources and passes together;
``distributed`` renders blocks on a Dask cluster.

Layer rule: docs/architecture.md (enforced by tests/test_layers.py).
"""
