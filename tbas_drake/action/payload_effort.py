"""Whether the arm can move a learned tool: the joint torques its own model,
extended with the tool's learned inertia, needs for the scripted swing
(the motion it makes with every tool it takes), against the joints'
effort limits. What the tool weighs enters the choice here: a tool the
arm cannot swing within its limits cannot be steered, however far its
outline reaches."""

import numpy as np

from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_model import ArmModel, PlanarBody

# The swing is checked at samples this far apart.
SAMPLE_PERIOD_S = 0.01


def swing_effort_ratio(arm: ArmModel, payload: PlanarBody | None,
                       swing: Swing) -> float:
    """The largest, over the swing's samples and the joints, of the
    inverse dynamics' |τ_j| (with `payload` at G) over joint j's effort
    limit."""
    times = np.arange(swing.rest_s, swing.end_s + 1e-9, SAMPLE_PERIOD_S)
    q, v, a = swing.sample(times)
    limits = np.asarray(arm.parameters.effort_limit_Nm, float)
    peak = 0.0
    for k in range(len(times)):
        tau = arm.inverse_dynamics(q[:, k], v[:, k], a[:, k], payload)
        peak = max(peak, float(np.max(np.abs(tau) / limits)))
    return peak


__all__ = ["SAMPLE_PERIOD_S", "swing_effort_ratio"]
