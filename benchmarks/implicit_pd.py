"""Whether a 2 ms plant step can keep the bare hand's swing stable: the
ArmController's joint PD in Python (explicit, as the episodes run it)
against the same gains as SAP's implicit PD on the arm's joint actuators.

    .venv/bin/python benchmarks/implicit_pd.py [--steps 1 2 2.5 5]

The bare arm of models/arm.sdf (empty hand, no contact) swings the
scenario's scripted swing at each step size. "explicit": the ArmController
as the episodes use it (computed torque + joint PD). "implicit" (the
episodes' loop past a 1 ms step, `joint_loop: auto`): the controller's
computed torque only, as feed-forward, and its joint gains set as each
JointActuator's PdControllerGains, which SAP integrates implicitly. SAP's
PD pulls the state at the end of the step towards the desired state it is
given, so the controller gives it the swing one step ahead (`--no-lead`
gives it the present one: the arm then lags by a step).

Printed per case: the rms tracking error per joint, the largest error and
speed, and the CPU time. The last line is one JSON object with the rms
errors (mrad) per case.
"""

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.action.arm_controller import (  # noqa: E402
    AddArmController,
    ArmControllerConfig,
)
from tbas_drake.action.swing import Swing  # noqa: E402
from tbas_drake.core.arm_model import NUM_JOINTS  # noqa: E402
from tbas_drake.core.arm_plant import AddArm  # noqa: E402

STEPS_S = (0.001, 0.002, 0.005)  # the default of --steps


def _set_implicit_gains(plant, config: ArmControllerConfig):
    for i in range(plant.num_actuators()):
        plant.get_joint_actuator(JointActuatorIndex(i)).set_controller_gains(
            PdControllerGains(p=config.kp_joint[i], d=config.kd_joint[i]))


def track_swing(time_step_s: float, implicit: bool, lead: bool) -> dict:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=time_step_s, discrete_contact_approximation="lagged"),
        builder)
    arm = AddArm(plant)
    config = ArmControllerConfig(
        joint_loop="implicit" if implicit else "explicit")
    if implicit:
        _set_implicit_gains(plant, config)
    plant.Finalize()
    swing = Swing()
    source = builder.AddSystem(TrajectorySource(swing.trajectory(), 2))
    # The controller gives the drives the swing one step ahead (lead) or
    # at the present step (no lead: a lead of 0 s).
    AddArmController(builder, desired_state_port=source.get_output_port(),
                     arm_state_port=plant.get_state_output_port(arm),
                     actuation_port=plant.get_actuation_input_port(arm),
                     drive_setpoint_port=plant.get_desired_state_input_port(
                         arm),
                     time_step_s=time_step_s if lead else 0.0,
                     config=config)
    state_log = builder.AddSystem(VectorLogSink(2 * NUM_JOINTS, time_step_s))
    builder.Connect(plant.get_state_output_port(arm),
                    state_log.get_input_port())
    desired_log = builder.AddSystem(
        VectorLogSink(3 * NUM_JOINTS, time_step_s))
    builder.Connect(source.get_output_port(), desired_log.get_input_port())
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm,
                       swing.home_q)
    simulator.Initialize()
    cpu0 = time.process_time()
    simulator.AdvanceTo(swing.end_s)
    cpu = time.process_time() - cpu0
    x = state_log.FindLog(context).data()
    desired = desired_log.FindLog(context).data()
    n = min(x.shape[1], desired.shape[1])
    error = x[:NUM_JOINTS, :n] - desired[:NUM_JOINTS, :n]
    return {
        "rms_mrad": [round(float(e), 3)
                     for e in np.sqrt(np.mean(error**2, axis=1)) * 1e3],
        "max_mrad": round(float(np.max(np.abs(error))) * 1e3, 2),
        "max_speed_rad_s": round(float(np.max(np.abs(x[NUM_JOINTS:, :n]))),
                                 2),
        "cpu_s": round(cpu, 2),
        "sim_s": swing.end_s,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-lead", action="store_true",
                        help="give SAP's PD the present desired state")
    parser.add_argument("--steps", type=float, nargs="+",
                        default=[1e3 * step for step in STEPS_S],
                        help="plant steps in ms")
    args = parser.parse_args()
    figures = {}
    for step in (ms / 1e3 for ms in args.steps):
        for implicit in (False, True):
            name = f"{'implicit' if implicit else 'explicit'}_{step * 1e3:g}ms"
            result = track_swing(step, implicit, lead=not args.no_lead)
            figures[name] = result["rms_mrad"]
            print(f"{name}: rms {result['rms_mrad']} mrad, max "
                  f"{result['max_mrad']} mrad, max speed "
                  f"{result['max_speed_rad_s']} rad/s, {result['cpu_s']} s "
                  f"CPU for {result['sim_s']} s", flush=True)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
