"""What the arm can carry: the joint torques a tool needs, from the arm's
model (models/arm.sdf) with the tool welded at G, against the joints'
effort limits.

The arm turns about z and gravity acts along −z, parallel to every joint
axis: holding a tool still needs no torque, whatever its mass. What limits
the payload is dynamic, the torque the robot's own motions need with the
tool in the hand,

    τ(t) = M(q) q̈ + C(q, q̇) q̇ + D q̇ − τ_g(q)   (τ_g = 0 here),

by Drake's inverse dynamics of the arm with the tool's true spatial
inertia (the tool file's, tools.py) welded at G, plus the SDF's joint
damping D. Two families of motion are checked:

- the swing (swing.py), which every tool makes, at its exact q, q̇, q̈;
- the planner's joint-space motions (motion_planning.timing.time_parameterize:
  transits, swing-ins): rest-to-rest quintics with each joint within its
  velocity limit (the SDF's) and acceleration limit (the planner's). At a
  phase of a quintic in direction d, the torque is A + B + E: A linear in
  the acceleration, B the Coriolis and centrifugal term (quadratic in the
  velocity), E the damping. As a segment lengthens, first its peak
  acceleration stays at the limit while its velocity grows (A + B μ² + E μ,
  μ from 0 to 1), then its velocity stays while its acceleration falls
  (A ν + B + E, ν from 1 to 0); so the worst segment is the shortest, the
  longest, the one where both limits are met, or the quadratic's vertex.
  This is taken over directions d (each joint's share −1, −½, 0, ½ or 1),
  41 phases and configurations (q2, q3) on a 13 × 13 grid of their ranges
  (the dynamics do not depend on q1). The joint ranges are not imposed on
  the segment, so the worst case may be longer than a range allows: an
  upper bound, except that between the grids' points a segment may need
  a little more (none of a test's random planner segments does).

The sweeps (0.25 rad/s) and Cartesian pulls (0.08 m/s) are slower still;
the strikes of `tbas learn` (12 m/s² at the face) are not covered.

Slowing a motion by a factor k in time divides its inertial and Coriolis
torques by k²: a joint that needs r times its effort limit can follow the
motion at 1/√r of its planned speed, and the controller, which clips its
torques to the limits, makes the arm lag its plan by about that much. A
tool is refused when some joint would need more than MAX_OVERLOAD (4×) its
effort limit: the arm would follow its motions at less than half their
planned speed. (Measured with the T's outline at 3, 7, 15 and 30 kg, the
swing needs 1.4, 3.1, 6.7 and 13.5× joint 3's limit: the 3 and 7 kg T
retrieve the default target in 2 actions; at 15 kg the arm, lagging its
plan, feels contacts where there are none (7 of its 8) and needs 4; at
30 kg such false contacts end it `not_found`, the target untouched.)
"""

from dataclasses import dataclass
import functools
import itertools

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from tbas_drake.action.motion_planning.timing import (
    DEFAULT_ACCELERATION_LIMITS_RAD_S2,
)
from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_plant import AddArm
from tbas_drake.world.tools import (
    MassProperties,
    ToolFileError,
    ToolSpec,
    load_tool,
)

MAX_OVERLOAD = 4.0
JOINT_NAMES = ("joint1", "joint2", "joint3")
# Rest-to-rest quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: peak ds/dτ and d²s/dτ².
_PEAK_VELOCITY = 15.0 / 8.0
_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
_SWING_SAMPLE_S = 0.002
_GRID = 13  # configurations per joint (q2, q3)
_PHASES = 41
_DIRECTION_STEPS = (-1.0, -0.5, 0.0, 0.5, 1.0)


@dataclass(frozen=True)
class PayloadCheck:
    """The largest torque each joint needs with the tool, and where."""

    needed_Nm: np.ndarray  # (3,)
    effort_limit_Nm: np.ndarray  # (3,)
    motion: tuple[str, str, str]  # the motion that needs it, per joint

    @property
    def ratios(self) -> np.ndarray:
        return self.needed_Nm / self.effort_limit_Nm

    @property
    def joint(self) -> int:
        """The joint (0-based) nearest its limit, or farthest beyond it."""
        return int(np.argmax(self.ratios))

    @property
    def overload(self) -> float:
        return float(self.ratios[self.joint])

    @property
    def carried(self) -> bool:
        return self.overload <= MAX_OVERLOAD


class ArmWithPayload:
    """The arm of models/arm.sdf with a rigid payload welded at G (none:
    the bare arm), in a continuous MultibodyPlant of its own."""

    def __init__(self, payload: MassProperties | None):
        plant = MultibodyPlant(0.0)
        arm = AddArm(plant)
        if payload is not None:
            body = plant.AddRigidBody(
                "payload", plant.AddModelInstance("payload"),
                payload.to_spatial_inertia())
            plant.WeldFrames(plant.GetFrameByName("grip", arm),
                             body.body_frame())
        plant.Finalize()
        self.plant = plant
        self._context = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)
        joints = [plant.GetJointByName(n, arm) for n in JOINT_NAMES]
        self.damping = np.array([j.default_damping() for j in joints])
        self.velocity_limits = np.array(
            [j.velocity_upper_limits()[0] for j in joints])
        self.position_lower = np.array(
            [j.position_lower_limits()[0] for j in joints])
        self.position_upper = np.array(
            [j.position_upper_limits()[0] for j in joints])
        by_joint = {plant.get_joint_actuator(i).joint().name():
                    plant.get_joint_actuator(i).effort_limit()
                    for i in plant.GetJointActuatorIndices()}
        self.effort_limits = np.array([by_joint[n] for n in JOINT_NAMES])

    def torques(self, q, v, vdot) -> np.ndarray:
        """τ = M q̈ + C q̇ + D q̇ − τ_g: the joint torques for q̈ at (q, q̇)."""
        plant, context = self.plant, self._context
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        return (plant.CalcInverseDynamics(context, vdot, self._forces)
                + self.damping * np.asarray(v)
                - plant.CalcGravityGeneralizedForces(context))

    def mass_matrix(self, q) -> np.ndarray:
        self.plant.SetPositions(self._context, q)
        return self.plant.CalcMassMatrix(self._context)

    def coriolis(self, q) -> np.ndarray:
        """(3, 3, 3) C with C q̇ q̇ = Σ_ij C[:, i, j] q̇_i q̇_j, the bias
        term C(q, q̇) q̇ (quadratic in q̇), by polarisation."""
        plant, context = self.plant, self._context
        plant.SetPositions(context, q)

        def bias(v):
            plant.SetVelocities(context, v)
            return plant.CalcBiasTerm(context)

        eye = np.eye(len(q))
        single = [bias(e) for e in eye]
        C = np.zeros((len(q), len(q), len(q)))
        for i, j in itertools.combinations_with_replacement(range(len(q)),
                                                            2):
            if i == j:
                C[:, i, i] = single[i]
            else:
                C[:, i, j] = C[:, j, i] = (
                    bias(eye[i] + eye[j]) - single[i] - single[j]) / 2
        return C


def swing_torques(arm: ArmWithPayload, swing: Swing | None = None
                  ) -> np.ndarray:
    """The largest |τ| of each joint along the swing (sampled every 2 ms;
    its q̈ changes over tens of ms)."""
    swing = swing or Swing()
    times = np.arange(swing.rest_s, swing.end_s + 1e-9, _SWING_SAMPLE_S)
    q, v, vdot = swing.sample(times)
    return np.max(np.abs([arm.torques(q[:, k], v[:, k], vdot[:, k])
                          for k in range(len(times))]), axis=0)


def planner_torques(arm: ArmWithPayload, acceleration_limits=None,
                    directions=None, configurations=None) -> np.ndarray:
    """The largest |τ| of each joint over rest-to-rest quintic segments
    within the velocity and acceleration limits (see the module
    docstring), of any length, in each direction d, at each phase of the
    quintic, passing through each configuration. The joint ranges are
    ignored (the worst segment may be longer than a range allows), so
    this bounds the planner's segments from above."""
    a_max = np.asarray(DEFAULT_ACCELERATION_LIMITS_RAD_S2
                       if acceleration_limits is None
                       else acceleration_limits, float)
    v_max = arm.velocity_limits
    if directions is None:
        directions = [d for d in itertools.product(_DIRECTION_STEPS,
                                                   repeat=3) if any(d)]
    d = np.asarray(directions, float)
    # Peak velocity and acceleration of a segment in direction d, at the
    # length where both limits are met (the limiting joints at theirs).
    v_peak = d / np.max(np.abs(d) / v_max, axis=1, keepdims=True)
    a_peak = d / np.max(np.abs(d) / a_max, axis=1, keepdims=True)
    tau = np.linspace(0.0, 1.0, _PHASES)
    velocity_shape = 30 * tau**2 * (1 - tau)**2 / _PEAK_VELOCITY
    acceleration_shape = (60 * tau * (1 - tau) * (1 - 2 * tau)
                          / _PEAK_ACCELERATION)
    if configurations is None:
        q2 = np.linspace(arm.position_lower[1], arm.position_upper[1], _GRID)
        q3 = np.linspace(arm.position_lower[2], arm.position_upper[2], _GRID)
        configurations = [(0.0, a, b) for a in q2 for b in q3]
    worst = np.zeros(3)
    for q in configurations:
        M = arm.mass_matrix(np.asarray(q, float))
        C = arm.coriolis(np.asarray(q, float))
        A = np.einsum("ij,dj->di", M, a_peak)  # per direction, at the peak
        B = np.einsum("kij,di,dj->dk", C, v_peak, v_peak)
        # (direction, phase, joint): at the length where both limits meet.
        A_t = A[:, None, :] * acceleration_shape[None, :, None]
        B_t = B[:, None, :] * velocity_shape[None, :, None] ** 2
        E_t = (arm.damping * v_peak)[:, None, :] * velocity_shape[
            None, :, None]
        # Shorter, the velocity scales by μ ∈ (0, 1): A + B μ² + E μ, whose
        # extremes are at μ = 0, μ = 1 or its vertex; longer, the
        # acceleration scales by ν ∈ (0, 1): A ν + B + E, at ν = 0 or 1.
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = -E_t / (2 * B_t)
            at_vertex = np.where((vertex > 0) & (vertex < 1),
                                 np.abs(A_t - E_t**2 / (4 * B_t)), 0.0)
        candidates = np.maximum.reduce([
            np.abs(A_t), np.abs(A_t + B_t + E_t), np.abs(B_t + E_t),
            at_vertex])
        worst = np.maximum(worst, candidates.max(axis=(0, 1)))
    return worst


@functools.lru_cache(maxsize=64)
def _check(mass_kg: float, com: tuple, inertia: tuple) -> PayloadCheck:
    payload = MassProperties(mass_kg, np.array(com),
                             np.array(inertia).reshape(3, 3))
    arm = ArmWithPayload(payload)
    swing = swing_torques(arm)
    planner = planner_torques(arm)
    needed = np.maximum(swing, planner)
    motion = tuple("the swing" if s >= p else "a transit at the planner's "
                   "limits" for s, p in zip(swing, planner))
    return PayloadCheck(needed, arm.effort_limits, motion)


def payload_check(properties: MassProperties) -> PayloadCheck:
    """The torques the arm needs with a payload of these true mass
    properties (cached: a pure function of them)."""
    return _check(float(properties.mass_kg),
                  tuple(float(x) for x in properties.com_G),
                  tuple(float(x) for x in
                        np.asarray(properties.inertia_about_com_G).ravel()))


def check_payload(tool: ToolSpec) -> PayloadCheck:
    """The tool's PayloadCheck; raise ToolFileError, one line naming the
    limit, if the arm cannot carry it."""
    properties = tool.mass_properties()
    check = payload_check(properties)
    if not check.carried:
        j = check.joint
        reach = float(np.hypot(*properties.com_G[:2]))
        raise ToolFileError(
            f"{tool.source}: the arm cannot carry this tool "
            f"({properties.mass_kg:.3g} kg, centre of mass {reach:.2f} m "
            f"from the grip): {check.motion[j]} needs "
            f"{check.needed_Nm[j]:.3g} N m at joint {j + 1}, "
            f"{check.overload:.1f}x its effort limit of "
            f"{check.effort_limit_Nm[j]:.3g} N m (at most {MAX_OVERLOAD:g}x: "
            "the arm would follow its motions at under half their speed)")
    return check


def load_carryable_tool(name_or_file: str) -> ToolSpec:
    """world.tools.load_tool, then refuse a tool the arm cannot carry within
    its joint effort limits (check_payload); raise ToolFileError."""
    tool = load_tool(name_or_file)
    check_payload(tool)
    return tool
