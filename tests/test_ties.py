"""The tie rule: scores equal but for the last bits choose by order."""

import numpy as np

from tbas_drake.core.ties import first_max, rank_key


def test_first_max_takes_the_first_of_values_equal_to_the_last_bits():
    flat = np.full(6, 1.0 / 3.0)
    flat[4] = np.nextafter(flat[4], 1.0)  # a last bit another CPU may give
    assert first_max(flat) == 0
    assert first_max([0.2, 0.5, 0.5 + 1e-3]) == 2  # a real difference


def test_rank_key_keeps_the_given_order_among_ties():
    scores = [0.7, 0.9, np.nextafter(0.9, 1.0), 0.9 - 1e-15, 0.95]
    order = sorted(range(len(scores)), key=lambda i: -rank_key(scores[i]))
    assert order == [4, 1, 2, 3, 0]
