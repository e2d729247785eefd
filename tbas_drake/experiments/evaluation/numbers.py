"""The numbers of records: which values count (finite numbers, not
booleans), and their median."""

import math
import statistics


def is_finite_number(value) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def median_of(values):
    """The median of the finite numbers among `values`, or None."""
    values = [float(v) for v in values if is_finite_number(v)]
    return statistics.median(values) if values else None
