"""The hand-pose history that pairs a camera frame with the hand at its
time (CcaContingency and BodySchemaSystem keep one each)."""

import numpy as np

from tbas_drake.perception.hand_history import (
    HAND_HISTORY_SIZE,
    empty_hand_history,
    hand_pose_at,
    remember_hand,
)


def test_the_empty_history_holds_no_pose():
    times, poses = empty_hand_history()
    assert times.shape == (HAND_HISTORY_SIZE,) and np.isnan(times).all()
    np.testing.assert_array_equal(poses, np.zeros((HAND_HISTORY_SIZE, 3)))
    assert hand_pose_at(times, poses, 0.0) is None


def test_a_new_pose_fills_the_empty_entries_then_the_oldest():
    times, poses = empty_hand_history()
    for k in range(HAND_HISTORY_SIZE + 2):
        remember_hand(times, poses, np.array([k, 2.0 * k, 0.1]), 0.1 * k)
    # Times 0.0 and 0.1 were the oldest: 0.6 and 0.7 took their entries.
    np.testing.assert_allclose(sorted(times), 0.1 * np.arange(2, 8))
    assert hand_pose_at(times, poses, 0.0) is None
    np.testing.assert_array_equal(hand_pose_at(times, poses, 0.7),
                                  [7.0, 14.0, 0.1])
    # A frame time a rounding error off an update's is that update's.
    np.testing.assert_array_equal(hand_pose_at(times, poses, 0.3 + 1e-9),
                                  [3.0, 6.0, 0.1])
    assert hand_pose_at(times, poses, 0.35) is None
