"""95 % intervals for an evaluation's figures: Wilson's score interval for
a rate, a seeded percentile bootstrap for a median (the same draws on any
machine for the same values)."""

import math

import numpy as np

# The standard normal's 97.5 % point.
_Z95 = 1.959963984540054
# Bootstrap draws, and their generator's seed.
BOOTSTRAP_DRAWS = 2000
BOOTSTRAP_SEED = 0


def wilson(successes: int, n: int) -> tuple[float, float] | None:
    """The Wilson score 95 % interval of a rate, or None without cases."""
    if n == 0:
        return None
    p = successes / n
    denominator = 1 + _Z95**2 / n
    centre = (p + _Z95**2 / (2 * n)) / denominator
    half = _Z95 * math.sqrt(p * (1 - p) / n + _Z95**2 / (4 * n**2)) / (
        denominator)
    # Exactly 0 and 1 at the ends (rounding would leave 1e-17 off).
    return (0.0 if successes == 0 else max(0.0, centre - half),
            1.0 if successes == n else min(1.0, centre + half))


def bootstrap_median(values, seed: int = BOOTSTRAP_SEED):
    """(median, 2.5 %, 97.5 % of the bootstrap medians), or None."""
    values = np.asarray([v for v in values if v is not None], float)
    if not len(values):
        return None
    rng = np.random.default_rng(seed)
    medians = np.median(rng.choice(values, (BOOTSTRAP_DRAWS, len(values))),
                        axis=1)
    return (float(np.median(values)), float(np.percentile(medians, 2.5)),
            float(np.percentile(medians, 97.5)))
