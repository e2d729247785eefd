"""`tbas learn`: pokes on the visible target. Each poke is a strike of one
face of the tool at one speed from one direction (the variations cycle
through directions, faces and speeds so the memory sees a spread of
impulses); after it settles, the impulse the contact solver felt and the
displacement the camera saw are one row of the associative memory."""

import math

import numpy as np
from shapely import affinity
from shapely.geometry import Point, Polygon

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.cartesian import (
    cartesian_pull,
    smoothstep_integral,
)
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import (
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import (
    QUINTIC_PEAK_VELOCITY,
    hold,
    time_parameterize,
)
from tbas_drake.action.planner.config import PlannerSetup, Planning
from tbas_drake.action.planner.estimates import tool_polygon
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    PlannerStatus,
    finish,
    say,
    shifted,
)

_POKE_GAP_M = 0.05  # a poke starts with the face at least this far away
# A poke is a strike: the face reaches its cruise speed, starts braking
# (quintic ramp, peak deceleration _POKE_ACCELERATION_M_S2) just before it
# meets the target, and meets it at this fraction of the braking ramp (1:
# braking starts, 0: stopped). At 0.5 the face moves at half the cruise
# speed and decelerates at the peak (12 m/s² ≫ μg ≈ 2.9 m/s²) and stops
# 0.146·v²/a past the contact, so the target leaves the face at once and
# slides on the impulse alone, without being caught again (a shove: the
# impulse then mostly balances friction and says little about the slide).
# Faster hits (above ≈ 0.35 m/s at contact) rock the target, the contact
# lasts ~10 ms and the stopping face catches it again.
_POKE_BRAKE_FRACTION = 0.5
_POKE_ACCELERATION_M_S2 = 12.0
_POKE_CRUISE_M = 0.015  # at cruise speed this long before braking
# A whole ramp runs this fraction of its time's cruise distance (∫₀¹ h).
_RAMP_DISTANCE_FRACTION = 0.5
# The strike is sampled this often, and placed again for a lower cruise
# speed (at most this many times) until the speed the joints allow is
# within this fraction of the one it was placed for.
_STRIKE_SAMPLE_S = 0.01
_STRIKE_TRIES = 3
_CRUISE_KEPT = 0.98
# Pokes push toward the middle of the reachable area (straight down when
# the target is there), turned by -1, 0, +1 times _POKE_TURN_RAD in turn.
_POKE_TOWARD_W = (0.1, 0.5)
_POKE_AIM_MIN_M = 0.05
_POKE_DIRECTIONS = 3
_POKE_TURN_RAD = 0.5
# The arm plans to a poke's start round the target with this margin, or,
# already within it (a short poke), with this one.
_POKE_PLAN_MARGIN_M = 0.02
_POKE_NEAR_MARGIN_M = 0.004
# After the strike the tool backs off this far at this speed.
_POKE_BACK_OFF_M = 0.06
_POKE_BACK_OFF_SPEED_M_S = 0.1
# Where the outline first touches the target: searched in steps of
# _TOUCH_STEP_M up to _TOUCH_SEARCH_GAPS gaps, then bisected to
# _TOUCH_TOLERANCE_M, against the disk drawn with this many segments per
# quarter.
_TOUCH_STEP_M = 0.002
_TOUCH_SEARCH_GAPS = 2
_TOUCH_TOLERANCE_M = 5e-4
_DISK_QUAD_SEGMENTS = 16
# An object the camera sees this large or larger is not the target the
# pokes are for.
_MAX_TARGET_AREA_M2 = 0.02


def learned_radius_m(setup: PlannerSetup, status: PlannerStatus) -> float:
    """The target's radius the pokes plan with: the memory's, or else the
    one the camera measured at the first sight."""
    if setup.target_radius_m is not None:
        return setup.target_radius_m
    return status.seen_radius_m


def strike_lengths(speed: float) -> tuple[float, float]:
    """(gap, overshoot) of a strike at cruise `speed` (see _POKE_*): the
    distance the face runs before it meets the target (run-up ramp, cruise,
    the braking up to the contact; at least _POKE_GAP_M) and the distance
    it runs on after the contact until it stops."""
    ramp_s = QUINTIC_PEAK_VELOCITY * speed / _POKE_ACCELERATION_M_S2
    # s over the last x of a braking ramp: speed·ramp·∫₀ˣ h, h the smoothstep.
    after = speed * ramp_s * smoothstep_integral(_POKE_BRAKE_FRACTION)
    before = speed * ramp_s * _RAMP_DISTANCE_FRACTION - after
    gap = speed * ramp_s * _RAMP_DISTANCE_FRACTION + _POKE_CRUISE_M + before
    return max(gap, _POKE_GAP_M), after


def _translated(shape, offset):
    return affinity.translate(shape, float(offset[0]), float(offset[1]))


def travel_to_touch(polygon_G, hand_pose, target_W, radius_m, direction,
                    max_m: float) -> float | None:
    """How far the tool (polygon in G, the hand at `hand_pose`) moves along
    `direction` before it first touches the target's disk (to
    _TOUCH_TOLERANCE_M), or None if not within `max_m`. Any part of the
    outline may come first, not only the face that was aimed."""
    c, s = math.cos(hand_pose[2]), math.sin(hand_pose[2])
    outline = np.asarray(polygon_G, float) @ np.array([[c, s], [-s, c]])
    tool = Polygon(outline + np.asarray(hand_pose[:2], float))
    disk = Point(target_W).buffer(radius_m, quad_segs=_DISK_QUAD_SEGMENTS)
    d = np.asarray(direction, float)

    def touches(travel):
        return tool.intersects(_translated(disk, -travel * d))

    if touches(0.0):
        return 0.0
    step = _TOUCH_STEP_M
    travel = step
    while travel <= max_m and not touches(travel):
        travel += step
    if travel > max_m:
        return None
    low, high = travel - step, travel
    while high - low > _TOUCH_TOLERANCE_M:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if touches(middle) else (middle, high)
    return high


def plan_strike(q_start, point_G, p0, direction, gap, speed):
    """The strike's q(t) and its cruise speed: the face point `point_G`
    from p0 along `direction`, meeting the target `gap` ahead at the
    braking fraction _POKE_BRAKE_FRACTION. When the joint velocity
    limits lower the cruise speed, the stop is placed again for the
    lower speed. (None, speed) when the line is out of reach."""
    cruise, push = speed, None
    for _ in range(_STRIKE_TRIES):
        _, overshoot = strike_lengths(cruise)
        length = gap + overshoot
        push = cartesian_pull(
            q_start, point_G, p0 + length * direction, speed_m_s=cruise,
            acceleration_m_s2=_POKE_ACCELERATION_M_S2,
            sample_period_s=_STRIKE_SAMPLE_S)
        if push is None:
            return None, speed
        # duration = length / v + c·v (c v: the two ramps' extra time).
        c = QUINTIC_PEAK_VELOCITY / _POKE_ACCELERATION_M_S2
        duration = push.end_time() - push.start_time()
        planned = (duration - math.sqrt(max(
            duration**2 - 4 * c * length, 0.0))) / (2 * c)
        if planned >= _CRUISE_KEPT * cruise:
            break
        cruise = planned
    return push, cruise


def visible_target(observations, schema, near=None):
    """The object the camera sees that is neither the arm nor the tool
    (the one nearest `near`): (centre, colour, area) or None."""
    tool_id = schema.tool_id
    found = [o for o in observations.objects
             if not o.is_self and o.id != tool_id
             and o.area_m2 < _MAX_TARGET_AREA_M2]
    if not found:
        return None
    if near is not None:
        found.sort(key=lambda o: np.linalg.norm(o.center_W - near))
    o = found[0]
    return np.asarray(o.center_W, float), tuple(o.color), o.area_m2


def _poke_angle(target, k: int) -> float:
    """The direction of poke k: toward the middle of the reachable area,
    turned by ±_POKE_TURN_RAD in turn."""
    home = np.array(_POKE_TOWARD_W)
    base = math.atan2(*(home - target)[::-1]) if np.linalg.norm(
        home - target) > _POKE_AIM_MIN_M else -math.pi / 2
    return base + _POKE_TURN_RAD * ((k % _POKE_DIRECTIONS) - 1)


def _face_strike(planning: Planning, q, polygon, near, face, target,
                 radius_m, direction, gap, speed, seed: int):
    """(path to the start, strike, cruise speed) with `face` from where
    the outline's first touch is `gap` ahead, or None."""
    hand = geometry.hand_pose_for_face(face, target, direction)
    # The outline may meet the target before the aimed face does:
    # start far enough back that the first touch is `gap` ahead.
    travel = travel_to_touch(polygon, hand, target, radius_m, direction,
                             _TOUCH_SEARCH_GAPS * gap)
    if travel is None:
        return None
    hand = hand - np.array([*((gap - travel) * direction), 0.0])
    q_start = solve_ik_nearest(hand, q)
    if q_start is None or not near.is_free(q_start):
        return None
    path = plan_joint_path(near, q, q_start, seed=seed)
    if path is None:
        return None
    p0 = tool_point_W(hand, face.target_G)
    push, cruise = plan_strike(q_start, face.target_G, p0, direction, gap,
                               speed)
    if push is None:
        return None
    return path, push, cruise


def _start_poke(planning: Planning, status: PlannerStatus, t, target, path,
                push, direction):
    """The approach, the strike, the back-off and the settle."""
    end_q = push.value(push.end_time())[:, 0]
    hand_end = planning.arm.hand_pose(end_q)
    back = cartesian_pull(end_q, [0.0, 0.0],
                          hand_end[:2] - _POKE_BACK_OFF_M * direction,
                          speed_m_s=_POKE_BACK_OFF_SPEED_M_S,
                          allow_partial=True)
    status.poke_start_W = np.asarray(target, float)
    status.motion = Motion(MotionKind.APPROACH, time_parameterize(
        path, start_time_s=t))
    status.queue = [Motion(MotionKind.POKE, push)]
    if back is not None:
        status.queue.append(Motion(MotionKind.RELEASE, back))
    back_q = (end_q if back is None
              else back.value(back.end_time())[:, 0])
    status.queue.append(Motion(MotionKind.SETTLE, hold(
        back_q, 0.0, planning.config.settle_s)))


def plan_poke(planning: Planning, status: PlannerStatus, t, q, polygon,
              target) -> bool:
    """Push the target from behind with one face at one speed: the
    variations cycle through directions, faces and speeds so the memory
    sees a spread of impulses."""
    config = planning.config
    radius_m = learned_radius_m(planning.setup, status)
    k = status.actions
    angle = _poke_angle(target, k)
    direction = np.array([math.cos(angle), math.sin(angle)])
    speed = config.poke_speeds_m_s[k % len(config.poke_speeds_m_s)]
    gap, _ = strike_lengths(speed)
    faces = geometry.face_candidates(polygon, radius_m, gap_m=gap,
                                     min_enclosure=0.0)
    near = CollisionModel(polygon, [(
        target[0], target[1], radius_m + _POKE_PLAN_MARGIN_M)])
    if not near.is_free(q):
        # A short poke can leave the target within the margin of where
        # the arm now is: plan around the target itself.
        near = CollisionModel(polygon, [(
            target[0], target[1], radius_m + _POKE_NEAR_MARGIN_M)])
    start = len(faces) and (k // _POKE_DIRECTIONS) % max(1, len(faces))
    for face in faces[start:] + faces[:start]:
        strike = _face_strike(planning, q, polygon, near, face, target,
                              radius_m, direction, gap, speed,
                              seed=planning.setup.seed + k)
        if strike is None:
            continue
        path, push, cruise = strike
        _start_poke(planning, status, t, target, path, push, direction)
        status.actions += 1
        say(status, t, f"poke {k + 1}: {cruise:.2f} m/s toward "
            f"{math.degrees(angle):.0f}° with face {face.edge_index}")
        return True
    return False


def _learn_from_poke(status: PlannerStatus, contact, seen, t):
    """After a poke settles: its impulse and the displacement the camera
    saw become a row, when the poke was felt as one contact of the tool."""
    felt = contact.contact_count - status.contacts_seen
    if felt > 1:
        # The solver keeps the last contact's impulse only: a poke
        # felt as several contacts has no single impulse to learn.
        say(status, t, f"poke felt as {felt} contacts; not learned")
    elif felt == 0:
        say(status, t, "poke felt no contact; not learned")
    elif contact.on_arm:
        # The skin feels a touch but measures no impulse (it is
        # sampled, not integrated over the sensor's window): the
        # memory learns what the tool's pushes do.
        say(status, t, "poke felt on the arm; not learned")
    elif seen is not None:
        status.pokes.append((
            np.asarray(contact.impulse_W, float).copy(),
            float(contact.torque_impulse_Nms),
            seen[0] - status.poke_start_W))
        say(status, t, f"poke {len(status.pokes)}: impulse "
            f"{np.linalg.norm(contact.impulse_W):.3f} N·s, "
            f"moved {np.linalg.norm(status.pokes[-1][2]):.3f} m")
    status.poke_start_W = None
    status.contacts_seen = contact.contact_count


def step_learning(planning: Planning, status: PlannerStatus, inputs, t, q):
    """One step of the `learn` phase: run the motions in turn, learn from
    each poke once it settles, and poke again until learn_pokes are done
    or the camera sees no target."""
    motion = status.motion
    if motion is not None and t < motion.end_s:
        return
    if status.queue:
        following = status.queue.pop(0)
        status.motion = Motion(following.kind,
                               shifted(following.trajectory, t))
        return
    last = None if status.target_view is None else status.target_view[0]
    seen = visible_target(inputs.observations, inputs.schema, last)
    if motion is not None and motion.kind == MotionKind.SETTLE and (
            status.poke_start_W is not None):
        # Once per poke (a variation without a placement leaves the
        # last settle as the motion).
        _learn_from_poke(status, inputs.contact, seen, t)
    if seen is None:
        finish(status, t, None, "the camera sees no target", q)
        return
    status.target_view = seen
    if status.seen_radius_m is None:
        # The target's size as the camera sees it, at rest and apart
        # from the tool (no poke yet); the pokes plan with it.
        status.seen_radius_m = math.sqrt(seen[2] / math.pi)
    if status.actions >= planning.setup.learn_pokes:
        finish(status, t, None, f"learned from {len(status.pokes)} pokes", q)
        return
    if not plan_poke(planning, status, t, q, tool_polygon(inputs.schema),
                     seen[0]):
        status.actions += 1  # skip this poke's variation
        say(status, t, "no poke placement for this variation")
