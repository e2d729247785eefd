"""ArmController: computed-torque control of the arm from the robot's own
model, extended with the tool once the body schema holds its inertia."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Adder, Saturation

from tbas_drake.arm_model import NUM_JOINTS, ArmModel, PlanarBody
from tbas_drake.messages import DESIRED_STATE_SIZE, BodySchema


def payload_from_schema(schema: BodySchema) -> PlanarBody | None:
    """The tool as a payload at G, if the body schema has assimilated its
    inertia."""
    inertia = schema.inertia
    if not schema.assimilated or inertia is None or not inertia.valid:
        return None
    return PlanarBody(float(inertia.mass_kg),
                      (float(inertia.com_G[0]), float(inertia.com_G[1])),
                      float(inertia.izz_com_kgm2))


class ArmController(LeafSystem):
    """The model-based part of the arm's control. Every `period_s` it
    samples q_d, v_d, v̇_d and the encoders and holds

        τ_ff = ID(q, v, v̇_d + Kp e + Kd ė),  e = q_d − q,

    the inverse dynamics of the robot's model, which is the bare arm until
    `body_schema` carries the tool's inertia and then the arm with the tool
    at G (the body-schema extension of control); and the joint setpoint
    [q_d, v_d] of the middle of the period. AddArmController adds under it,
    in C++ at every plant step, the joint PD Kp_joint e + Kd_joint ė on
    that setpoint (it keeps the arm stable while the model misses the
    tool) and the clip of the sum to the joint effort limits.

    .. pydrake_system::

        name: ArmController
        input_ports:
        - desired_state
        - arm_state
        - body_schema
        output_ports:
        - joint_torques
        - setpoint
    """

    def __init__(self, arm_model: ArmModel | None = None, *,
                 kp: float = 100.0, kd: float = 20.0,
                 period_s: float = 0.005, use_body_schema: bool = True):
        super().__init__()
        self._arm = arm_model or ArmModel()
        self._kp, self._kd = kp, kd
        self._period_s = period_s
        self._use_body_schema = use_body_schema
        self._desired = self.DeclareVectorInputPort(
            "desired_state", DESIRED_STATE_SIZE)
        self._state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS)
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema()))
        # Held between samples; the outputs are the state itself (C++ calcs:
        # the plant's step reads them every millisecond).
        n = NUM_JOINTS
        self._torques = self.DeclareDiscreteState(n)  # τ_ff
        self._setpoint = self.DeclareDiscreteState(2 * n)  # [q_d, v_d]
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period_s, offset_sec=0.0, update=self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(update=self._sample)
        self.DeclareStateOutputPort("joint_torques", self._torques)
        self.DeclareStateOutputPort("setpoint", self._setpoint)

    def payload(self, context) -> PlanarBody | None:
        """The tool model the controller is using in `context`."""
        if not self._use_body_schema or not self._schema.HasValue(context):
            return None
        return payload_from_schema(self._schema.Eval(context))

    def _sample(self, context, discrete_state):
        # Scalar math, in the same order as the formula in the docstring.
        desired = self._desired.Eval(context).tolist()
        x = self._state.Eval(context).tolist()
        n = NUM_JOINTS
        q, v = x[:n], x[n:]
        kp, kd = self._kp, self._kd
        vdot = [desired[2 * n + i] + kp * (desired[i] - q[i])
                + kd * (desired[n + i] - v[i]) for i in range(n)]
        tau = self._arm.inverse_dynamics(q, v, vdot, self.payload(context))
        discrete_state.set_value(self._torques, [float(x) for x in tau])
        # The setpoint of the middle of the period, so that the joint PD's
        # error is centred on the trajectory, not behind it.
        h = 0.5 * self._period_s
        discrete_state.set_value(self._setpoint, [
            desired[i] + h * desired[n + i] + 0.5 * h * h * desired[2 * n + i]
            for i in range(n)] + [
            desired[n + i] + h * desired[2 * n + i] for i in range(n)])


# Joint PD gains; kd·h/I < 2 keeps the explicit PD stable at the 1 ms step
# for the bare hand (I ≈ 1e-3 kg·m² about joint 3).
JOINT_KP = (60.0, 40.0, 25.0)
JOINT_KD = (6.0, 4.0, 1.5)


def AddArmController(builder, *, desired_state_port, arm_state_port,
                     actuation_port, body_schema_port=None,
                     arm_model: ArmModel | None = None,
                     kp_joint=JOINT_KP, kd_joint=JOINT_KD,
                     **options) -> ArmController:
    """Adds the ArmController and, in C++ at every plant step, the joint PD
    on its setpoint (Drake's PidController) and the clip of τ_ff + PD to
    the effort limits (Saturation), feeding `actuation_port`."""
    arm_model = arm_model or ArmModel()
    controller = builder.AddSystem(ArmController(arm_model, **options))
    controller.set_name("arm_controller")
    builder.Connect(desired_state_port,
                    controller.GetInputPort("desired_state"))
    builder.Connect(arm_state_port, controller.GetInputPort("arm_state"))
    if body_schema_port is not None:
        builder.Connect(body_schema_port,
                        controller.GetInputPort("body_schema"))
    n = NUM_JOINTS
    joint_pd = builder.AddNamedSystem("joint_pd", PidController(
        kp=np.asarray(kp_joint, float), ki=np.zeros(n),
        kd=np.asarray(kd_joint, float)))
    builder.Connect(arm_state_port, joint_pd.get_input_port_estimated_state())
    builder.Connect(controller.GetOutputPort("setpoint"),
                    joint_pd.get_input_port_desired_state())
    total = builder.AddNamedSystem("joint_torque_sum", Adder(2, n))
    builder.Connect(controller.GetOutputPort("joint_torques"),
                    total.get_input_port(0))
    builder.Connect(joint_pd.get_output_port_control(),
                    total.get_input_port(1))
    limits = np.asarray(arm_model.parameters.effort_limit_Nm, float)
    clip = builder.AddNamedSystem("joint_torque_limits",
                                  Saturation(-limits, limits))
    builder.Connect(total.get_output_port(), clip.get_input_port())
    builder.Connect(clip.get_output_port(), actuation_port)
    return controller
