"""The arm's joint loop: explicit at the 1 ms default, in the joint drives
(SAP's implicit PD) at longer steps, where the explicit loop is unstable
with the bare hand; the drives' setpoint one step ahead."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial
import pytest

from tbas_drake.action.arm_controller import (
    ArmControllerConfig,
    one_step_ahead,
    resolve_joint_loop,
)
from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_model import NUM_JOINTS
from tbas_drake.experiments.arm_control import AddArmControl
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.scene import AddTbasWorld

SWING_S = 2.5


def test_auto_is_explicit_at_one_millisecond_and_implicit_beyond():
    auto = ArmControllerConfig()
    assert auto.joint_loop == "auto"
    assert resolve_joint_loop(auto, 0.001).joint_loop == "explicit"
    assert resolve_joint_loop(auto, 0.002).joint_loop == "implicit"
    assert resolve_joint_loop(auto, None).joint_loop == "explicit"
    fixed = ArmControllerConfig(joint_loop="implicit")
    assert resolve_joint_loop(fixed, 0.001).joint_loop == "implicit"
    assert ArmControllerConfig(joint_loop="servo").problems() == [
        "joint_loop: must be one of auto, implicit, explicit, got 'servo'"]


def test_one_step_ahead_is_a_cubic_exactly():
    # A cubic's value and slope one step on, by hand: q(t) = t³, so
    # q(t + h) = t³ + 3t²h + 3th² + h³ and v(t + h) = 3t² + 6th + 3h²;
    # the matrix drops the jerk's terms, h³ and 3h².
    h, t = 0.002, 0.4
    q, v, a = t**3, 3 * t**2, 6 * t
    x = np.array([q, q, q, v, v, v, a, a, a])
    ahead = one_step_ahead(h) @ x
    np.testing.assert_allclose(ahead[:NUM_JOINTS], (t + h) ** 3 - h**3,
                               rtol=1e-14)
    np.testing.assert_allclose(ahead[NUM_JOINTS:],
                               3 * (t + h) ** 2 - 3 * h**2, rtol=1e-14)


def _swing_tracking(time_step_s: float, joint_loop: str):
    """The empty hand's swing on the world's arm: the rms of q − q_d per
    joint, and whether the arm's actuators carry PD gains."""
    scenario = load_scenario()
    scenario.plant.time_step = time_step_s
    scenario.distractor.present = False
    scenario.target.present = False
    swing = Swing(rest_s=0.0, duration_s=SWING_S)
    builder = DiagramBuilder()
    world = AddTbasWorld(builder, scenario, None,
                         initial_arm_q=swing.home_q)
    source = builder.AddSystem(TrajectorySource(swing.trajectory(), 2))
    AddArmControl(builder, world, desired_state_port=source.get_output_port(),
                  config=ArmControllerConfig(joint_loop=joint_loop))
    log = builder.AddSystem(VectorLogSink(2 * NUM_JOINTS, time_step_s))
    builder.Connect(world.arm_state, log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(SWING_S)
    data = log.FindLog(simulator.get_context())
    desired = np.column_stack([
        swing.trajectory().value(t)[:NUM_JOINTS, 0]
        for t in data.sample_times()])
    error = data.data()[:NUM_JOINTS] - desired
    gains = [world.plant.get_joint_actuator(index).has_controller()
             for index in world.plant.GetJointActuatorIndices(world.arm)]
    return np.sqrt(np.mean(error**2, axis=1)), gains


# implicit_pd.py's bare arm: 0.77 and 1.92 mrad rms on joint 3 at 2 and
# 5 ms, the explicit loop's 228 mrad at 2 ms.
@pytest.mark.parametrize("time_step_s, bound_rad", [(0.002, 1.5e-3),
                                                    (0.005, 4e-3)])
def test_the_drives_track_the_empty_hands_swing_at_longer_steps(
        time_step_s, bound_rad):
    rms, gains = _swing_tracking(time_step_s, "auto")
    assert all(gains)
    assert np.all(rms < bound_rad), rms


def test_the_explicit_loop_fails_the_empty_hand_at_two_milliseconds():
    # Why "auto" leaves it at 2 ms: kd·h/I passes 2 on joint 3.
    rms, gains = _swing_tracking(0.002, "explicit")
    assert not any(gains)
    assert rms[2] > 0.05


def test_auto_keeps_the_explicit_loop_at_the_default_step():
    rms, gains = _swing_tracking(0.001, "auto")
    assert not any(gains)
    assert np.all(rms < 1e-3)


def test_actuator_gains_are_the_configs():
    scenario = load_scenario()
    scenario.plant.time_step = 0.002
    builder = DiagramBuilder()
    world = AddTbasWorld(builder, scenario, None)
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial(np.zeros((3 * NUM_JOINTS, 1))), 0))
    config = ArmControllerConfig()
    AddArmControl(builder, world, desired_state_port=source.get_output_port(),
                  config=config)
    for i, index in enumerate(
            world.plant.GetJointActuatorIndices(world.arm)):
        gains = world.plant.get_joint_actuator(index).get_controller_gains()
        assert (gains.p, gains.d) == (config.kp_joint[i], config.kd_joint[i])
