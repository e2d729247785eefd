"""Choosing a tool: from an object's outline seen from above,
how well it would retrieve the hidden target, where to grip it, and which
object to take.

The score of an object held at a grip is `pull_probability`: the belief's
mass (or, with no belief, the share of the screen's area) within the
object's pull reach, the planner's own (tool_function.pull_reach_m), 0 for
an object no face of which holds a target. The choice maximises it; ties
(scores within core.ties' resolution) go to the longer pull reach (a
margin for a belief that is off), then the wider sweep, then the lower
index (the grip's in grip_points' order, the object's in the caller's).
An object that cannot pull has reach 0, so it is never chosen while one
that can is offered. Pure functions; the arm and the target are the
robot's own models (ChoiceSetup), nothing of the world.
"""

from dataclasses import dataclass
import math

import numpy as np

from tbas_drake.action.planner.estimates import cell_centers
from tbas_drake.action.tool_function import (
    DEFAULT_SETUP,
    ChoiceSetup,
    Grip,
    grip_points,
    outline_in_G,
    pull_reach_m,
    screen_area_within,
    sweep_width_m,
)
from tbas_drake.core.messages import Likelihood
from tbas_drake.core.ties import rank_key


@dataclass(frozen=True)
class ToolScore:
    """What the choice predicts of an object held at `grip`:
    `pull_reach_m` (0: no face holds a target), `pull_probability` (the
    belief's mass within it), `sweep_width_m` and `score` (the number the
    choice maximises: pull_probability)."""

    grip: Grip
    pull_reach_m: float
    pull_probability: float
    sweep_width_m: float
    score: float

    @property
    def can_pull(self) -> bool:
        return self.pull_reach_m > 0.0


def pull_probability(reach_m: float, belief: Likelihood | None,
                     setup: ChoiceSetup = DEFAULT_SETUP) -> float:
    """The probability that the target's centre lies within `reach_m` of
    the base: of the likelihood's mass (normalised over its grid; cell
    centres count), or with no belief (None, the prior: uniform over the
    screen's area), the share of the screen's area within it."""
    if reach_m <= 0.0:
        return 0.0
    if belief is None:
        (x0, x1), (y0, y1) = setup.blinder_x, setup.blinder_y
        total = (x1 - x0) * (y1 - y0)
        return screen_area_within(reach_m, setup.blinder_x,
                                  setup.blinder_y) / total
    probability = np.asarray(belief.probability, float)
    total = float(probability.sum())
    if not probability.size or total <= 0.0:
        return 0.0
    cx, cy = cell_centers(belief)
    return float(probability[np.hypot(cx, cy) <= reach_m].sum()) / total


def score_outline(outline, belief: Likelihood | None, grip: Grip,
                  setup: ChoiceSetup = DEFAULT_SETUP) -> ToolScore:
    """The prediction for the object whose outline (n × 2, in its own
    frame O, as seen from above) is held at `grip` (see the module's
    docstring for the score)."""
    outline_G = outline_in_G(outline, grip)
    reach = pull_reach_m(outline_G, setup)
    probability = pull_probability(reach, belief, setup)
    return ToolScore(grip, reach, probability, sweep_width_m(outline_G),
                     probability)


def rank(score: ToolScore) -> tuple:
    """The choice's key, larger better: the score, then the pull reach,
    then the sweep's width, each to core.ties' resolution (the caller's
    order decides among equal keys)."""
    return (rank_key(score.score), rank_key(score.pull_reach_m),
            rank_key(score.sweep_width_m))


def _first_best(scores: list[ToolScore]) -> int:
    """The index of the first score of the largest rank."""
    keys = [rank(s) for s in scores]
    best = max(keys)
    return keys.index(best)


def best_grip(outline, belief: Likelihood | None,
              setup: ChoiceSetup = DEFAULT_SETUP, *,
              grips=None) -> ToolScore:
    """The best of the candidate grips (default grip_points') by rank
    (ties: the first in their order)."""
    grips = grip_points(outline) if grips is None else list(grips)
    if not grips:
        raise ValueError("best_grip: no grip to choose from")
    scores = [score_outline(outline, belief, grip, setup) for grip in grips]
    return scores[_first_best(scores)]


def choose_object(outlines, belief: Likelihood | None,
                  setup: ChoiceSetup = DEFAULT_SETUP, *,
                  grips=None) -> tuple[int, list[ToolScore]]:
    """(index, scores): the object to take, and each object's ToolScore at
    its best grip (or at `grips[i]` where given and not None): the highest
    rank, ties to the lower index."""
    if not len(outlines):
        raise ValueError("choose_object: no objects to choose from")
    grips = [None] * len(outlines) if grips is None else list(grips)
    if len(grips) != len(outlines):
        raise ValueError(f"choose_object: {len(grips)} grips for "
                         f"{len(outlines)} objects")
    scores = [best_grip(outline, belief, setup) if grip is None
              else score_outline(outline, belief, grip, setup)
              for outline, grip in zip(outlines, grips)]
    return _first_best(scores), scores


def describe(score: ToolScore) -> str:
    """One line for a log: the grip and the figures."""
    x, y = score.grip.point_O
    return (f"grip ({x:.3f}, {y:.3f}) at "
            f"{math.degrees(score.grip.angle_rad):.1f}°: pull reach "
            f"{score.pull_reach_m:.3f} m, p {score.pull_probability:.3f}, "
            f"sweep {score.sweep_width_m:.3f} m")
