"""Planar kinematics of the arm holding a tool, from the robot's own model
(ArmParameters): closed-form inverse kinematics of the 3-link arm within
the joint limits, and hand poses that put a point of the tool somewhere.

Frames: W is the world; G the grip frame at the tip of link 3, x along the
hand. A planar pose is (x, y, φ) with φ = q1 + q2 + q3. `point_G` is a
point of the tool in G; `normal_G` a unit direction in G.
"""

import numpy as np

from tbas_drake.core.arm_model import ArmParameters
from tbas_drake.core.planar import rotation, wrap_angle

_TWO_PI = 2.0 * np.pi
# A q2 = acos(c) argument this far beyond ±1 still counts as the boundary.
_IK_TOLERANCE = 1e-9
# An angle this far above a joint's upper limit is at the limit.
_LIMIT_TOLERANCE_RAD = 1e-12
# Two IK solutions this close in every joint are one.
_SAME_SOLUTION_RAD = 1e-9


def tool_point_W(hand_pose, point_G) -> np.ndarray:
    """p_WP: where the tool point `point_G` is when G is at `hand_pose`."""
    x, y, phi = np.asarray(hand_pose, dtype=float)
    return np.array([x, y]) + rotation(phi) @ np.asarray(point_G, float)


def hand_angle_for_normal(normal_G, direction_W) -> float:
    """φ such that the tool direction `normal_G` points along
    `direction_W` in W."""
    n = np.asarray(normal_G, dtype=float)
    d = np.asarray(direction_W, dtype=float)
    return wrap_angle(np.arctan2(d[1], d[0]) - np.arctan2(n[1], n[0]))


def hand_pose_at_angle(p_W, point_G, hand_angle_rad: float) -> np.ndarray:
    """X_WG (x, y, φ) that puts `point_G` at `p_W` with the hand at φ."""
    phi = float(hand_angle_rad)
    p = np.asarray(p_W, dtype=float) - rotation(phi) @ np.asarray(
        point_G, dtype=float
    )
    return np.array([p[0], p[1], phi])


def hand_pose_for_tool_point(p_W, direction_W, point_G, normal_G) -> np.ndarray:
    """X_WG (x, y, φ) that puts the tool point `point_G` at `p_W` with the
    tool face's outward normal `normal_G` pointing along `direction_W`."""
    phi = hand_angle_for_normal(normal_G, direction_W)
    return hand_pose_at_angle(p_W, point_G, phi)


def _in_range(angle: float, lower: float, upper: float) -> float | None:
    """The representative angle + 2πk inside [lower, upper], or None."""
    k = np.ceil((lower - angle) / _TWO_PI)
    candidate = angle + k * _TWO_PI
    if candidate <= upper + _LIMIT_TOLERANCE_RAD:
        return float(min(candidate, upper))
    return None


def solve_ik(
    hand_pose, elbow: int = 1, parameters: ArmParameters | None = None
) -> np.ndarray | None:
    """Closed-form IK of the planar 3-link arm: q with G at `hand_pose`
    (x, y, φ; φ taken modulo 2π), on the elbow branch sign(q2) = `elbow`
    (+1 or -1), within the joint limits; None if out of reach or limits."""
    params = parameters or ArmParameters()
    L1, L2, L3 = params.link_lengths_m
    lower = params.position_lower_rad
    upper = params.position_upper_rad
    x, y, phi = np.asarray(hand_pose, dtype=float)
    wrist = np.array([x, y]) - L3 * np.array([np.cos(phi), np.sin(phi)])
    r2 = float(wrist @ wrist)
    c2 = (r2 - L1**2 - L2**2) / (2 * L1 * L2)
    if abs(c2) > 1 + _IK_TOLERANCE:
        return None
    q2 = (1.0 if elbow >= 0 else -1.0) * float(np.arccos(np.clip(c2, -1, 1)))
    q1 = float(
        np.arctan2(wrist[1], wrist[0])
        - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    )
    if not lower[1] <= q2 <= upper[1]:
        return None
    q1 = _in_range(q1, lower[0], upper[0])
    if q1 is None:
        return None
    q3 = _in_range(phi - q1 - q2, lower[2], upper[2])
    if q3 is None:
        return None
    return np.array([q1, q2, q3])


def ik_solutions(
    hand_pose, parameters: ArmParameters | None = None
) -> list[np.ndarray]:
    """Every IK solution within the joint limits (at most one per elbow
    branch; one when the arm is stretched or folded flat)."""
    solutions = []
    for elbow in (1, -1):
        q = solve_ik(hand_pose, elbow, parameters)
        if q is not None and not any(
            np.allclose(q, other, atol=_SAME_SOLUTION_RAD)
            for other in solutions
        ):
            solutions.append(q)
    return solutions


def solve_ik_nearest(
    hand_pose, q_reference, parameters: ArmParameters | None = None
) -> np.ndarray | None:
    """The IK solution closest (joint-space norm) to `q_reference`."""
    solutions = ik_solutions(hand_pose, parameters)
    if not solutions:
        return None
    q_ref = np.asarray(q_reference, dtype=float)
    return min(solutions, key=lambda q: float(np.linalg.norm(q - q_ref)))


def reachable(hand_pose, parameters: ArmParameters | None = None) -> bool:
    """Whether some joint configuration within the limits puts G at
    `hand_pose` (collisions not considered)."""
    return bool(ik_solutions(hand_pose, parameters))
