"""Ties decided by a stated rule, not by the last bits of floating point.

Mirror faces of a symmetric tool, twin faces of the F or the cells of a
flat prior score the same in exact arithmetic; computed, they differ in the
last bits, and those differ between CPUs (SIMD widths, fused multiply-add).
An argmax or a sort over such scores would then choose differently on
another machine. Here scores within a relative `RESOLUTION` tie, and among
tied items the first in the caller's order wins (each caller states what
its order is)."""

import numpy as np

# Far above rounding error (1e-16 relative), far below a real difference.
RESOLUTION = 1e-9


def first_max(values, resolution: float = RESOLUTION) -> int:
    """Index of the first value within `resolution` (relative) of the
    largest."""
    values = np.asarray(values, dtype=float).ravel()
    best = float(values.max())
    return int(np.flatnonzero(values >= best - resolution * abs(best))[0])


def rank_key(score: float, resolution: float = RESOLUTION) -> int:
    """A sort key that equals for scores (of order one) within
    `resolution`, so a stable sort keeps the caller's order among them."""
    return round(float(score) / resolution)
