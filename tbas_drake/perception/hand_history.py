"""The hand poses of the last few updates, to pair a camera frame with the
hand at that frame's time: the observations read at an update are the
previous frame's, so the hand pose read with them is one frame late.

A history is two arrays: times (K,) (NaN where empty) and poses (K, 3), X_WG
as (x, y, φ). CcaContingency and BodySchemaSystem each keep one in their
state.
"""

import numpy as np

# Updates remembered: a frame is paired within a few updates of its time.
HAND_HISTORY_SIZE = 6
# (x, y, φ): the first entries of hand_state.
HAND_POSE_SIZE = 3
# A frame's time and an update's are the same instant within this.
_SAME_TIME_S = 1e-6


def empty_hand_history() -> tuple[np.ndarray, np.ndarray]:
    """(times, poses) with no pose remembered."""
    return (
        np.full(HAND_HISTORY_SIZE, np.nan),
        np.zeros((HAND_HISTORY_SIZE, HAND_POSE_SIZE)),
    )


def remember_hand(
    times: np.ndarray, poses: np.ndarray, hand_pose: np.ndarray, t: float
):
    """The hand at time t, over the oldest entry (in place: the caller owns
    the arrays)."""
    # An empty (NaN) entry is the oldest. (np.nan_to_num, which says so
    # in one call, costs more than the rest of the update; with every
    # time finite it changes nothing.)
    empty = np.isnan(times)
    if empty.any():
        oldest = int(empty.argmax())
    elif np.isfinite(times).all():
        oldest = int(times.argmin())
    else:
        oldest = int(np.argmin(np.nan_to_num(times, nan=-np.inf)))
    times[oldest] = t
    poses[oldest] = hand_pose


def hand_pose_at(
    times: np.ndarray, poses: np.ndarray, t: float
) -> np.ndarray | None:
    """The hand pose remembered at time t (None when there is none)."""
    match = (np.abs(times - t) < _SAME_TIME_S).nonzero()[0]
    if not match.size:
        return None
    return poses[match[0]]
