"""Scoring an evaluation episode against ground truth: its right outcome
(from the pull-reach oracle), whether the target really came out, and the
episode's success.

An episode's right outcome is "retrieved" when its target lies within the
tool's pull reach (tool_pull_reach_m: pull_reach.pull_reach_m over the
arm's joint angles, independent of the planner's own reach), "not_found"
when there is no target. A target beyond the pull reach is a beyond-reach
case, counted apart: `not_found` is right there, and so is a true
retrieval (a first touch may have pushed the target within reach).
Between the pull reach and the touch reach (tool_reach_m: the bare hand's
reach plus the outline's farthest point) the tool can touch the target but
not pull it in. A "retrieved" counts only if the target's final position
(ground truth) is clear of the screen and within the bare hand's reach,
and no episode whose target left the table or was knocked over
(`target_off_table`, `target_tipped` in the record) succeeds. In
`identify` mode (no retrieval) an episode succeeds when the tool was
detected; an "error" episode never does."""

import math

import numpy as np

from tbas_drake.core.arm_model import BARE_REACH_M, ArmParameters
from tbas_drake.experiments.evaluation.plan import EpisodeSpec, scenario_for
from tbas_drake.experiments.scoring.pull_reach import pull_reach_m

# The target's radius in the world (ground truth, for scoring only; the
# world's own constant lives with pydrake, which the evaluation's parent
# process does not import).
TARGET_RADIUS_M = 0.03


def tool_reach_m(tool) -> float:
    """The bare hand's reach plus the tool polygon's farthest point from
    the grip point G."""
    coords = np.asarray(tool.shape_G.exterior.coords)
    return BARE_REACH_M + float(np.max(np.hypot(coords[:, 0], coords[:, 1])))


def tool_pull_reach_m(tool) -> float:
    """The oracle for "within reach": how far from the base a face of the
    tool's true outline can still pull a target in (pull_reach_m over the
    arm's link lengths and joint limits, the world's target radius; none
    of the planner's code)."""
    arm = ArmParameters()
    return pull_reach_m(tool.shape_G, TARGET_RADIUS_M,
                        link_lengths=arm.link_lengths_m,
                        q_lower=arm.position_lower_rad,
                        q_upper=arm.position_upper_rad)


def pull_reaches(plan: list[EpisodeSpec]) -> dict:
    """tool_pull_reach_m per spec.tool of the plan."""
    from tbas_drake.experiments.payload import load_carryable_tool

    reaches = {}
    for spec in plan:
        if spec.tool not in reaches:
            reaches[spec.tool] = tool_pull_reach_m(
                load_carryable_tool(spec.tool))
    return reaches


def touch_reaches(plan: list[EpisodeSpec]) -> dict:
    """tool_reach_m per tool, for the records (None if not a tool file)."""
    from tbas_drake.experiments.payload import load_carryable_tool

    reaches = {}
    for tool in {spec.tool for spec in plan}:
        try:
            reaches[tool] = tool_reach_m(load_carryable_tool(tool))
        except ValueError:
            reaches[tool] = None
    return reaches


# The reach oracle's own resolution (scoring/pull_reach.py: within about
# 1 mm of a grid twice as fine): a target nearer its reach than this,
# either side, is a borderline case, scored apart.
REACH_RESOLUTION_M = 0.001


def borderline_reach(spec: EpisodeSpec, reach_m: float) -> bool:
    """A `run` episode whose target lies within the oracle's resolution of
    the tool's pull reach, inside or beyond it."""
    return (spec.mode == "run" and spec.target_W is not None
            and abs(math.hypot(*spec.target_W) - reach_m)
            <= REACH_RESOLUTION_M)


def beyond_reach(spec: EpisodeSpec, reach_m: float) -> bool:
    """A `run` episode whose target lies beyond the tool's pull reach."""
    return (spec.mode == "run" and spec.target_W is not None
            and math.hypot(*spec.target_W) > reach_m)


def expected_outcome(spec: EpisodeSpec, reach_m: float) -> str | None:
    """The right outcome of a `run` episode (None in other modes)."""
    if spec.mode != "run":
        return None
    if spec.target_W is None or math.hypot(*spec.target_W) > reach_m:
        return "not_found"
    return "retrieved"


def target_retrieved(final_W, blinder_x, blinder_y,
                     target_radius_m: float = TARGET_RADIUS_M,
                     bare_reach_m: float = BARE_REACH_M) -> bool:
    """Ground truth for `retrieved`: the target's final centre lies wholly
    clear of the screen and within the bare hand's reach."""
    if final_W is None:
        return False
    x, y = final_W
    (x0, x1), (y0, y1) = blinder_x, blinder_y
    r = target_radius_m
    clear = x <= x0 - r or x >= x1 + r or y <= y0 - r or y >= y1 + r
    return bool(clear and math.hypot(x, y) <= bare_reach_m)


def outcome_is_right(outcome: str, expected: str, target_out: bool,
                     target_present: bool) -> bool:
    """`retrieved` is right only if the ground truth agrees; where a target
    lies beyond the oracle's pull reach, `not_found` is right, and so is a
    true retrieval (a first touch may have pushed it within reach)."""
    if outcome == "retrieved":
        return target_out and target_present
    return outcome == expected


def score_record(record: dict, spec: EpisodeSpec, reach_m: float,
                 touch_reach_m: float | None = None) -> dict:
    """Adds the scoring keys to an episode's record (and returns it):
    target_out (`run` episodes that did not fail), expected_outcome,
    beyond_reach, borderline_reach, pull_reach_m, tool_reach_m and
    success."""
    expected = expected_outcome(spec, reach_m)
    outcome = record.get("outcome")
    if outcome == "error":
        success = False
    elif spec.mode == "run":
        blinder = scenario_for(spec).blinder
        target_out = target_retrieved(
            (record.get("target") or {}).get("final_W"),
            blinder.x_range, blinder.y_range)
        record["target_out"] = target_out
        success = outcome_is_right(outcome, expected, target_out,
                                   spec.target_W is not None)
        # A target knocked off the table or over is a failure, whatever
        # was said.
        if record.get("target_off_table") or record.get("target_tipped"):
            success = False
    else:
        detected = (record.get("contingency") or {}).get("tool_detected")
        success = bool(detected)
    record["expected_outcome"] = expected
    record["beyond_reach"] = beyond_reach(spec, reach_m)
    record["borderline_reach"] = borderline_reach(spec, reach_m)
    record["pull_reach_m"] = reach_m
    record["tool_reach_m"] = touch_reach_m
    record["success"] = success
    return record
