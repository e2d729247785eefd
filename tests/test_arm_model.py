"""The robot's bare-arm model (tbas_drake/core/arm_model.py) against Drake's
MultibodyPlant loaded from models/arm.sdf: kinematics of G, inverse
dynamics (plant.CalcInverseDynamics plus the SDF's joint damping) and the
mass matrix, with and without a payload welded at G."""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    JacobianWrtVariable,
    MultibodyForces,
    RotationalInertia,
    SpatialInertia,
)
import pytest

from tbas_drake.core.arm_model import BARE_REACH_M, ArmModel, PlanarBody
from tbas_drake.core.arm_plant import AddArm

PAYLOAD = PlanarBody(0.7, (0.12, -0.03), 0.0045)


def make_plant(payload: PlanarBody | None):
    plant = MultibodyPlant(time_step=0.0)
    arm = AddArm(plant)
    if payload is not None:
        inertia = SpatialInertia.MakeFromCentralInertia(
            payload.mass_kg,
            [*payload.com_L, 0.0],
            RotationalInertia(
                0.6 * payload.izz_com_kgm2,
                0.6 * payload.izz_com_kgm2,
                payload.izz_com_kgm2,
            ),
        )
        body = plant.AddRigidBody("payload", arm, inertia)
        plant.WeldFrames(
            plant.GetFrameByName("grip", arm),
            body.body_frame(),
            RigidTransform(),
        )
    plant.Finalize()
    return plant, arm


def damping(plant, arm):
    return np.array(
        [
            plant.get_joint(j).default_damping()
            for j in plant.GetJointIndices(arm)
            if plant.get_joint(j).num_velocities() == 1
        ]
    )


@pytest.mark.parametrize("payload", [None, PAYLOAD])
def test_inverse_dynamics_and_mass_matrix_match_drake(payload):
    plant, arm = make_plant(payload)
    context = plant.CreateDefaultContext()
    model = ArmModel()
    np.testing.assert_allclose(
        damping(plant, arm), model.parameters.damping_Nms
    )
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, v, vdot = rng.normal(size=(3, 3)) * [[1.5], [2.0], [10.0]]
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        forces = MultibodyForces(plant)
        expected = (
            plant.CalcInverseDynamics(context, vdot, forces)
            + damping(plant, arm) * v
        )
        np.testing.assert_allclose(
            model.inverse_dynamics(q, v, vdot, payload),
            expected,
            rtol=1e-10,
            atol=1e-10,
        )
        np.testing.assert_allclose(
            model.mass_matrix(q, payload),
            plant.CalcMassMatrix(context),
            rtol=1e-10,
            atol=1e-12,
        )


def test_hand_kinematics_match_drake():
    plant, arm = make_plant(None)
    context = plant.CreateDefaultContext()
    model = ArmModel()
    grip = plant.GetFrameByName("grip", arm)
    W = plant.world_frame()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v, vdot = rng.normal(size=(3, 3)) * [[1.5], [2.0], [10.0]]
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        X_WG = plant.CalcRelativeTransform(context, W, grip)
        pose = model.hand_pose(q)
        np.testing.assert_allclose(pose[:2], X_WG.translation()[:2], atol=1e-12)
        np.testing.assert_allclose(
            X_WG.rotation().matrix()[:2, 0],
            [np.cos(pose[2]), np.sin(pose[2])],
            atol=1e-12,
        )
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, grip, [0, 0, 0], W, W
        )
        J_planar = J[[3, 4, 2], :]  # (ẋ, ẏ, φ̇)
        np.testing.assert_allclose(model.hand_jacobian(q), J_planar, atol=1e-12)
        bias = plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, grip, [0, 0, 0], W, W
        )
        A = J @ vdot + bias.get_coeffs()
        np.testing.assert_allclose(
            model.hand_acceleration(q, v, vdot), A[[3, 4, 2]], atol=1e-10
        )


def test_bare_reach_is_the_plants_outstretched_arm():
    # The one bare-reach figure the planner, the memory and the scoring
    # use: G's distance from joint 1 with the arm straight, in the plant.
    plant, arm = make_plant(None)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.zeros(3))
    X_WG = plant.CalcRelativeTransform(
        context, plant.world_frame(), plant.GetFrameByName("grip", arm))
    X_WJ = plant.CalcRelativeTransform(
        context, plant.world_frame(), plant.GetFrameByName("link1", arm))
    reach = np.linalg.norm(X_WG.translation() - X_WJ.translation())
    assert BARE_REACH_M == pytest.approx(reach, abs=1e-12)
    assert BARE_REACH_M == pytest.approx(0.65)


def test_hand_is_welded_at_g_with_the_models_inertia():
    """The plant's `hand` body (models/arm.sdf) is welded to link 3 by the
    `wrist` joint, its frame is G, and its mass, centre of mass and Izz are
    ArmParameters.hand's (the dynamics tests above then cover it through
    CalcInverseDynamics and CalcMassMatrix, the hand included in both)."""
    plant, arm = make_plant(None)
    context = plant.CreateDefaultContext()
    hand = plant.GetBodyByName("hand", arm)
    wrist = plant.GetJointByName("wrist", arm)
    assert wrist.type_name() == "weld"
    assert wrist.parent_body().name() == "link3"
    assert wrist.child_body().index() == hand.index()
    plant.SetPositions(context, [0.3, -0.7, 1.1])
    X_GHand = plant.CalcRelativeTransform(
        context, plant.GetFrameByName("grip", arm), hand.body_frame())
    assert X_GHand.IsNearlyIdentity(1e-15)
    M_HHo_H = hand.CalcSpatialInertiaInBodyFrame(context)
    expected = ArmModel().parameters.hand
    assert M_HHo_H.get_mass() == pytest.approx(expected.mass_kg, rel=1e-12)
    np.testing.assert_allclose(
        M_HHo_H.get_com()[:2], expected.com_L, atol=1e-15)
    assert M_HHo_H.CalcRotationalInertia().get_moments()[2] == pytest.approx(
        expected.izz_com_kgm2, rel=1e-12)
