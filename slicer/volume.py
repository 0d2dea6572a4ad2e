"""``slicer.volume``: the :class:`Volume` model (:mod:`slicer.model.volume`) and
:func:`load_volume` (:mod:`slicer.io.readers`), as before the layered layout
(docs/architecture.md).

This path is public (README, docs, notebooks) and stays; new code imports from the layers.
"""
from slicer.io.readers import DTYPE_NAMES, FORMATS, load_volume
from slicer.model.volume import *  # noqa: F401,F403 (the model's public names)
from slicer.model.volume import __all__ as _model_names

__all__ = [*_model_names, "load_volume", "FORMATS", "DTYPE_NAMES"]
