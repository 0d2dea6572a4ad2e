"""Stored dtype vs the same values as float32: max abs image difference per mode (real-scans issue).

Prints one line per dtype (int16, int8 converted to int16, uint8, uint16, float32) with the
difference for 3d and 2d slicing in every compositing mode and for lit preint/riemann frames.
The data and TF are those of :mod:`benchmarks.dtype_cases`, on which ``tests/test_signed.py``
asserts ≤ 1e-4; this script reports the measured values.  Run: ``python3 -m benchmarks.bench_dtypes``.
"""
from __future__ import annotations

import numpy as np

from slicer import Lighting, Renderer, render
from slicer.model.options import COMPOSITING

from .dtype_cases import CAMERA, RANGES, dtype_pair, dtype_tf


def _diff(r, stored, as_float, tf, **options):
    a = render(stored, CAMERA, tf, renderer=r, **options).image
    b = render(as_float, CAMERA, tf, renderer=r, **options).image
    return float(np.abs(a - b).max())


def main():
    with Renderer() as r:
        for dtype, (lo, hi) in RANGES.items():
            stored, as_float = dtype_pair(dtype)
            cells = []
            for slicing in ("3d", "2d"):
                for comp in COMPOSITING:
                    if comp == "iso" and slicing == "2d":
                        continue                  # iso needs 3D slicing
                    tf = dtype_tf(lo, hi) if comp in ("over", "under") else None
                    iso = {"iso": 0.5 * (lo + hi)} if comp == "iso" else {}
                    d = _diff(r, stored, as_float, tf, compositing=comp, slicing=slicing, slices=20,
                              table_size=64, scalar_range=None if tf is not None else (lo, hi), **iso)
                    cells.append(f"{slicing}/{comp} {d:.1e}")
            for method in ("preint", "riemann"):
                d = _diff(r, stored, as_float, dtype_tf(lo, hi), method=method, slices=20,
                          table_size=64, lighting=Lighting())
                cells.append(f"lit-{method} {d:.1e}")
            print(f"{dtype}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
