"""The data, TF and camera of the stored-dtype comparison (real-scans issue).

``tests/test_signed.py`` asserts on them and :mod:`benchmarks.bench_dtypes` reports the
measured differences, so both read the same cases from here.
"""
from __future__ import annotations

import numpy as np

from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.volume import Volume

SHAPE = (12, 13, 14)       # (nz, ny, nx)
# Whole ranges of each dtype; int8 is converted to int16 on load (the same path).
RANGES = {"int16": (-32768, 32767), "int8": (-128, 127), "uint8": (0, 255),
          "uint16": (0, 65535), "float32": (-3.0e4, 3.0e4)}


def dtype_values(dtype):
    """A smooth field spanning the dtype's whole range, exactly representable in it and in float32."""
    lo, hi = RANGES[dtype]
    z, y, x = np.meshgrid(*(np.linspace(0, 1, n) for n in SHAPE), indexing="ij")
    f = 0.5 + 0.5 * np.sin(2.5 * x + 1.3 * y - 0.7) * np.cos(1.7 * z + 0.4)
    f = (f - f.min()) / (f.max() - f.min())
    v = lo + f * (hi - lo)
    if dtype != "float32":
        v = np.rint(v)
    v.flat[0], v.flat[-1] = lo, hi          # the extremes themselves
    return v.astype(dtype)


def dtype_tf(lo, hi):
    return TransferFunction([lo, 0.5 * (lo + hi), hi],
                            [[0.9, 0.2, 0.1], [0.2, 0.9, 0.3], [0.2, 0.3, 1.0]],
                            [0.02, 0.3, 0.1])


def dtype_pair(dtype):
    v = dtype_values(dtype)
    stored = Volume(v, spacing=(1.0, 1.1, 1.3))
    as_float = Volume(v.astype(np.float32), spacing=(1.0, 1.1, 1.3))
    return stored, as_float


CAMERA = Camera.fit((13.0, 13.2, 14.3), width=40, height=36, azimuth=33, elevation=21)
