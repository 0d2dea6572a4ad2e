"""preint: exact pre-integrated lookup tables for the emission-absorption model.

Public API: :class:`TransferFunction`, :func:`load_tf`, :func:`save_tf`,
:func:`get_preset`, :func:`list_presets`, :func:`bake`, :func:`bake_arrays`,
:func:`bake_lit_arrays` and :class:`PreintTable` (the last four load :mod:`preint.table`,
and with it Numba, on first use).
"""
from .errors import InputError
from .presets import get_preset, list_presets
from .tfio import load_tf, save_tf
from .transfer import TransferFunction, percentile_range, resolve_domain
from .version import __version__

__all__ = ["TransferFunction", "percentile_range", "resolve_domain", "load_tf", "save_tf", "get_preset",
           "list_presets", "bake", "PreintTable", "bake_arrays", "bake_lit_arrays", "InputError",
           "__version__"]

_LAZY = ("bake", "bake_arrays", "bake_lit_arrays", "PreintTable")


def __getattr__(name):
    # Lazy so that reading a TF or `preint presets` does not pay for importing Numba.
    if name in _LAZY:
        from . import table  # deferred: preint.table compiles its kernels with Numba

        return getattr(table, name)
    raise AttributeError(f"module 'preint' has no attribute {name!r}")
