"""HandKinematics: the pose, velocity and acceleration of the grip frame G in
W, from the joint encoders and the bare-arm model only."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from tbas_drake.core.arm_model import NUM_JOINTS, ArmModel
from tbas_drake.core.messages import HAND_STATE_SIZE


class HandKinematics(LeafSystem):
    """Computes hand_state = [X_WG (x, y, φ), V_WG (3), A_WG (3)].

    The encoders give q and v but no acceleration: A_WG is the backward
    difference of V_WG over one encoder period, (V(t) − V(t − h)) / h, with
    V(t − h) stored by this system's own update (h its period). It is
    meaningful when read from another system's periodic *discrete* update
    at this rate (there the plant has already stepped); an unrestricted
    update or a publish event at the same instant sees the velocity before
    the step against a sample stored after one, a difference over one plant
    step less than h (zero when h is one step). The ContactLineSolver and
    InertiaEstimator, unrestricted updates, therefore difference the
    velocity (or the encoders) themselves, in step with the wrench.

    .. pydrake_system::

        name: HandKinematics
        input_ports:
        - arm_state
        output_ports:
        - hand_state
    """

    def __init__(self, arm_model: ArmModel | None = None, *,
                 period_s: float = 1e-3):
        super().__init__()
        self._arm = arm_model or ArmModel()
        self._period_s = period_s
        self._link_lengths = [
            float(x) for x in self._arm.parameters.link_lengths_m
        ]
        self._arm_state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS)
        # The hand velocity at the previous encoder sample.
        self._previous_velocity = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period_s, offset_sec=0.0, update=self._store_velocity)
        self.DeclareInitializationDiscreteUpdateEvent(
            update=self._store_velocity)
        self.DeclareVectorOutputPort(
            "hand_state", HAND_STATE_SIZE, self._calc_hand_state)

    @property
    def period_s(self) -> float:
        return self._period_s

    def _store_velocity(self, context, discrete_state):
        # V_WG alone, in scalar math (the output's cache does not survive
        # the unrestricted updates that precede this discrete update).
        x = self._arm_state.Eval(context).tolist()
        t = w = vx = vy = 0.0
        for i, length in enumerate(self._link_lengths):
            t += x[i]
            w += x[NUM_JOINTS + i]
            vx -= w * length * math.sin(t)
            vy += w * length * math.cos(t)
        discrete_state.set_value(
            self._previous_velocity, np.array([vx, vy, w]))

    def _calc_hand_state(self, context, output: BasicVector):
        # Pose and velocity in one pass of scalar math (this runs at the
        # encoder rate); the same formulas as ArmModel.hand_pose and
        # ArmModel.hand_velocity.
        x = self._arm_state.Eval(context).tolist()
        t = w = px = py = vx = vy = 0.0
        for i, length in enumerate(self._link_lengths):
            t += x[i]
            w += x[NUM_JOINTS + i]
            c, s = math.cos(t), math.sin(t)
            px += length * c
            py += length * s
            vx -= w * length * s
            vy += w * length * c
        previous = context.get_discrete_state(
            self._previous_velocity).get_value().tolist()
        h = self._period_s
        output.SetFromVector(np.array([
            px, py, t, vx, vy, w, (vx - previous[0]) / h,
            (vy - previous[1]) / h, (w - previous[2]) / h]))


def AddHandKinematics(builder, arm_state_port, *, period_s: float = 1e-3,
                      arm_model: ArmModel | None = None) -> HandKinematics:
    system = builder.AddSystem(HandKinematics(arm_model, period_s=period_s))
    system.set_name("hand_kinematics")
    builder.Connect(arm_state_port, system.GetInputPort("arm_state"))
    return system
