"""The gripper's physics: grasping a rack object at whatever relative pose
the hand meets it, and letting it go.

A weld constraint's frames cannot change after Finalize (drake 1.51), so a
grasp is six distance constraints per rack object, registered at build time
and set in the Context when the fingers close: three points on the hand
5 cm above G in a triangle, three in G's plane (the triangle turned 60°),
these fixed in the object at the moment of closing, joined as a Stewart
platform (hand point i to object points i and i + 1) with the lengths they
have then. Six legs fix all six relative degrees of freedom: the object
stays exactly where it was relative to the hand, with no snap.

A new Context has every constraint active with its build-time parameters;
those are idle (negligible stiffness, so such a constraint pulls with less
than a nanonewton), and held() counts only a grasp's constraints. open()
deactivates them all.

While an object is held its collisions with the arm's links are filtered
(as the welded tool's are), and so are its feet's with the table: the
grip carries it, and feet dragged over the table would brake the arm.
Each is a transient collision filter declaration in the SceneGraph's
Context, undone by an allowing one when the object is released: let go
anywhere, it stands on its feet where it was let go.

This is ground-truth physics (the fingers feel the object): the world's
side only. TBAS modules command a grasp; they never call this.
"""

import math

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.multibody.plant import DistanceConstraintParams, MultibodyPlant
from pydrake.multibody.tree import RigidBody
from shapely.geometry import Point

from tbas_drake.world.rack import RackObject, outline_W

# The Stewart platform: hand points this far above G, both triangles of
# this circumradius; the object's triangle turned by 60° from the hand's.
_HAND_POINTS_HEIGHT_M = 0.05
_TRIANGLE_RADIUS_M = 0.03
_HAND_ANGLES_RAD = np.deg2rad([90.0, 210.0, 330.0])
_OBJECT_ANGLES_RAD = _HAND_ANGLES_RAD - np.deg2rad(60.0)
# Hand point i to object points i and i + 1.
_LEGS = tuple((i, j % 3) for i in range(3) for j in (i, i + 1))
# A grasp's legs are rigid (SAP's near-rigid constraint); idle ones are
# springs too weak to matter, with no damping.
GRIP_STIFFNESS_N_M = math.inf
_IDLE_STIFFNESS_N_M = 1e-9
_IDLE_LENGTH_M = 1.0
# The fingers close on an object whose outline contains G or passes within
# this distance of it, in the plane, and whose thickness band (± this
# tolerance) contains G's height.
GRASP_DISTANCE_M = 0.01


def _hand_points_H() -> list[np.ndarray]:
    return [np.array([_TRIANGLE_RADIUS_M * math.cos(a),
                      _TRIANGLE_RADIUS_M * math.sin(a),
                      _HAND_POINTS_HEIGHT_M]) for a in _HAND_ANGLES_RAD]


def _object_points_H() -> list[np.ndarray]:
    """The object's three points at closing, in the hand's frame (G)."""
    return [np.array([_TRIANGLE_RADIUS_M * math.cos(a),
                      _TRIANGLE_RADIUS_M * math.sin(a), 0.0])
            for a in _OBJECT_ANGLES_RAD]


class Gripper:
    """Grasps and releases rack objects (ground-truth physics, see the
    module docstring). Built before Finalize by AddGripper; it keeps only
    build-time handles: which object is held lives in the plant's Context
    (the constraints' status), the collision filters in the SceneGraph's."""

    def __init__(self, plant: MultibodyPlant, scene_graph, hand: RigidBody,
                 rack: list[RackObject], arm_bodies: list[RigidBody],
                 support: list[RigidBody]):
        self._scene_graph = scene_graph
        self._hand = hand
        self._rack = list(rack)
        self._arm_bodies = list(arm_bodies)
        self._support = list(support)
        points = _hand_points_H()
        self._constraints = [
            [plant.AddDistanceConstraint(
                hand, points[i], item.body, np.zeros(3), _IDLE_LENGTH_M,
                _IDLE_STIFFNESS_N_M, 0.0) for i, _ in _LEGS]
            for item in self._rack]

    @property
    def rack(self) -> list[RackObject]:
        return list(self._rack)

    def constraint_ids(self, name: str) -> list:
        """The six distance constraints of rack object `name`."""
        return list(self._constraints[self._index(name)])

    def _index(self, name: str) -> int:
        for k, item in enumerate(self._rack):
            if item.name == name:
                return k
        raise KeyError(f"no rack object named {name!r}")

    def held(self, plant_context) -> str | None:
        """The rack object the hand holds, or None."""
        plant = self._hand.GetParentPlant()
        for item, ids in zip(self._rack, self._constraints):
            first = ids[0]
            if (plant.GetConstraintActiveStatus(plant_context, first)
                    and plant.GetDistanceConstraintParams(
                        plant_context, first).stiffness()
                    == GRIP_STIFFNESS_N_M):
                return item.name
        return None

    def object_at_hand(self, plant: MultibodyPlant,
                       plant_context) -> RackObject | None:
        """The rack object the fingers would close on: its outline (in the
        plane, at its current pose) contains G or passes within
        GRASP_DISTANCE_M of it; the nearest, ties to the lower rack index."""
        X_WH = plant.EvalBodyPoseInWorld(plant_context, self._hand)
        p_WG = X_WH.translation()
        best, best_distance = None, math.inf
        for item in self._rack:
            X_WO = plant.EvalBodyPoseInWorld(plant_context, item.body)
            p = X_WO.translation()
            if abs(p[2] - p_WG[2]) > (item.tool.thickness_m / 2
                                      + GRASP_DISTANCE_M):
                continue
            yaw = math.atan2(X_WO.rotation().matrix()[1, 0],
                             X_WO.rotation().matrix()[0, 0])
            distance = outline_W(item.tool, (p[0], p[1], yaw)).distance(
                Point(p_WG[0], p_WG[1]))
            if distance <= GRASP_DISTANCE_M and distance < best_distance:
                best, best_distance = item, distance
        return best

    def close(self, plant: MultibodyPlant, plant_context,
              scene_graph_context) -> str | None:
        """Closes the fingers: grasps the object at the hand (object_at_hand)
        rigidly at its current pose relative to the hand, and filters its
        collisions with the arm. Returns its name, or None if nothing is
        there; the held object's name if one is held already."""
        already = self.held(plant_context)
        if already is not None:
            return already
        item = self.object_at_hand(plant, plant_context)
        if item is None:
            return None
        X_WH = plant.EvalBodyPoseInWorld(plant_context, self._hand)
        X_OW = plant.EvalBodyPoseInWorld(plant_context, item.body).inverse()
        hand_points = _hand_points_H()
        object_points = _object_points_H()
        for cid, (i, j) in zip(self._constraints[item.index], _LEGS):
            p_HQ = object_points[j]
            length = float(np.linalg.norm(p_HQ - hand_points[i]))
            plant.SetDistanceConstraintParams(
                plant_context, cid, DistanceConstraintParams(
                    self._hand.index(), hand_points[i], item.body.index(),
                    X_OW.multiply(X_WH.multiply(p_HQ)), length,
                    GRIP_STIFFNESS_N_M, 0.0))
            plant.SetConstraintActiveStatus(plant_context, cid, True)
        self._filter(plant, item, scene_graph_context, exclude=True)
        return item.name

    def open(self, plant: MultibodyPlant, plant_context,
             scene_graph_context) -> str | None:
        """Opens the fingers: every grasp constraint inactive, the released
        object's collisions with the arm restored. Returns the name of the
        object let go, or None if the hand held nothing."""
        released = self.held(plant_context)
        for ids in self._constraints:
            for cid in ids:
                plant.SetConstraintActiveStatus(plant_context, cid, False)
        if released is not None:
            self._filter(plant, self._rack[self._index(released)],
                         scene_graph_context, exclude=False)
        return released

    def _filter(self, plant: MultibodyPlant, item: RackObject,
                scene_graph_context, *, exclude: bool):
        """Excludes (or allows again) item's collisions with the arm and
        its feet's with the table."""
        arm = plant.CollectRegisteredGeometries(self._arm_bodies)
        held = plant.CollectRegisteredGeometries([item.body])
        feet = GeometrySet(list(item.foot_ids))
        support = plant.CollectRegisteredGeometries(self._support)
        declaration = CollisionFilterDeclaration()
        if exclude:
            declaration.ExcludeBetween(arm, held)
            declaration.ExcludeBetween(feet, support)
        else:
            declaration.AllowBetween(arm, held)
            declaration.AllowBetween(feet, support)
        self._scene_graph.collision_filter_manager(
            scene_graph_context).ApplyTransient(declaration)


def AddGripper(plant: MultibodyPlant, scene_graph, hand: RigidBody,
               rack: list[RackObject], arm_bodies: list[RigidBody],
               support: list[RigidBody]) -> Gripper:
    """The gripper for `rack`, its constraints registered on `plant`
    (before Finalize); `support` is what the objects' feet stand on."""
    return Gripper(plant, scene_graph, hand, rack, arm_bodies, support)
