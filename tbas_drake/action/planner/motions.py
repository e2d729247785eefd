"""The planner's motions other than a retrieval's: the innate sweep over a
band, the retreat from a contact that stopped a motion, the back-off from
a target the tool rests against, the release after a pull and the look
with the arm moved off. Each builder plans with the robot's own model and,
where it starts the motion, sets it (and what follows) in the status."""

import numpy as np
from shapely.geometry import Point

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.cartesian import cartesian_pull
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import tool_point_W
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import (
    QUINTIC_PEAK_VELOCITY,
    hold,
    quintic_segment,
    time_parameterize,
)
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import cell_centers
from tbas_drake.action.planner.pickup_motions import table_obstacles
from tbas_drake.action.planner.status import (
    ActionKind,
    ActionRecord,
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
    enter,
    finish,
    log_action,
    say,
)
from tbas_drake.action.planner.swap import swap_if_better
from tbas_drake.action.planner.transits import transit
from tbas_drake.core.ties import first_max

# A hold while the camera looks (after a release or a look).
CHECK_S = 0.5
# Sweep bands are told apart by the hand radius to the millimetre.
_LANE_KEY_DECIMALS = 3
# A band is still open while it holds more than this share of the mass
# below which the target is not found; a band swept before counts for
# this fraction of its mass per sweep.
_OPEN_BAND_SHARE = 0.5
_SWEPT_DISCOUNT = 0.5
# A retreat goes back to where the tool was this long before the contact
# (free space: it just came from there), then holds while the likelihood
# settles.
_RETREAT_LOOKBACK_S = 0.4
_SETTLE_AFTER_RETREAT_S = 0.4
# A retreat that moves the hand less than this (the tool rests against the
# target) backs away from the touch instead, this far.
_STUCK_M = 0.01
_BACK_AWAY_M = 0.04
# A release backs the tool off at least this far.
_MIN_RELEASE_M = 0.05
# A Cartesian move ramps its speed up and down at this acceleration (the
# cartesian_pull default).
_MOVE_ACCELERATION_M_S2 = 0.3
# The back-off: straight moves of the hand of these lengths (the shortest
# first), in this many directions.
_BACK_OFF_DISTANCES_M = (0.05, 0.08)
_BACK_OFF_DIRECTIONS = 8
# A look keeps this clearance from the target; planning there from beside
# it, the arm goes round the target shrunk by _ROUND_TARGET_SHRINK_M or,
# still against it, round this fraction of its radius.
_LOOK_CLEARANCE_M = 0.03
ROUND_TARGET_SHRINK_M = 0.008
_ROUND_MIDDLE_FRACTION = 0.25
# Where the arm looks from: home, or joint 1 turned by these offsets; a
# look within this of where the arm is is no move.
_LOOK_JOINT1_OFFSETS_RAD = (1.0, -1.0, 0.6, -0.6)
_SAME_LOOK_RAD = 0.05


def _lane_key(lane) -> float:
    return round(lane.hand_radius_m, _LANE_KEY_DECIMALS)


def _next_lane(planning: Planning, status: PlannerStatus, lanes,
               likelihood):
    """The band to sweep next: with the localisation, the one with the most
    mass (a band swept before discounted; ties: the outer, first, band);
    None when every band that may hold the target has been swept
    max_sweeps_per_lane times. Without it, the bands in turn."""
    config = planning.config
    if not (planning.setup.use_localization and likelihood.probability.size):
        return lanes[status.lanes_done % len(lanes)]
    cx, cy = cell_centers(likelihood)
    sweeps = [status.lane_sweeps.get(_lane_key(lane), 0) for lane in lanes]
    masses = [geometry.lane_probability(
        lane, likelihood.probability, cx, cy) for lane in lanes]
    open_lanes = [n for n, m in zip(sweeps, masses)
                  if m > config.not_found_mass * _OPEN_BAND_SHARE]
    if not open_lanes or min(open_lanes) >= config.max_sweeps_per_lane:
        return None
    masses = [m * _SWEPT_DISCOUNT**n for m, n in zip(masses, sweeps)]
    return lanes[first_max(masses)]


def plan_sweep(planning: Planning, status: PlannerStatus, t, q, likelihood,
               polygon):
    """The innate search: joint 1 sweeps the tool over the band of radii
    where the likelihood holds the most mass, stopped by a contact; the
    task ends not found when no band is left."""
    config, setup = planning.config, planning.setup
    region = geometry.occluded_region(setup.blinder_x, setup.blinder_y)
    lanes = geometry.sweep_lanes(
        polygon, region, planning.arm.parameters.link_lengths_m)
    if not lanes:
        finish(status, t, "not_found", "no sweep can reach the "
               "hidden region", q)
        return
    lane = _next_lane(planning, status, lanes, likelihood)
    if lane is None:
        if swap_if_better(planning, status, t, q, polygon, likelihood):
            return  # another object on the table reaches further
        why = ("touched it, but no face of the tool can get behind "
               "it from there: out of reach" if status.contacts_seen
               else "no touch")
        finish(status, t, "not_found", "every band that may "
               "hold the target swept "
               f"{config.max_sweeps_per_lane} times: {why}", q)
        return
    key = _lane_key(lane)
    status.lane_sweeps[key] = status.lane_sweeps.get(key, 0) + 1
    status.lanes_done += 1
    start = np.array([lane.start_q1, lane.q2, lane.q3])
    end = np.array([lane.end_q1, lane.q2, lane.q3])
    if abs(q[0] - end[0]) < abs(q[0] - start[0]):
        start, end = end, start
    to_start = transit(planning, status, t, q, start, region, polygon,
                       likelihood)
    duration = abs(end[0] - start[0]) / config.sweep_speed_rad_s
    sweep = quintic_segment(start, end, 0.0, duration)
    status.motion = Motion(MotionKind.TRANSIT, to_start)
    status.queue = [Motion(MotionKind.SWEEP, sweep, stop_on_contact=True)]
    status.actions += 1
    log_action(status, t, ActionRecord(
        ActionKind.SWEEP, round(t, 3),
        hand_radius_m=float(lane.hand_radius_m)))
    if status.phase != Phase.SEARCH:
        enter(status, t, Phase.SEARCH)
    say(status, t, f"action {status.actions}: sweep band "
        f"{lane.inner_m:.2f}-{lane.outer_m:.2f} m")


def retreat(planning: Planning, motion: Motion, contact, t, q):
    """(retreat, where it ends): back to where the tool was a moment before
    `motion` was stopped, or, when that barely moves the hand (the tool
    rests against the target), away from the touch's force."""
    trajectory = motion.trajectory
    back = np.asarray(trajectory.value(
        max(trajectory.start_time(), t - _RETREAT_LOOKBACK_S))[:, 0])
    move = time_parameterize([q, back], start_time_s=t)
    hand = planning.arm.hand_pose(q)
    force = np.asarray(contact.force_W, float)
    if np.linalg.norm(planning.arm.hand_pose(back)[:2] - hand[:2]) < (
            _STUCK_M) and np.linalg.norm(force) > 0:
        # Stopped as soon as it started (the tool rests against the
        # target): back away from the touch instead.
        away = cartesian_pull(
            q, [0.0, 0.0], hand[:2] - _BACK_AWAY_M * force / np.linalg.norm(
                force), speed_m_s=planning.config.pull_speed_m_s,
            start_time_s=t, allow_partial=True)
        if away is not None:
            move = away
            back = away.value(away.end_time())[:, 0]
    return move, back


def start_retreat(planning: Planning, status: PlannerStatus, motion: Motion,
                  contact, t, q):
    """Retreats from the contact that stopped `motion`, then holds."""
    move, back = retreat(planning, motion, contact, t, q)
    status.motion = Motion(MotionKind.RETREAT, move)
    status.queue = [Motion(MotionKind.HOLD,
                           hold(back, 0.0, _SETTLE_AFTER_RETREAT_S))]


def backed_off(planning: Planning, q, clear, shape, target):
    """A short straight move of the hand (its angle kept, from time 0)
    that leaves the arm and tool free in `clear` (the likely target with
    a margin), in the direction that ends with the tool farthest from
    the target's centre; None if no such move reaches."""
    arm = planning.arm
    hand = arm.hand_pose(q)
    centre = Point(float(target[0]), float(target[1]))
    best = None
    for distance in _BACK_OFF_DISTANCES_M:
        for angle in np.linspace(0.0, 2 * np.pi, _BACK_OFF_DIRECTIONS,
                                 endpoint=False):
            end = hand[:2] + distance * np.array(
                [np.cos(angle), np.sin(angle)])
            move = cartesian_pull(q, [0.0, 0.0], end)
            if move is None:
                continue
            q_end = np.asarray(move.value(move.end_time())[:, 0])
            if not clear.is_free(q_end):
                continue
            gap = geometry.polygon_in_W(
                shape, arm.hand_pose(q_end)).distance(centre)
            if best is None or gap > best[0]:
                best = (gap, move)
        if best is not None:
            return best[1]
    return None


def release_duration_s(planning: Planning) -> float:
    """About how long the release after a pull takes: its least length at
    the pull's speed, plus the ramps' extra time (for the time a retrieval
    is expected to take, before the release is planned)."""
    speed = planning.config.pull_speed_m_s
    return (_MIN_RELEASE_M / speed
            + QUINTIC_PEAK_VELOCITY * speed / _MOVE_ACCELERATION_M_S2)


def release_move(planning: Planning, status: PlannerStatus, t, q,
                 polygon=None):
    """The move that lets go of the target after a pull: against the pull,
    or, with the face that held it known (and the tool's `polygon`), the
    shortest move that never presses the target (out through a pocket's
    opening); None if the arm cannot move."""
    arm = planning.arm
    hand = arm.hand_pose(q)
    away = -np.asarray(status.pull_direction_W, float)
    move = (away, _MIN_RELEASE_M)
    if status.face is not None:
        held = tool_point_W(hand, status.face.target_G)
        move = geometry.release_motion(
            polygon, hand, held, planning.setup.target_radius_m,
            away) or move
    return cartesian_pull(
        q, [0.0, 0.0], hand[:2] + max(_MIN_RELEASE_M, move[1]) * move[0],
        speed_m_s=planning.config.pull_speed_m_s, start_time_s=t,
        allow_partial=True)


def _look_planning_model(planning: Planning, polygon, target, q, model,
                         table):
    """The model to plan a look with from q: `model` if q is free in it;
    else round the target itself or, still against it (a pocket round it),
    round its middle (brushing it on the way off beats not looking); None
    if q is free in none."""
    radius = planning.setup.target_radius_m
    planning_model = model
    for smaller in (radius - ROUND_TARGET_SHRINK_M,
                    _ROUND_MIDDLE_FRACTION * radius):
        if planning_model.is_free(q):
            break
        planning_model = CollisionModel(polygon, [(
            target[0], target[1], smaller)] + table)
    return planning_model if planning_model.is_free(q) else None


def plan_look(planning: Planning, status: PlannerStatus, t, q, polygon,
              target) -> bool:
    """The target was let go within the bare hand's reach but the
    camera does not see it apart from the arm: take the arm home, round
    the target, and look again (no action: the target is not touched)."""
    setup = planning.setup
    table = table_obstacles(status)
    model = CollisionModel(polygon, [(
        target[0], target[1], setup.target_radius_m + _LOOK_CLEARANCE_M)]
        + table)
    planning_model = _look_planning_model(planning, polygon, target, q,
                                          model, table)
    if planning_model is None:
        return False
    looks = [np.asarray(setup.swing.home_q, float)] + [
        np.asarray(q, float) + np.array([delta, 0.0, 0.0])
        for delta in _LOOK_JOINT1_OFFSETS_RAD]
    for look in looks:
        if np.allclose(q, look, atol=_SAME_LOOK_RAD) or not model.is_free(
                look):
            continue
        path = plan_joint_path(planning_model, q, look, seed=setup.seed)
        if path is None:
            continue
        status.motion = Motion(MotionKind.LOOK, time_parameterize(
            path, start_time_s=t))
        log_action(status, t, ActionRecord(ActionKind.LOOK, round(t, 3)))
        status.queue = [Motion(MotionKind.CHECK, hold(look, 0.0, CHECK_S))]
        say(status, t, "the arm moves off to look for the target "
            f"near {np.round(target, 3).tolist()}")
        return True
    return False
