"""Straight-line Cartesian pulls: q(t) that moves a point of the tool along
a straight line (the hand angle turning linearly), with smooth speed ramps,
on the IK branch continuous from the start, within the joint velocity
limits."""

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import (
    hand_pose_at_angle,
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.timing import (
    QUINTIC_PEAK_VELOCITY,
    limits_or_default,
    time_parameterize,
)
from tbas_drake.core.arm_model import ArmModel, ArmParameters
from tbas_drake.core.planar import rotation, wrap_angle

# A line (or turn) shorter than this is no move at all.
_NO_MOVE = 1e-6
# A tool point this close to G still sweeps an arc as if this far out.
_MIN_ARC_RADIUS_M = 0.05
# Tries at lowering the speed until the joint velocities fit the limits,
# and the margin each try keeps below the speed that would just fit.
_SPEED_TRIES = 4
_SPEED_MARGIN = 0.95
# A hand Jacobian with |det| below this is singular.
_SINGULAR_DET = 1e-9


def smoothstep(x):
    """h(x) = 10x³ − 15x⁴ + 6x⁵: ṡ/speed during a ramp up."""
    return 10 * x**3 - 15 * x**4 + 6 * x**5


def smoothstep_integral(x):
    """∫₀ˣ h, with ∫₀¹ h = 1/2."""
    return 2.5 * x**4 - 3 * x**5 + x**6


def _speed_profile(length: float, speed: float, acceleration: float):
    """s(t), ṡ(t) along a straight line of `length`: ṡ ramps up and down
    smoothly (quintic smoothstep) with peak acceleration ≤ `acceleration`
    and cruises at `speed`. Returns (duration, function t -> (s, ṡ))."""
    ramp = QUINTIC_PEAK_VELOCITY * speed / acceleration
    if speed * ramp > length:  # too short to reach the cruise speed
        speed = np.sqrt(length * acceleration / QUINTIC_PEAK_VELOCITY)
        ramp = QUINTIC_PEAK_VELOCITY * speed / acceleration
    duration = length / speed + ramp

    def profile(t: float) -> tuple[float, float]:
        if t <= ramp:
            x = t / ramp
            return (speed * ramp * smoothstep_integral(x),
                    speed * smoothstep(x))
        if t >= duration - ramp:
            x = (duration - t) / ramp
            return (length - speed * ramp * smoothstep_integral(x),
                    speed * smoothstep(x))
        return speed * ramp / 2 + speed * (t - ramp), speed

    return duration, profile


def _reachable_fraction(
    q_start,
    point_G,
    p0,
    p1,
    phi0,
    phi1,
    params,
    max_joint_jump_rad,
    step_m: float = 0.002,
) -> float:
    """The largest fraction of the line p0 → p1 (hand angle φ0 → φ1) that
    IK follows continuously from q_start."""
    count = max(2, int(np.ceil(np.linalg.norm(p1 - p0) / step_m)) + 1)
    q_previous = np.asarray(q_start, dtype=float)
    reached = 0.0
    for fraction in np.linspace(0.0, 1.0, count):
        hand = hand_pose_at_angle(
            p0 + fraction * (p1 - p0), point_G, phi0 + fraction * (phi1 - phi0)
        )
        q = solve_ik_nearest(hand, q_previous, params)
        if q is None or np.max(np.abs(q - q_previous)) > max_joint_jump_rad:
            break
        reached, q_previous = float(fraction), q
    # Keep clear of the boundary, where the Jacobian is singular.
    return max(0.0, reached - 2.0 / (count - 1)) if reached < 1.0 else 1.0


def _pull_line(arm: ArmModel, params: ArmParameters, q_start, point_G, end_W,
               hand_angle_end_rad, allow_partial: bool,
               max_joint_jump_rad: float):
    """(p0, p1, φ0, φ1): the tool point's line and the hand angle's turn
    (cut where IK leaves the arm's reach with `allow_partial`); None if it
    cannot move at all."""
    x0, y0, phi0 = arm.hand_pose(q_start)
    p0 = tool_point_W((x0, y0, phi0), point_G)
    p1 = np.asarray(end_W, dtype=float)
    phi1 = (
        phi0
        if hand_angle_end_rad is None
        else phi0 + wrap_angle(hand_angle_end_rad - phi0)
    )
    if allow_partial:
        fraction = _reachable_fraction(
            q_start, point_G, p0, p1, phi0, phi1, params, max_joint_jump_rad
        )
        if fraction <= 0.0:
            return None
        p1 = p0 + fraction * (p1 - p0)
        phi1 = phi0 + fraction * (phi1 - phi0)
    return p0, p1, phi0, phi1


def _sample_pull(arm: ArmModel, params: ArmParameters, q_start, point_G,
                 line, times, profile, max_joint_jump_rad: float):
    """q and v (lists) at `times` along the line (p0, direction, length,
    φ0, φ1, path_length) with the speed profile; None when a sample is out
    of reach or limits, the IK branch jumps or the arm is singular."""
    p0, direction, length, phi0, phi1, path_length = line
    qs, vs = [], []
    q_previous = q_start
    for t in times:
        s, s_dot = profile(t)
        fraction = s / path_length
        phi = phi0 + fraction * (phi1 - phi0)
        phi_dot = s_dot / path_length * (phi1 - phi0)
        p = p0 + fraction * length * direction
        p_dot = s_dot / path_length * length * direction
        hand = hand_pose_at_angle(p, point_G, phi)
        q = solve_ik_nearest(hand, q_previous, params)
        if q is None or np.max(np.abs(q - q_previous)) > (
            max_joint_jump_rad
        ):
            return None
        # ṗ_G = ṗ_P − φ̇ ẑ × (R(φ) p_GP).
        r = rotation(phi) @ point_G
        hand_velocity = np.array(
            [p_dot[0] + phi_dot * r[1], p_dot[1] - phi_dot * r[0], phi_dot]
        )
        J = arm.hand_jacobian(q)
        if abs(np.linalg.det(J)) < _SINGULAR_DET:
            return None
        qs.append(q)
        vs.append(np.linalg.solve(J, hand_velocity))
        q_previous = q
    return qs, vs


def _samples_within_limits(arm, params, q_start, point_G, line, *, speed,
                           acceleration, sample_period_s, v_max,
                           max_joint_jump_rad):
    """(times, qs, vs) of the pull at the highest speed up to `speed`
    whose joint velocities stay within `v_max` (qs, vs as (3, n)); None if
    a sample fails or no speed tried fits."""
    path_length = line[-1]
    for _ in range(_SPEED_TRIES):
        duration, profile = _speed_profile(path_length, speed, acceleration)
        count = max(2, int(np.ceil(duration / sample_period_s)) + 1)
        times = np.linspace(0.0, duration, count)
        samples = _sample_pull(arm, params, q_start, point_G, line, times,
                               profile, max_joint_jump_rad)
        if samples is None:
            return None
        qs, vs = np.array(samples[0]).T, np.array(samples[1]).T
        ratio = float(np.max(np.abs(vs) / v_max[:, None]))
        if ratio <= 1.0:
            return times, qs, vs
        speed = speed / ratio * _SPEED_MARGIN
    return None


def cartesian_pull(
    q_start,
    point_G,
    end_W,
    *,
    speed_m_s: float = 0.05,
    acceleration_m_s2: float = 0.3,
    hand_angle_end_rad: float | None = None,
    sample_period_s: float = 0.02,
    velocity_limits=None,
    start_time_s: float = 0.0,
    model: CollisionModel | None = None,
    parameters: ArmParameters | None = None,
    max_joint_jump_rad: float = 0.3,
    allow_partial: bool = False,
) -> PiecewisePolynomial | None:
    """q(t) that moves the tool point `point_G` from where it is at
    `q_start` along the straight line to `end_W` at `speed_m_s` (smooth
    ramps, starting and ending at rest), the hand angle turning linearly
    from its start value to `hand_angle_end_rad` (None: kept). IK on samples
    `sample_period_s` apart, on the branch continuous from q_start, joint
    velocities from the Jacobian; the speed is lowered as needed to respect
    the joint velocity limits. None when a sample is out of reach or
    limits, the IK branch jumps, or (with `model`) the swept path is in
    collision. With `allow_partial`, the line is first cut where it leaves
    the arm's reach (IK continuous from q_start), and the pull ends there
    (None only if it cannot move at all)."""
    params = parameters or ArmParameters()
    arm = ArmModel(params)
    v_max = limits_or_default(velocity_limits, params.velocity_limit_rad_s)
    q_start = np.asarray(q_start, dtype=float)
    point_G = np.asarray(point_G, dtype=float)
    ends = _pull_line(arm, params, q_start, point_G, end_W,
                      hand_angle_end_rad, allow_partial, max_joint_jump_rad)
    if ends is None:
        return None
    p0, p1, phi0, phi1 = ends
    length = float(np.linalg.norm(p1 - p0))
    if length < _NO_MOVE and abs(phi1 - phi0) < _NO_MOVE:
        return time_parameterize([q_start], start_time_s=start_time_s)
    direction = (p1 - p0) / length if length >= _NO_MOVE else np.zeros(2)
    # Parameterise by the longer of the line and the arc the point sweeps.
    arc = abs(phi1 - phi0) * max(float(np.linalg.norm(point_G)),
                                 _MIN_ARC_RADIUS_M)
    path_length = max(length, arc)
    samples = _samples_within_limits(
        arm, params, q_start, point_G,
        (p0, direction, length, phi0, phi1, path_length),
        speed=float(speed_m_s), acceleration=acceleration_m_s2,
        sample_period_s=sample_period_s, v_max=v_max,
        max_joint_jump_rad=max_joint_jump_rad)
    if samples is None:
        return None
    times, qs, vs = samples
    qs[:, 0] = q_start
    vs[:, 0] = 0.0
    vs[:, -1] = 0.0
    if model is not None and not model.is_path_free(list(qs.T)):
        return None
    return PiecewisePolynomial.CubicHermite(times + start_time_s, qs, vs)
