"""Table size chosen per transfer function from its features (``table_size="auto"``).

A pre-integration table samples the TF at ``n`` points of its domain and interpolates
linearly between them along the front and back axes.  Where the TF changes over less than a
few samples (a narrow peak of extinction or emission) that interpolation dominates the
table's error: measured per lookup (``benchmarks/bench_table_error.py``, docs/fidelity.md)
the ``spikes`` preset (peaks 3/255 wide) errs by 0.25 at n = 256, 0.097 at 512 and 0.026 at
1024, while a smooth ramp errs by 5.5e-5 at 256.  So the size follows the TF's narrowest
feature: the shortest interval between neighbouring control points over which colour or
extinction changes, as a fraction of the domain, gets at least :data:`SAMPLES_PER_FEATURE`
samples.  The size is a power of two in ``[MIN_AUTO_SIZE, MAX_AUTO_SIZE]``: smooth TFs keep
256 (no change, no extra bake time); the cap keeps the bake and the texture bounded.  Larger
tables get fewer lengths (:func:`auto_lengths`): the length axis interpolates optical depth,
which is linear in length, and adds 2.4e-6 at 8 lengths.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["auto_table_size", "auto_lengths", "narrowest_feature", "MIN_AUTO_SIZE", "MAX_AUTO_SIZE",
           "SAMPLES_PER_FEATURE", "MAX_AUTO_TEXELS"]

#: The smallest and largest size ``table_size="auto"`` picks.
MIN_AUTO_SIZE = 256
MAX_AUTO_SIZE = 1024
#: Samples across the narrowest feature (a peak 3/255 wide then gets 1024 samples: 12 per peak).
SAMPLES_PER_FEATURE = 4
#: ``n² L`` at most (8 Mi texels of RGBA32F = 128 MiB): 1024 samples get 8 lengths.
MAX_AUTO_TEXELS = 2 ** 23
#: The fewest lengths :func:`auto_lengths` leaves.
MIN_AUTO_LENGTHS = 8


def narrowest_feature(tf) -> float | None:
    """Shortest control-point interval, as a fraction of ``tf.domain``, over which the TF changes.

    Only intervals that reach into the domain count (the table covers the domain alone);
    "changes" means extinction or premultiplied colour (``c τ``) differs at its ends.
    None for a TF that is constant over its domain.
    """
    s = np.asarray(tf.scalars, np.float64)
    lo, hi = (float(v) for v in tf.domain)
    t = (s - lo) / (hi - lo)
    tau = np.asarray(tf.extinction, np.float64)
    values = np.column_stack([tau, np.asarray(tf.colors, np.float64) * tau[:, None]])
    changes = np.abs(np.diff(values, axis=0)).max(axis=1) > 1e-12 * max(values.max(), 1e-300)
    inside = (t[1:] > 0.0) & (t[:-1] < 1.0)
    gaps = np.diff(t)[changes & inside]
    return float(gaps.min()) if gaps.size else None


def auto_table_size(tf) -> tuple[int, str]:
    """``(n, why)``: the table size for ``tf`` (see the module docstring) and a one-line reason."""
    gap = narrowest_feature(tf)
    if gap is None:
        return MIN_AUTO_SIZE, "auto: the TF is constant over its domain"
    want = SAMPLES_PER_FEATURE / gap
    n = MIN_AUTO_SIZE
    while n < want and n < MAX_AUTO_SIZE:
        n *= 2
    capped = " (capped)" if want > MAX_AUTO_SIZE else ""
    return n, (f"auto: narrowest TF feature {gap:.3g} of the domain, "
               f"{SAMPLES_PER_FEATURE} samples across it need {math.ceil(want)}{capped}")


def auto_lengths(size, length_samples) -> int:
    """Lengths for an auto-sized table: ``length_samples``, fewer where ``n² L`` would pass the cap."""
    fit = MAX_AUTO_TEXELS // (int(size) ** 2)
    return int(max(min(int(length_samples), fit), min(MIN_AUTO_LENGTHS, int(length_samples))))
