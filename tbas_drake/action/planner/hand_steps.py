"""One planner update while the hand takes or puts down a tool: the stages
of pickup.py and swap.py, by status.pickup["stage"]."""

from tbas_drake.action.planner import pickup, swap
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.status import PlannerStatus
from tbas_drake.core.messages import Observations


def step_pickup(planning: Planning, status: PlannerStatus,
                observations: Observations, schema, t: float, q) -> bool:
    """True when the hand's command changed (the episode applies it before
    the simulation goes on)."""
    stage = status.pickup.setdefault("stage", "look")
    if stage == "look":
        pickup.look(planning, status, observations, t, q)
        return False
    if stage in swap.STAGES:
        return swap.step_swap(planning, status, schema, t, q)
    if status.motion is not None and t < status.motion.end_s:
        return False
    if stage == "reach":
        pickup.close_hand(planning, status, t, q)
        return True
    if stage == "close":
        pickup.carry(planning, status, t, q)
    elif stage == "carry":
        pickup.to_swing(planning, status, t, q, "at the swing's start")
    elif stage == "wait" and t >= pickup.swing_start_s(planning, status):
        pickup.start_swing(planning, status, t)
    return False


__all__ = ["step_pickup"]
