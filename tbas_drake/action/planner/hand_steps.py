"""One planner update while the hand takes or puts down a tool: the stages
of pickup.py and swap.py, by status.pickup["stage"]."""

from tbas_drake.action.planner import pickup, swap
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.pickup_motions import back_off_motion
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
    enter,
)
from tbas_drake.core.messages import Observations


def step_pickup(planning: Planning, status: PlannerStatus,
                observations: Observations, schema, t: float, q,
                inertia=None) -> bool:
    """True when the hand's command changed (the episode applies it before
    the simulation goes on). `inertia`: the inertia estimator's estimate
    (None: not connected), for the release check."""
    stage = status.pickup.setdefault("stage", "look")
    if stage == "look":
        pickup.look(planning, status, observations, t, q)
        if status.pickup["stage"] == "seen":
            _after_look_from_hand(planning, status, schema, t, q)
        return False
    if stage in swap.STAGES:
        return swap.step_swap(planning, status, schema, t, q, inertia)
    if stage == "wait":
        # The swing's motion is already set (to_swing): only its phase
        # waits for its start.
        if t >= pickup.swing_start_s(planning, status):
            pickup.start_swing(status, t)
        return False
    if status.motion is not None and t < status.motion.end_s:
        return False
    if stage == "reach":
        pickup.close_hand(planning, status, t, q)
        return True
    if stage == "close":
        return pickup.carry(planning, status, t, q)
    if stage == "let_go":
        status.pickup["stage"] = "retry"
        status.motion = Motion(MotionKind.RELEASE,
                               back_off_motion(planning, t, q))
    elif stage == "retry":
        pickup.retry(planning, status, t, q)
    elif stage == "carry":
        pickup.to_swing(planning, status, t, q, "at the swing's start")
    return False


def _after_look_from_hand(planning: Planning, status: PlannerStatus, schema,
                          t: float, q):
    """With the learned tool in the hand and the table seen: swap it if
    another object is predicted better (swap.recheck_choice; before any
    contact the belief is the prior over the screen), else search."""
    if not swap.recheck_choice(planning, status, t, q, schema, None):
        status.motion = None  # hold where it looked from
        enter(status, t, Phase.SEARCH)


__all__ = ["step_pickup"]
