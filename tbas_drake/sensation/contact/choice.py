"""Choosing the contact point at a solve: the line's crossings pruned with
what the state knows (the approach, the poses before the contact, the
previous choice) and, when none is consistent, the corners beside the
line."""

import numpy as np

from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.contact.geometry import polygon_geometry
from tbas_drake.sensation.contact.line import (
    line_polygon_candidates,
    near_line_corners,
)
from tbas_drake.sensation.contact.pruning import prune_candidates, twist_in_G
from tbas_drake.sensation.contact.state import SolverState

# The free-space history ends this long before the rise: the tool was then
# still clear of the object.
_CLEAR_BEFORE_RISE_S = 0.02


def _past_poses(s: SolverState, cfg: ContactLineSolverConfig) -> np.ndarray:
    """Hand poses (k, 3) from well before the rise back to the previous
    release (or history_duration_s, if that is nearer)."""
    rise_s = s.rising_s if s.rising_s is not None else s.last_solve_s
    start = rise_s - _CLEAR_BEFORE_RISE_S
    earliest = max(start - cfg.history_duration_s, s.last_release_s)
    times = s.history[:, 0]
    return s.history[(times < start) & (times > earliest), 1:]


def _continuity_anchor(
    s: SolverState, cfg: ContactLineSolverConfig
) -> np.ndarray | None:
    """The previous choice, once the impact transient has passed."""
    if s.onset_s is None or s.last_solve_s - s.onset_s < cfg.commit_after_s:
        return None
    return s.previous_G


def choose_point(
    s: SolverState,
    polygon,
    point_G,
    direction_G,
    hand_state,
    pose_W,
    hand_G,
    cfg: ContactLineSolverConfig,
    expected_G=None,
) -> None:
    """Candidates on the reference line, pruned (and, when none is
    consistent, the corners beside the line); updates `s`."""
    polygon = polygon_geometry(polygon).ccw
    candidates = line_polygon_candidates(polygon, point_G, direction_G)
    # The corners beside the line need the object's size.
    try_corners = cfg.pruning.object_radius_m is not None
    s.num_candidates = len(candidates)
    s.candidates_G = np.array([c.point_G for c in candidates]).reshape(
        -1, 2
    )
    if not candidates and not try_corners:
        s.num_survivors = 0
        return
    twists = [twist_in_G(hand_state)]
    if s.approach_twist_G is not None:
        twists.append(s.approach_twist_G)
    past = _past_poses(s, cfg)
    anchor = _continuity_anchor(s, cfg)

    def prune(points, strict=False):
        return prune_candidates(
            polygon,
            points,
            s.line_force_G,
            twists_G=twists,
            pose_W=pose_W,
            past_poses_W=past,
            previous_G=anchor,
            hand_G=hand_G,
            expected_G=expected_G,
            config=cfg.pruning,
            strict=strict,
        )

    result = prune(candidates)
    if try_corners and (result.chosen is None or result.skipped):
        # No crossing is consistent with the contact: the line may have
        # passed beside the corner that touched.
        corners = near_line_corners(
            polygon,
            point_G,
            direction_G,
            cfg.pruning.near_line_m,
            s.line_force_G,
        )
        beside = prune(corners, strict=True)
        if beside.chosen is not None:
            result = beside
            s.num_candidates += len(corners)
            s.candidates_G = np.vstack(
                [s.candidates_G, [c.point_G for c in corners]]
            )
    s.num_survivors = len(result.survivors)
    if result.chosen is not None:
        s.previous_G = result.chosen.point_G.copy()
        s.face_index = result.chosen.face_index
