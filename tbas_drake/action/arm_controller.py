"""ArmController: computed-torque control of the arm from the robot's own
model, extended with the tool once the body schema holds its inertia, and
the joint drives' PD setpoint."""

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import MatrixGain

from tbas_drake.core.arm_model import NUM_JOINTS, ArmModel, PlanarBody
from tbas_drake.core.messages import DESIRED_STATE_SIZE, BodySchema


def payload_from_schema(schema: BodySchema) -> PlanarBody | None:
    """The tool as a payload at G, if the body schema has assimilated its
    inertia."""
    inertia = schema.inertia
    if not schema.assimilated or inertia is None or not inertia.valid:
        return None
    return PlanarBody(float(inertia.mass_kg),
                      (float(inertia.com_G[0]), float(inertia.com_G[1])),
                      float(inertia.izz_com_kgm2))


# Where the joint-level PD runs: in the joint drives, which the plant
# integrates implicitly (SAP), or in this system's Python, explicitly;
# "auto" chooses by the plant's step (resolve_joint_loop).
JOINT_LOOPS = ("auto", "implicit", "explicit")
# The longest step "auto" runs explicitly: the step the explicit loop was
# tuned and measured at, a digital joint controller at 1 kHz (sampled,
# computed, held, as a real one runs). Past about 1.7 ms it is unstable
# with the bare hand (kd·h/I > 2 on joint 3, I ≈ 1.3e-3 kg·m²).
EXPLICIT_MAX_STEP_S = 1e-3


@dataclass
class ArmControllerConfig:
    """The controller's gains (pydrake.common.yaml.yaml_load_typed loads
    it): Kp, Kd of the acceleration the computed torque asks for (the same
    for every joint) and the joint-level PD's Kp_joint, Kd_joint (one per
    joint); `use_body_schema` False keeps the bare-arm model even once the
    body schema holds the tool's inertia.

    `joint_loop` "explicit" runs the joint PD in this system's Python at
    every plant step, as a digital joint controller samples, computes and
    holds; "implicit" runs it in the arm's joint drives: the gains are the
    plant's actuators' PdControllerGains, which SAP integrates implicitly,
    and the desired state goes to the plant one step ahead (SAP pulls the
    state at the step's end towards it). Explicit, the loop is unstable
    with the bare hand beyond about 1.7 ms (kd·h/I ≈ 2.3 on joint 3 at
    2 ms, I ≈ 1.3e-3 kg·m², past the explicit limit of 2). "auto" (the
    default) is explicit up to EXPLICIT_MAX_STEP_S, implicit beyond."""

    kp: float = 100.0
    kd: float = 20.0
    kp_joint: list[float] = field(default_factory=lambda: [60.0, 40.0, 25.0])
    kd_joint: list[float] = field(default_factory=lambda: [6.0, 4.0, 1.5])
    use_body_schema: bool = True
    joint_loop: str = "auto"

    def problems(self) -> list[str]:
        """One line per invalid field, naming it; empty when valid."""
        found = []
        for name in ("kp", "kd"):
            value = getattr(self, name)
            if not value >= 0:
                found.append(f"{name}: must not be negative, got {value}")
        for name in ("kp_joint", "kd_joint"):
            values = list(getattr(self, name))
            if len(values) != NUM_JOINTS or not all(v >= 0 for v in values):
                found.append(f"{name}: must be {NUM_JOINTS} gains, none "
                             f"negative, got {values}")
        if self.joint_loop not in JOINT_LOOPS:
            found.append(f"joint_loop: must be one of {', '.join(JOINT_LOOPS)}"
                         f", got {self.joint_loop!r}")
        return found


class ArmController(LeafSystem):
    """τ = ID(q, v, v̇_d + Kp e + Kd ė) + Kp_joint e + Kd_joint ė, with
    e = q_d − q: computed torque from the robot's model, which is the bare
    arm until `body_schema` carries the tool's inertia and then the arm with
    the tool at G (the body-schema extension of control), plus a joint-level
    PD that keeps the arm stable while the model misses the tool. Torques are
    clipped to the joint effort limits.

    With `joint_loop` "implicit" this system's output is the computed torque
    alone, the joint drives' feed-forward: the drives add the joint PD and
    clip the sum to the effort limits (AddArmController wires them).

    .. pydrake_system::

        name: ArmController
        input_ports:
        - desired_state
        - arm_state
        - body_schema
        output_ports:
        - joint_torques
    """

    def __init__(self, arm_model: ArmModel | None = None, *,
                 config: ArmControllerConfig | None = None):
        super().__init__()
        config = config or ArmControllerConfig()
        self._config = config
        self._arm = arm_model or ArmModel()
        self._kp, self._kd = config.kp, config.kd
        self._kp_joint = np.asarray(config.kp_joint, dtype=float)
        self._kd_joint = np.asarray(config.kd_joint, dtype=float)
        self._use_body_schema = config.use_body_schema
        # "auto" with no plant step known is explicit (AddArmController
        # resolves it by the step).
        self._explicit = config.joint_loop != "implicit"
        self._limits = np.asarray(self._arm.parameters.effort_limit_Nm)
        # Plain floats for the 1 kHz torque calc (numpy's per-call overhead
        # on 3-vectors is most of its cost).
        self._kp_joint_list = [float(k) for k in self._kp_joint]
        self._kd_joint_list = [float(k) for k in self._kd_joint]
        self._limit_list = [float(x) for x in self._limits]
        self._payload_memo = (None, None)
        self._desired = self.DeclareVectorInputPort(
            "desired_state", DESIRED_STATE_SIZE)
        self._state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS)
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema()))
        self.DeclareVectorOutputPort(
            "joint_torques", NUM_JOINTS, self._calc_torques)

    def payload(self, context) -> PlanarBody | None:
        """The tool model the controller is using in `context`."""
        if not self._use_body_schema or not self._schema.HasValue(context):
            return None
        schema = self._schema.Eval(context)
        memo = self._payload_memo
        if memo[0] is not schema:
            # A memo of the pure function, keyed by the value's identity
            # (not per-simulation state): the schema changes a few times an
            # episode, the torque is needed at every step.
            memo = (schema, payload_from_schema(schema))
            self._payload_memo = memo
        return memo[1]

    def _calc_torques(self, context, output: BasicVector):
        # Scalar math, in the same order as the vector formula in the class
        # docstring: it runs at every plant step.
        desired = self._desired.Eval(context).tolist()
        x = self._state.Eval(context).tolist()
        n = NUM_JOINTS
        q, v = x[:n], x[n:]
        kp, kd = self._kp, self._kd
        e = [desired[i] - q[i] for i in range(n)]
        edot = [desired[n + i] - v[i] for i in range(n)]
        vdot = [desired[2 * n + i] + kp * e[i] + kd * edot[i]
                for i in range(n)]
        tau = self._arm.inverse_dynamics_list(q, v, vdot,
                                              self.payload(context))
        if not self._explicit:
            output.SetFromVector(tau)  # the drives add the PD and clip
            return
        kp_joint, kd_joint = self._kp_joint_list, self._kd_joint_list
        limits = self._limit_list
        output.SetFromVector([
            min(max(tau[i] + (kp_joint[i] * e[i] + kd_joint[i] * edot[i]),
                    -limits[i]), limits[i])
            for i in range(n)])


def resolve_joint_loop(config: ArmControllerConfig,
                       time_step_s: float | None) -> ArmControllerConfig:
    """The config with "auto" made "explicit" or "implicit" for a plant
    stepping at `time_step_s` (None: explicit, no plant step known)."""
    if config.joint_loop != "auto":
        return config
    explicit = (time_step_s is None
                or time_step_s <= EXPLICIT_MAX_STEP_S * (1 + 1e-9))
    return replace(config, joint_loop="explicit" if explicit else "implicit")


def one_step_ahead(time_step_s: float) -> np.ndarray:
    """[q_d, v_d] one step ahead from [q_d, v_d, v̇_d], as one matrix:
    q_d + h v_d + h²/2 v̇_d and v_d + h v̇_d (the planner's polynomials
    but for their jerk's terms, h³/6 and h²/2 times the jerk)."""
    n, h = NUM_JOINTS, time_step_s
    eye = np.eye(n)
    zero = np.zeros((n, n))
    return np.block([[eye, h * eye, h * h / 2 * eye],
                     [zero, eye, h * eye]])


def AddArmController(builder, *, desired_state_port, arm_state_port,
                     actuation_port, drive_setpoint_port=None,
                     time_step_s: float | None = None,
                     body_schema_port=None,
                     arm_model: ArmModel | None = None,
                     config: ArmControllerConfig | None = None
                     ) -> ArmController:
    """The controller, its torque into `actuation_port`. With the implicit
    joint loop (the config's, or "auto"'s at a `time_step_s` above
    EXPLICIT_MAX_STEP_S) the joint drives' setpoint, one plant step ahead
    of the desired state, goes into `drive_setpoint_port` (the plant's
    desired state port for the arm, whose actuators carry the config's
    joint gains)."""
    config = resolve_joint_loop(config or ArmControllerConfig(), time_step_s)
    controller = builder.AddSystem(ArmController(arm_model, config=config))
    controller.set_name("arm_controller")
    builder.Connect(desired_state_port,
                    controller.GetInputPort("desired_state"))
    builder.Connect(arm_state_port, controller.GetInputPort("arm_state"))
    if body_schema_port is not None:
        builder.Connect(body_schema_port,
                        controller.GetInputPort("body_schema"))
    builder.Connect(controller.GetOutputPort("joint_torques"), actuation_port)
    if config.joint_loop == "implicit":
        if drive_setpoint_port is None or time_step_s is None:
            raise ValueError("the implicit joint loop needs the drives' "
                             "setpoint port and the plant's time step")
        setpoint = builder.AddNamedSystem(
            "arm_drive_setpoint", MatrixGain(one_step_ahead(time_step_s)))
        builder.Connect(desired_state_port, setpoint.get_input_port())
        builder.Connect(setpoint.get_output_port(), drive_setpoint_port)
    return controller
