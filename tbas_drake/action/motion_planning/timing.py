"""Time parameterisation of joint paths for the ArmController: rest-to-rest
quintic segments within velocity and acceleration limits, and the desired
state [q_d, v_d, v̇_d] of a trajectory at a time (StateEvaluator: the same
at the control rate)."""

import bisect

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tbas_drake.core.arm_model import ArmParameters

DEFAULT_ACCELERATION_LIMITS_RAD_S2 = (6.0, 8.0, 10.0)

# Rest-to-rest quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: peak ds/dτ and d²s/dτ².
QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
_QUINTIC_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
# Six samples of a quintic determine it exactly.
_QUINTIC_SAMPLES = 6
# Waypoints that differ by no more than this in every joint are one.
_SAME_WAYPOINT_RAD = 1e-12


def limits_or_default(values, default) -> np.ndarray:
    """`values` (or, if None, `default`) as a float array."""
    return np.asarray(default if values is None else values, dtype=float)


def hold(q, start_time_s: float, duration_s: float) -> PiecewisePolynomial:
    """q held still from `start_time_s` for `duration_s`."""
    q = np.asarray(q, float)[:, None]
    return PiecewisePolynomial.FirstOrderHold(
        [start_time_s, start_time_s + duration_s], np.hstack([q, q])
    )


def quintic_segment(q_from, q_to, start_time_s: float,
                    duration_s: float) -> PiecewisePolynomial:
    """The rest-to-rest quintic q_from → q_to (float arrays) over
    `duration_s` from `start_time_s`."""
    tau = np.linspace(0.0, 1.0, _QUINTIC_SAMPLES)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    samples = q_from[:, None] + np.outer(q_to - q_from, s)
    return PiecewisePolynomial.LagrangeInterpolatingPolynomial(
        start_time_s + duration_s * tau, samples
    )


def segment_duration(
    q_from, q_to, velocity_limits, acceleration_limits
) -> float:
    """The shortest duration of a rest-to-rest quintic q_from → q_to whose
    joint velocities and accelerations stay within the limits."""
    delta = np.abs(np.asarray(q_to, float) - np.asarray(q_from, float))
    by_velocity = QUINTIC_PEAK_VELOCITY * delta / velocity_limits
    by_acceleration = np.sqrt(
        _QUINTIC_PEAK_ACCELERATION * delta / acceleration_limits
    )
    return float(max(np.max(by_velocity), np.max(by_acceleration)))


def time_parameterize(
    path,
    *,
    velocity_limits=None,
    acceleration_limits=None,
    start_time_s: float = 0.0,
    parameters: ArmParameters | None = None,
    min_segment_s: float = 0.05,
) -> PiecewisePolynomial:
    """q(t) along the piecewise-linear joint path `path`, stopping at every
    waypoint: each edge is a rest-to-rest quintic in time (q, v, v̇
    continuous, v = v̇ = 0 at each waypoint), so the motion stays exactly on
    the checked edges. Limits default to ArmParameters.velocity_limit_rad_s
    and DEFAULT_ACCELERATION_LIMITS_RAD_S2."""
    params = parameters or ArmParameters()
    v_max = limits_or_default(velocity_limits, params.velocity_limit_rad_s)
    a_max = limits_or_default(acceleration_limits,
                              DEFAULT_ACCELERATION_LIMITS_RAD_S2)
    points = [np.asarray(q, dtype=float) for q in path]
    kept = [points[0]]
    for q in points[1:]:
        if np.max(np.abs(q - kept[-1])) > _SAME_WAYPOINT_RAD:
            kept.append(q)
    t = float(start_time_s)
    if len(kept) == 1:
        return hold(kept[0], t, min_segment_s)
    trajectory = None
    for q_from, q_to in zip(kept, kept[1:]):
        duration = max(
            min_segment_s, segment_duration(q_from, q_to, v_max, a_max)
        )
        segment = quintic_segment(q_from, q_to, t, duration)
        if trajectory is None:
            trajectory = segment
        else:
            trajectory.ConcatenateInTime(segment)
        t += duration
    return trajectory


def desired_state(trajectory: PiecewisePolynomial, t: float) -> np.ndarray:
    """[q_d, v_d, v̇_d] (9,) for the ArmController at time t; before the
    start and after the end the trajectory's end point, at rest."""
    start, end = trajectory.start_time(), trajectory.end_time()
    if t <= start or t >= end:
        q = trajectory.value(start if t <= start else end)[:, 0]
        return np.concatenate([q, np.zeros(2 * len(q))])
    return np.concatenate(
        [
            trajectory.value(t)[:, 0],
            trajectory.EvalDerivative(t, 1)[:, 0],
            trajectory.EvalDerivative(t, 2)[:, 0],
        ]
    )


class StateEvaluator:
    """desired_state(trajectory, ·) for one trajectory, at the control rate:
    each segment's polynomials (and their first two derivatives) as plain
    coefficient lists, evaluated by Horner's rule. Drake's value and
    EvalDerivative allocate three arrays per call, most of the planner's
    cost at 1 kHz; this agrees with them to rounding."""

    def __init__(self, trajectory: PiecewisePolynomial):
        self._breaks = list(trajectory.get_segment_times())
        self._rows = trajectory.rows()
        self._segments = []
        for k in range(trajectory.get_number_of_segments()):
            rows = []
            for r in range(self._rows):
                c = [float(a) for a in
                     trajectory.getPolynomial(k, r, 0).GetCoefficients()]
                d1 = [i * c[i] for i in range(1, len(c))]
                d2 = [i * d1[i] for i in range(1, len(d1))]
                rows.append((c[::-1], d1[::-1], d2[::-1]))  # highest first
            self._segments.append(rows)
        self._start, self._end = self._breaks[0], self._breaks[-1]
        self._at_start = desired_state(trajectory, self._start).tolist()
        self._at_end = desired_state(trajectory, self._end).tolist()

    def __call__(self, t: float) -> list[float]:
        """[q_d, v_d, v̇_d] at time t, as desired_state."""
        if t <= self._start:
            return self._at_start
        if t >= self._end:
            return self._at_end
        k = bisect.bisect_right(self._breaks, t) - 1
        x = t - self._breaks[k]
        n = self._rows
        out = [0.0] * (3 * n)
        for r, polynomials in enumerate(self._segments[k]):
            for order, coefficients in enumerate(polynomials):
                value = 0.0
                for a in coefficients:
                    value = value * x + a
                out[order * n + r] = value
        return out
