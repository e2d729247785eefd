"""The motions of taking a tool and putting it down: reach a grip round
the objects on the table and close in along G's x; carry what the hand
holds to the swing's start; back off a tool let go; each planned with the
robot's own collision model (the outlines the camera saw)."""

import math

import numpy as np
from shapely.geometry import Polygon

from tbas_drake.action.motion_planning.collision import (
    CollisionModel,
    PolygonObstacle,
)
from tbas_drake.action.motion_planning.kinematics import (
    reachable,
    solve_ik_nearest,
)
from tbas_drake.action.motion_planning.rrt_connect import (
    MAX_STATE_CHECKS,
    plan_joint_path,
    plan_to_hand_pose,
)
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.tool_function import Grip

# The hand stops this far short of the grip along G's x, then closes in at
# APPROACH_SPEED_SCALE of the joints' speed limits.
APPROACH_M = 0.06
APPROACH_SPEED_SCALE = 0.25
REACH_SPEED_SCALE = 0.6
# Half of the camera's 1.25 cm pixel: a second try shrinks every seen
# outline by this, with this padding.
SEEN_OUTLINE_EROSION_M = 0.006
CLOSE_PADDING_M = 0.005
# A carry out from between the other objects is a narrow passage: more
# RRT-Connect attempts and checks than a transit's (bounded by work).
CARRY_ATTEMPTS = 4
CARRY_STATE_CHECKS = 2 * MAX_STATE_CHECKS


def grip_pose_W(grip: Grip) -> np.ndarray:
    """The hand pose (x, y, φ) that holds an outline in W at `grip`."""
    x, y = grip.point_O
    return np.array([x, y, grip.angle_rad])


def backed_off_W(hand_pose) -> np.ndarray:
    """The hand pose APPROACH_M back along its own G x axis."""
    x, y, phi = (float(v) for v in hand_pose)
    return np.array([x - APPROACH_M * math.cos(phi),
                     y - APPROACH_M * math.sin(phi), phi])


def approach_pose_W(grip: Grip) -> np.ndarray:
    """Where the hand waits APPROACH_M short of the grip, along G's x."""
    return backed_off_W(grip_pose_W(grip))


def grip_reachable(planning: Planning, grip: Grip) -> bool:
    """Whether the bare arm can put G at the grip and at its approach
    (inverse kinematics within the joint limits; collisions are the
    reach's to plan round)."""
    parameters = planning.arm.parameters
    return reachable(grip_pose_W(grip), parameters) and reachable(
        approach_pose_W(grip), parameters)


def _limits(planning: Planning, scale: float) -> np.ndarray:
    return scale * np.asarray(planning.arm.parameters.velocity_limit_rad_s)


def obstacles_of(planning: Planning, objects,
                 leave_out: int | None = None) -> list:
    """The collision model's obstacles for taking and carrying a tool: the
    objects' outlines, and the screen grown by the target's radius (the
    hidden target may lie anywhere under it)."""
    setup = planning.setup
    grown = setup.target_radius_m or 0.0
    (x0, x1), (y0, y1) = setup.blinder_x, setup.blinder_y
    screen = [[x0 - grown, y0 - grown], [x1 + grown, y0 - grown],
              [x1 + grown, y1 + grown], [x0 - grown, y1 + grown]]
    return [PolygonObstacle.of(screen)] + _outlines(objects, leave_out)


def _outlines(objects, leave_out: int | None) -> list:
    return [PolygonObstacle.of(o.contour_W) for k, o in enumerate(objects)
            if k != leave_out]


def table_obstacles(status) -> list:
    """The outlines of the objects lying on the table (what the camera saw
    of them, and where the robot put a tool down), not the one in the
    hand: the task's motions plan round them as the carries do, since the
    arm's links sweep the table's plane."""
    pickup = status.pickup
    held = pickup.get("chosen") if status.grip_closed else None
    return _outlines(pickup.get("_seen") or [], held)


def reach_motion(planning: Planning, objects, grip: Grip, t, q):
    """RRT-Connect round every object to APPROACH_M short of the grip, then
    in along G's x, slowly; None when no path plans, even with every
    outline shrunk by half a camera pixel and half the padding (as a
    carry: where the hand waits between two objects, its links may come
    closer than the padding to them)."""
    pose = grip_pose_W(grip)
    for around, options in _padded_attempts(obstacles_of(planning, objects)):
        path = plan_to_hand_pose(CollisionModel(None, around, **options), q,
                                 approach_pose_W(grip),
                                 seed=planning.setup.seed)
        if path is not None:
            break
    else:
        return None
    q_grip = solve_ik_nearest(pose, path[-1], planning.arm.parameters)
    if q_grip is None:
        return None
    reach = time_parameterize(path, start_time_s=t, velocity_limits=_limits(
        planning, REACH_SPEED_SCALE))
    reach.ConcatenateInTime(time_parameterize(
        [path[-1], q_grip], start_time_s=reach.end_time(),
        velocity_limits=_limits(planning, APPROACH_SPEED_SCALE)))
    return reach


def _eroded(outline, by_m: float):
    """The outline shrunk by `by_m` (None stays None)."""
    if outline is None:
        return None
    shrunk = Polygon(outline).buffer(-by_m)
    if shrunk.is_empty or shrunk.geom_type != "Polygon":
        return np.asarray(outline, float)
    return np.asarray(shrunk.exterior.coords)[:-1]


def _padded_attempts(obstacles):
    """(obstacles, CollisionModel options): as they are, then each outline
    shrunk by SEEN_OUTLINE_EROSION_M with CLOSE_PADDING_M of padding."""
    return ((obstacles, {}),
            ([PolygonObstacle.of(_eroded(o.outline_W, SEEN_OUTLINE_EROSION_M))
              for o in obstacles], {"padding_m": CLOSE_PADDING_M}))


def carry_motion(planning: Planning, held_G, obstacles, q_goal, t, q):
    """To `q_goal` with `held_G` (the held object's outline in G, or None:
    the bare hand) in the collision model, round `obstacles`
    (PolygonObstacles); None when no path plans, even with every outline
    shrunk by half a camera pixel (the camera's outlines are that coarse)
    and half the padding. Never straight through: a carry that does not
    plan would push what lies there."""
    q_goal = np.asarray(q_goal, float)
    held_outlines = (held_G, _eroded(held_G, SEEN_OUTLINE_EROSION_M))
    for held, (around, options) in zip(held_outlines,
                                       _padded_attempts(obstacles)):
        path = plan_joint_path(CollisionModel(held, around, **options), q,
                               q_goal, seed=planning.setup.seed,
                               attempts=CARRY_ATTEMPTS,
                               max_state_checks=CARRY_STATE_CHECKS)
        if path is not None:
            return time_parameterize(
                path, start_time_s=t,
                velocity_limits=_limits(planning, REACH_SPEED_SCALE))
    return None


def back_off_motion(planning: Planning, t, q):
    """APPROACH_M back along G's x from where the hand let go, slowly (the
    way it came in)."""
    q_back = solve_ik_nearest(backed_off_W(planning.arm.hand_pose(q)), q,
                              planning.arm.parameters)
    if q_back is None:
        q_back = q
    return time_parameterize([q, q_back], start_time_s=t,
                             velocity_limits=_limits(
                                 planning, APPROACH_SPEED_SCALE))


__all__ = ["APPROACH_M", "approach_pose_W", "backed_off_W", "back_off_motion",
           "carry_motion", "grip_pose_W", "grip_reachable", "obstacles_of",
           "reach_motion", "table_obstacles"]
