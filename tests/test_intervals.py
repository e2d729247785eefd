"""The evaluation's intervals (experiments/evaluation/intervals.py) by
hand: Wilson's score interval, and the bootstrap of a median."""

import math

import numpy as np
import pytest

from tbas_drake.experiments.evaluation.intervals import (
    bootstrap_median,
    wilson,
)

Z = 1.959963984540054


def test_wilson_by_hand():
    assert wilson(0, 0) is None
    # 0 of 10: the upper end is z²/(n + z²).
    low, high = wilson(0, 10)
    assert low == 0.0 and high == pytest.approx(Z**2 / (10 + Z**2))
    assert wilson(10, 10) == (pytest.approx(10 / (10 + Z**2)), 1.0)
    # 5 of 10: centred on 1/2, half-width z·√(1/40 + z²/400)/(1 + z²/10).
    low, high = wilson(5, 10)
    half = Z * math.sqrt(0.025 + Z**2 / 400) / (1 + Z**2 / 10)
    assert (low, high) == (pytest.approx(0.5 - half), pytest.approx(0.5 + half))
    assert (round(low, 4), round(high, 4)) == (0.2366, 0.7634)


def test_the_bootstrap_median_is_seeded_and_brackets_the_median():
    values = np.random.default_rng(3).normal(5.0, 1.0, 41)
    median, low, high = bootstrap_median(values)
    assert median == np.median(values)
    assert low < median < high
    # The same draws every time; None among values and no values at all.
    assert bootstrap_median(list(values) + [None]) == (median, low, high)
    assert bootstrap_median([]) is None
    # One value: no spread.
    assert bootstrap_median([2.0]) == (2.0, 2.0, 2.0)
