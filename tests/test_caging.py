"""The cage test (experiments/caging.py) against hand-placed geometry:
a target between two faces 0.5 mm and 2 mm away, and beside one."""

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from tbas_drake.experiments.caging import CAGE_PLAY_M, CageTest

RADIUS = 0.03
FRICTION = CoulombFriction(0.3, 0.3)


def _cage(second_wall_p):
    """A target (r 3 cm) at the origin; a tool of two 1 cm walls, one
    touching it on its +y side and one whose near face is at
    `second_wall_p` (x, y; facing the origin along y). (CageTest, query,
    tool body index)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    target = plant.AddRigidBody("target", SpatialInertia.SolidCylinderWithMass(
        0.2, RADIUS, 0.06, [0, 0, 1]))
    wall = plant.RegisterCollisionGeometry(
        target, RigidTransform(), Cylinder(RADIUS, 0.06), "target", FRICTION)
    tool = plant.AddRigidBody("tool", SpatialInertia.SolidBoxWithMass(
        0.2, 0.1, 0.1, 0.02))
    plant.WeldFrames(plant.world_frame(), tool.body_frame())
    near = plant.RegisterCollisionGeometry(
        tool, RigidTransform([0, RADIUS + 0.005, 0]), Box(0.1, 0.01, 0.02),
        "tool_part0", FRICTION)
    x, y = second_wall_p
    side = np.sign(y)
    far = plant.RegisterCollisionGeometry(
        tool, RigidTransform([x, y + side * 0.005, 0]), Box(0.1, 0.01, 0.02),
        "tool_part1", FRICTION)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context))
    cage = CageTest(wall, {int(tool.index()): (near, far)})
    return cage, query, int(tool.index())


def test_a_target_between_two_faces_within_the_play_is_held():
    # The +y wall touches and pushes the target along −y; the −y wall's
    # face is 0.5 mm from the target's.
    cage, query, tool = _cage((0.0, -(RADIUS + 0.0005)))
    assert cage.holds(query, {tool}, [np.array([0.0, -1.0])])


def test_a_face_beyond_the_play_or_on_the_same_side_does_not_hold():
    cage, query, tool = _cage((0.0, -(RADIUS + 2 * CAGE_PLAY_M)))
    assert not cage.holds(query, {tool}, [np.array([0.0, -1.0])])
    # Within the play but on the side the touching face pushes from: no
    # pair more than 90° apart.
    cage, query, tool = _cage((0.0, RADIUS + 0.0005))
    assert not cage.holds(query, {tool}, [np.array([0.0, -1.0])])
    # No contact force at all, no other body: nothing holds it.
    cage, query, tool = _cage((0.0, -(RADIUS + 0.0005)))
    assert not cage.holds(query, {tool + 1}, [])
