"""HandKinematics against the plant's own frame kinematics."""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
import pytest

from tbas_drake.core.arm_plant import AddArm
from tbas_drake.perception.hand_kinematics import HandKinematics


@pytest.fixture(scope="module")
def arm_plant():
    plant = MultibodyPlant(0.0)
    arm = AddArm(plant)
    plant.Finalize()
    return plant, plant.GetFrameByName("grip", arm)


def _plant_hand(plant, grip, q, v):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    X_WG = plant.CalcRelativeTransform(context, plant.world_frame(), grip)
    V_WG = grip.CalcSpatialVelocityInWorld(context)
    angle = np.arctan2(X_WG.rotation().matrix()[1, 0],
                       X_WG.rotation().matrix()[0, 0])
    return (np.array([*X_WG.translation()[:2], angle]),
            np.array([*V_WG.translational()[:2], V_WG.rotational()[2]]))


def test_pose_velocity_and_acceleration_match_the_plant(arm_plant):
    plant, grip = arm_plant
    h = 1e-3
    dut = HandKinematics(period_s=h)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q1 = rng.uniform(-1.5, 1.5, 3)
        v1 = rng.uniform(-2, 2, 3)
        vdot = rng.uniform(-20, 20, 3)
        v2 = v1 + h * vdot
        q2 = q1 + h * v2
        simulator = Simulator(dut)
        context = simulator.get_mutable_context()
        dut.get_input_port().FixValue(context, np.concatenate([q1, v1]))
        # The encoder sample at t = 0 stores this hand velocity.
        simulator.Initialize()
        dut.get_input_port().FixValue(context, np.concatenate([q2, v2]))
        hand = dut.get_output_port().Eval(context)
        pose, V2 = _plant_hand(plant, grip, q2, v2)
        _, V1 = _plant_hand(plant, grip, q1, v1)
        np.testing.assert_allclose(hand[:2], pose[:2], atol=1e-12)
        assert np.angle(np.exp(1j * (hand[2] - pose[2]))) == pytest.approx(
            0.0, abs=1e-12)
        np.testing.assert_allclose(hand[3:6], V2, atol=1e-12)
        np.testing.assert_allclose(hand[6:9], (V2 - V1) / h, atol=1e-9)
