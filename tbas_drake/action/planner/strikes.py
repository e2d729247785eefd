"""Strikes: a face of the tool driven into the target at a chosen speed,
braking just as it meets it, so that the target leaves the face at once and
slides on the impulse alone (`tbas learn`'s pokes, and the retrieval's
strikes). Also what impulse a strike at a given speed delivers: the target
meets the arm and tool's effective mass at the struck point, which the
robot computes from its own arm model and the assimilated tool (a heavy
tool delivers more)."""

import math

import numpy as np
from shapely import affinity
from shapely.geometry import Point, Polygon

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.cartesian import (
    cartesian_pull,
    smoothstep,
    smoothstep_integral,
)
from tbas_drake.action.motion_planning.kinematics import (
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import QUINTIC_PEAK_VELOCITY
from tbas_drake.action.planner.config import Planning
from tbas_drake.core.arm_model import ArmModel, PlanarBody
from tbas_drake.core.planar import perp, rotation

MIN_STRIKE_GAP_M = 0.05  # a strike starts with the face at least this far away
# A strike: the face reaches its cruise speed, starts braking
# (quintic ramp, peak deceleration STRIKE_ACCELERATION_M_S2) just before it
# meets the target, and meets it at this fraction of the braking ramp (1:
# braking starts, 0: stopped). At 0.8 the face still moves at about 0.9 of
# the cruise speed and already decelerates at about 0.6 of the peak (18
# m/s² ≫ μg ≈ 2.9 m/s²), so the target leaves the face at once and slides
# on the impulse alone, without being caught again (a shove: the impulse
# then mostly balances friction and says little about the slide). Measured
# on T and cloud: the target then slides s ≈ 3.6·|J|², J up to 0.22 N·s
# and s up to 17 cm at 1.2 m/s, about as the sliding physics says; a
# softer brake met at half speed (0.5, 12 m/s²) reached only 2 cm.
BRAKE_FRACTION = 0.8
STRIKE_ACCELERATION_M_S2 = 30.0
_CRUISE_BEFORE_BRAKE_M = 0.015  # at cruise speed this long before braking
# A whole ramp runs this fraction of its time's cruise distance (∫₀¹ h).
_RAMP_DISTANCE_FRACTION = 0.5
# The strike is sampled this often, and placed again for a lower cruise
# speed (at most this many times) until the speed the joints allow is
# within this fraction of the one it was placed for.
_STRIKE_SAMPLE_S = 0.01
_STRIKE_TRIES = 3
_CRUISE_KEPT = 0.98

# Where the outline first touches the target: searched in steps of
# _TOUCH_STEP_M up to _TOUCH_SEARCH_GAPS gaps, then bisected to
# _TOUCH_TOLERANCE_M, against the disk drawn with this many segments per
# quarter.
_TOUCH_STEP_M = 0.002
_TOUCH_SEARCH_GAPS = 2
_TOUCH_TOLERANCE_M = 5e-4
_DISK_QUAD_SEGMENTS = 16
# The face meets the target at this fraction of its cruise speed (the
# smoothstep's value at the braking fraction: about 0.94).
CONTACT_SPEED_FRACTION = float(smoothstep(BRAKE_FRACTION))


def strike_lengths(speed: float) -> tuple[float, float]:
    """(gap, overshoot) of a strike at cruise `speed` (see the constants
    above): the distance the face runs before it meets the target (run-up
    ramp, cruise, the braking up to the contact; at least
    MIN_STRIKE_GAP_M) and the distance it runs on after the contact until
    it stops."""
    ramp_s = QUINTIC_PEAK_VELOCITY * speed / STRIKE_ACCELERATION_M_S2
    # s over the last x of a braking ramp: speed·ramp·∫₀ˣ h, h the smoothstep.
    after = speed * ramp_s * smoothstep_integral(BRAKE_FRACTION)
    before = speed * ramp_s * _RAMP_DISTANCE_FRACTION - after
    gap = (speed * ramp_s * _RAMP_DISTANCE_FRACTION
           + _CRUISE_BEFORE_BRAKE_M + before)
    return max(gap, MIN_STRIKE_GAP_M), after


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
    braking fraction BRAKE_FRACTION. When the joint velocity
    limits lower the cruise speed, the stop is placed again for the
    lower speed. (None, speed) when the line is out of reach."""
    cruise, push = speed, None
    for _ in range(_STRIKE_TRIES):
        _, overshoot = strike_lengths(cruise)
        length = gap + overshoot
        push = cartesian_pull(
            q_start, point_G, p0 + length * direction, speed_m_s=cruise,
            acceleration_m_s2=STRIKE_ACCELERATION_M_S2,
            sample_period_s=_STRIKE_SAMPLE_S)
        if push is None:
            return None, speed
        # duration = length / v + c·v (c v: the two ramps' extra time).
        c = QUINTIC_PEAK_VELOCITY / STRIKE_ACCELERATION_M_S2
        duration = push.end_time() - push.start_time()
        planned = (duration - math.sqrt(max(
            duration**2 - 4 * c * length, 0.0))) / (2 * c)
        if planned >= _CRUISE_KEPT * cruise:
            break
        cruise = planned
    return push, cruise


def face_strike(planning: Planning, q, polygon, near, face, target,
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




def contact_point_jacobian(arm: ArmModel, q, point_G) -> np.ndarray:
    """(2, 3): the velocity in W of the tool point `point_G` per joint
    velocity."""
    J = arm.hand_jacobian(q)
    phi = arm.hand_pose(q)[2]
    r_W = rotation(phi) @ np.asarray(point_G, float)
    return J[:2] + np.outer(perp(r_W), J[2])


def joint_limited_speed_m_s(arm: ArmModel, q, point_G, direction_W,
                            limits_rad_s) -> float:
    """The fastest the tool point `point_G` can move along `direction_W`
    at joint angles `q` with the hand angle held (as a strike moves it)
    and every joint within its speed limit."""
    J = np.vstack([contact_point_jacobian(arm, q, point_G),
                   arm.hand_jacobian(q)[2]])
    try:
        rates = np.linalg.solve(J, [*np.asarray(direction_W, float), 0.0])
    except np.linalg.LinAlgError:
        return 0.0
    return float(1.0 / np.max(np.abs(rates) / np.asarray(limits_rad_s)))


def effective_mass_kg(arm: ArmModel, q, point_G, direction_W,
                      payload: PlanarBody | None) -> float:
    """The mass the target meets when struck by the tool point `point_G`
    moving along `direction_W`: 1 / (uᵀ J M⁻¹ Jᵀ u), M the arm's mass
    matrix with the assimilated tool as payload (over a contact of a few
    milliseconds the servo barely acts: the arm is its inertia)."""
    J = contact_point_jacobian(arm, q, point_G)
    u = np.asarray(direction_W, float)
    u = u / np.linalg.norm(u)
    M = arm.mass_matrix(np.asarray(q, float), payload)
    Ju = J.T @ u
    return float(1.0 / (Ju @ np.linalg.solve(M, Ju)))


def strike_impulse_Ns(contact_speed_m_s: float, effective_mass: float,
                      target_mass_kg: float) -> float:
    """The impulse a plastic collision gives a free target of
    `target_mass_kg` struck at `contact_speed_m_s` by `effective_mass`:
    v·m·Λ/(m + Λ)."""
    reduced = target_mass_kg * effective_mass / (
        target_mass_kg + effective_mass)
    return float(contact_speed_m_s * reduced)


def contact_speed_for_impulse(impulse_Ns: float, effective_mass: float,
                              target_mass_kg: float) -> float:
    """The contact speed at which a strike delivers `impulse_Ns` (the
    inverse of strike_impulse_Ns)."""
    reduced = target_mass_kg * effective_mass / (
        target_mass_kg + effective_mass)
    return float(impulse_Ns / reduced)


def target_mass_from_strike(impulse_Ns: float, contact_speed_m_s: float,
                            effective_mass: float) -> float | None:
    """The target's mass that makes strike_impulse_Ns give the felt
    impulse: m = JΛ/(vΛ − J); None when the impulse is as large as the
    arm's own momentum (no finite mass explains it)."""
    momentum = contact_speed_m_s * effective_mass
    if impulse_Ns <= 0 or momentum <= impulse_Ns:
        return None
    return float(impulse_Ns * effective_mass / (momentum - impulse_Ns))
