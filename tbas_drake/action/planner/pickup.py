"""Taking a tool from the table before the swing: the robot looks at the
objects lying outside the screen, scores each by what its outline could do
(action/tool_choice.py: the likelihood mass within its pull reach; before
any contact, the screen's area), reaches the best one's grip with the hand,
closes the hand, and carries it to the swing's start.

The robot knows only what the camera shows: each object's outline in W
(ObservedObject.contour_W). What it closes its hand on, and whether it
holds anything, it learns as for a handed tool: the swing, the contingency
and the wrist wrench. Stages, in status.pickup["stage"]: look → reach →
close → carry → wait (for the swing's start). Keys of status.pickup that
start with "_" are the planner's working values, not the record's.
"""

import math

import numpy as np

from tbas_drake.action.motion_planning.collision import (
    CollisionModel,
    PolygonObstacle,
)
from tbas_drake.action.motion_planning.kinematics import solve_ik_nearest
from tbas_drake.action.motion_planning.rrt_connect import (
    plan_joint_path,
    plan_to_hand_pose,
)
from tbas_drake.action.motion_planning.timing import hold, time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
    enter,
    say,
)
from tbas_drake.action.tool_choice import choose_object, describe
from tbas_drake.action.tool_function import ChoiceSetup, Grip, outline_in_G
from tbas_drake.core.messages import BodySchema, Observations

# The first view of the table is taken once the camera has framed it; an
# object whose centre moved more than STATIC_TOLERANCE_M by the second
# view (LOOK_S) is not lying there (the distractor).
FIRST_VIEW_S = 0.15
LOOK_S = 0.6
STATIC_TOLERANCE_M = 0.01
# Smaller than this is no tool (the target's 28 cm², the distractor's
# 24 cm²): a tool must be big enough to reach with.
MIN_TOOL_AREA_M2 = 0.004
# The hand stops this far short of the grip along G's x, then closes in at
# APPROACH_SPEED_SCALE of the joints' speed limits.
APPROACH_M = 0.06
APPROACH_SPEED_SCALE = 0.25
REACH_SPEED_SCALE = 0.6
# Held still with the hand closed before carrying.
CLOSE_HOLD_S = 0.4
_DECIMALS = 4


def lying_objects(setup, first: dict, observations: Observations) -> list:
    """The objects lying on the table outside the screen: not the arm's
    own, not the target's colour, big enough, and where they were at the
    first view (`first`: id -> centre)."""
    found = []
    (x0, x1), (y0, y1) = setup.blinder_x, setup.blinder_y
    for obj in observations.objects:
        if obj.is_self or obj.area_m2 < MIN_TOOL_AREA_M2:
            continue
        if setup.target_color is not None and np.max(np.abs(
                np.asarray(obj.color) - np.asarray(setup.target_color))
                ) <= _TARGET_COLOUR_TOLERANCE:
            continue
        x, y = obj.center_W
        if x0 <= x <= x1 and y0 <= y <= y1:
            continue
        start = first.get(obj.id)
        if start is None or np.linalg.norm(
                np.asarray(obj.center_W) - start) > STATIC_TOLERANCE_M:
            continue
        found.append(obj)
    return sorted(found, key=lambda o: o.id)


# As estimates.target_seen tells the target by its colour.
_TARGET_COLOUR_TOLERANCE = 0.15


def grip_pose_W(grip: Grip) -> np.ndarray:
    """The hand pose (x, y, φ) that holds an outline in W at `grip`."""
    x, y = grip.point_O
    return np.array([x, y, grip.angle_rad])


def _choice_record(objects, scores, chosen: int) -> dict:
    return {
        "chosen": chosen,
        "objects": [{
            "id": int(obj.id),
            "center_W": [round(float(v), _DECIMALS) for v in obj.center_W],
            "outline_W": np.round(np.asarray(obj.contour_W, float),
                                  _DECIMALS).tolist(),
            "grip_W": [round(float(v), _DECIMALS)
                       for v in grip_pose_W(score.grip)],
            "pull_reach_m": round(score.pull_reach_m, _DECIMALS),
            "score": round(score.pull_probability, _DECIMALS),
            "sweep_width_m": round(score.sweep_width_m, _DECIMALS),
        } for obj, score in zip(objects, scores)],
    }


def _reach_motion(planning: Planning, objects, grip: Grip, t, q):
    """RRT-Connect round every object to APPROACH_M short of the grip, then
    in along G's x, slowly; None when no path plans."""
    pose = grip_pose_W(grip)
    u = np.array([math.cos(pose[2]), math.sin(pose[2])])
    short = np.r_[pose[:2] - APPROACH_M * u, pose[2]]
    model = CollisionModel(None, [PolygonObstacle.of(o.contour_W)
                                  for o in objects])
    path = plan_to_hand_pose(model, q, short, seed=planning.setup.seed)
    if path is None:
        return None
    q_grip = solve_ik_nearest(pose, path[-1], planning.arm.parameters)
    if q_grip is None:
        return None
    limits = np.asarray(planning.arm.parameters.velocity_limit_rad_s)
    reach = time_parameterize(path, start_time_s=t,
                              velocity_limits=REACH_SPEED_SCALE * limits)
    approach = time_parameterize([path[-1], q_grip],
                                 start_time_s=reach.end_time(),
                                 velocity_limits=APPROACH_SPEED_SCALE
                                 * limits)
    reach.ConcatenateInTime(approach)
    return reach


def _carry_motion(planning: Planning, objects, chosen: int, grip: Grip, t,
                  q):
    """To the swing's start, the held object's outline (as the camera saw
    it, in G) in the collision model, round the other objects; straight
    in joint space if that does not plan."""
    held_G = outline_in_G(objects[chosen].contour_W, grip)
    others = [PolygonObstacle.of(o.contour_W)
              for k, o in enumerate(objects) if k != chosen]
    home = np.asarray(planning.setup.swing.home_q, float)
    path = plan_joint_path(CollisionModel(held_G, others), q, home,
                           seed=planning.setup.seed)
    limits = REACH_SPEED_SCALE * np.asarray(
        planning.arm.parameters.velocity_limit_rad_s)
    return time_parameterize(path or [q, home], start_time_s=t,
                             velocity_limits=limits), path is not None


def _to_swing(planning: Planning, status: PlannerStatus, t, q, why: str):
    """Hold where the arm is, or at the swing's start, until it starts."""
    say(status, t, why)
    status.pickup["stage"] = "wait"
    start = planning.setup.swing.rest_s
    status.motion = Motion(MotionKind.HOLD, hold(q, t, max(start - t, 0.0)))


def _look(planning: Planning, status: PlannerStatus, observations, t, q):
    setup = planning.setup
    pickup = status.pickup
    if "_first" not in pickup:
        if t >= FIRST_VIEW_S and observations.time_s >= 0:
            pickup["_first"] = {o.id: np.asarray(o.center_W, float)
                               for o in observations.objects}
        return False
    if t < LOOK_S:
        return False
    objects = lying_objects(setup, pickup.pop("_first"), observations)
    if not objects:
        _to_swing(planning, status, t, q, "no object lies on the table")
        return False
    chosen, scores = choose_object([o.contour_W for o in objects], None,
                                   ChoiceSetup.from_planning(planning))
    pickup.update(_choice_record(objects, scores, chosen))
    pickup["t_choice_s"] = round(t, 3)
    for obj, score in zip(objects, scores):
        say(status, t, f"object {obj.id}: {describe(score)}")
    grip = scores[chosen].grip
    motion = _reach_motion(planning, objects, grip, t, q)
    if motion is None:
        _to_swing(planning, status, t, q,
                  f"no path to object {objects[chosen].id}'s grip")
        return False
    say(status, t, f"take object {objects[chosen].id}")
    pickup.update(stage="reach", _grip=grip, _seen=objects)
    status.motion = Motion(MotionKind.TRANSIT, motion)
    return False


def step_pickup(planning: Planning, status: PlannerStatus,
                observations: Observations, schema: BodySchema, t: float,
                q) -> bool:
    """One update of the pickup; True when the hand's command changed
    (the episode applies it before the simulation goes on)."""
    pickup = status.pickup
    stage = pickup.setdefault("stage", "look")
    done = status.motion is None or t >= status.motion.end_s
    if stage == "look":
        return _look(planning, status, observations, t, q)
    if stage == "reach" and done:
        status.grip_closed = True
        pickup.update(stage="close", t_close_s=round(t, 3))
        say(status, t, "close the hand")
        status.motion = Motion(MotionKind.HOLD, hold(q, t, CLOSE_HOLD_S))
        return True
    if stage == "close" and done:
        motion, planned = _carry_motion(
            planning, pickup["_seen"], pickup["chosen"], pickup["_grip"], t, q)
        if motion.end_time() > planning.setup.swing.rest_s:
            say(status, t, "the carry ends after the swing's start")
        say(status, t, "carry to the swing's start" if planned
            else "carry straight to the swing's start (no path planned)")
        pickup["stage"] = "carry"
        status.motion = Motion(MotionKind.TRANSIT, motion)
        return False
    if stage == "carry" and done:
        _to_swing(planning, status, t, q, "at the swing's start")
        return False
    if stage == "wait" and t >= planning.setup.swing.rest_s:
        status.motion = None  # the swing's own desired state
        enter(status, t, Phase.SWING)
    return False
