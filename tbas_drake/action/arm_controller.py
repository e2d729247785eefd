"""ArmController: computed-torque control of the arm from the robot's own
model, extended with the tool once the body schema holds its inertia."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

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


@dataclass
class ArmControllerConfig:
    """The controller's gains (pydrake.common.yaml.yaml_load_typed loads
    it): Kp, Kd of the acceleration the computed torque asks for (the same
    for every joint) and the joint-level PD's Kp_joint, Kd_joint (one per
    joint); `use_body_schema` False keeps the bare-arm model even once the
    body schema holds the tool's inertia."""

    kp: float = 100.0
    kd: float = 20.0
    # kd·h/I < 2 keeps the joint PD stable at the 1 ms step for the bare
    # hand (I ≈ 1e-3 kg·m² about joint 3).
    kp_joint: list[float] = field(default_factory=lambda: [60.0, 40.0, 25.0])
    kd_joint: list[float] = field(default_factory=lambda: [6.0, 4.0, 1.5])
    use_body_schema: bool = True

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
        return found


class ArmController(LeafSystem):
    """τ = ID(q, v, v̇_d + Kp e + Kd ė) + Kp_joint e + Kd_joint ė, with
    e = q_d − q: computed torque from the robot's model, which is the bare
    arm until `body_schema` carries the tool's inertia and then the arm with
    the tool at G (the body-schema extension of control), plus a joint-level
    PD that keeps the arm stable while the model misses the tool. Torques are
    clipped to the joint effort limits.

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
        kp_joint, kd_joint = self._kp_joint_list, self._kd_joint_list
        limits = self._limit_list
        output.SetFromVector([
            min(max(tau[i] + (kp_joint[i] * e[i] + kd_joint[i] * edot[i]),
                    -limits[i]), limits[i])
            for i in range(n)])


def AddArmController(builder, *, desired_state_port, arm_state_port,
                     actuation_port, body_schema_port=None,
                     arm_model: ArmModel | None = None,
                     config: ArmControllerConfig | None = None
                     ) -> ArmController:
    controller = builder.AddSystem(ArmController(arm_model, config=config))
    controller.set_name("arm_controller")
    builder.Connect(desired_state_port,
                    controller.GetInputPort("desired_state"))
    builder.Connect(arm_state_port, controller.GetInputPort("arm_state"))
    if body_schema_port is not None:
        builder.Connect(body_schema_port,
                        controller.GetInputPort("body_schema"))
    builder.Connect(controller.GetOutputPort("joint_torques"), actuation_port)
    return controller
