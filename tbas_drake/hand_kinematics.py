"""HandKinematics: the pose, velocity and acceleration of the grip frame G in
W, from the joint encoders and the bare-arm model only."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from tbas_drake.arm_model import NUM_JOINTS, ArmModel
from tbas_drake.messages import HAND_STATE_SIZE


class HandKinematics(LeafSystem):
    """Computes hand_state = [X_WG (x, y, φ), V_WG (3), A_WG (3)].

    The encoders give q and v but no acceleration: A_WG is the backward
    difference of V_WG over one encoder period, (V(t) − V(t − h)) / h, with
    V(t − h) stored by this system's own update. It is meaningful when read
    from another system's periodic *discrete* update at the encoder rate
    (there the plant has already stepped); an unrestricted update or a
    publish event at the same instant sees the stored sample equal to the
    current one and reads zero. The ContactLineSolver and InertiaEstimator
    therefore difference the velocity (or the encoders) themselves, in step
    with the wrench.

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

    def _hand_velocity(self, context) -> tuple[np.ndarray, np.ndarray]:
        x = self._arm_state.Eval(context)
        q, v = x[:NUM_JOINTS], x[NUM_JOINTS:]
        return q, self._arm.hand_velocity(q, v)

    def _store_velocity(self, context, discrete_state):
        _, V_WG = self._hand_velocity(context)
        discrete_state.set_value(self._previous_velocity, V_WG)

    def _calc_hand_state(self, context, output: BasicVector):
        q, V_WG = self._hand_velocity(context)
        previous = context.get_discrete_state(
            self._previous_velocity).get_value()
        A_WG = (V_WG - previous) / self._period_s
        output.SetFromVector(
            np.concatenate([self._arm.hand_pose(q), V_WG, A_WG]))


def AddHandKinematics(builder, arm_state_port, *, period_s: float = 1e-3,
                      arm_model: ArmModel | None = None) -> HandKinematics:
    system = builder.AddSystem(HandKinematics(arm_model, period_s=period_s))
    system.set_name("hand_kinematics")
    builder.Connect(arm_state_port, system.GetInputPort("arm_state"))
    return system
