"""The rack: tools lying on the table for the robot to take, each a free
body standing on three small feet, and the checks a scenario's rack must
pass.

Frames: W is the world; O is a rack object's own frame, the tool file's G
(the outline's frame), at pose_W = (x, y, θ) in the plane: O's origin at
(x, y, WORKING_PLANE_Z) and O's x axis at θ from W's x. Standing on its
feet (spheres under the outline that reach down to the table and touch
nothing else), the object's mid-plane is the working plane, where a held
tool is: the planar arm cannot lift anything, and a tool let go anywhere
stands where it was let go.

Ground truth: only the world and the episode's scoring read these bodies.
"""

from dataclasses import dataclass
import itertools
import math

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    CollisionFilterDeclaration,
    GeometrySet,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, RigidBody
import shapely
from shapely import affinity
from shapely.geometry import Point, Polygon, box

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.world.tools import AddToolBody, ToolSpec

FOOT_RADIUS_M = 0.004
NUM_FEET = 3
# Feet stand this far inside the outline (their radius and a margin):
# under the object, never beside it.
_FOOT_INSET_M = FOOT_RADIUS_M + 0.002
# The feet's triangle is chosen among at most this many outline vertices
# (evenly spaced along the inset outline).
_MAX_FOOT_CANDIDATES = 24
# A rack object within this distance of the base reaches the bare hand:
# some point of it is inside the arm's reach less a margin for the
# fingers' approach (the bare reach is 0.65 m).
MAX_RACK_DISTANCE_M = 0.60
# The arm's base (a 5 cm cylinder at the origin) and the target's radius.
_BASE_RADIUS_M = 0.05
_TARGET_RADIUS_M = 0.03
# The distractor: a 6 × 4 cm box on its circle (models/distractor.sdf);
# its sweep is the annulus of the circle ± the box's half diagonal.
_DISTRACTOR_HALF_DIAGONAL_M = 0.5 * math.hypot(0.06, 0.04)
# Its colour (models/distractor.sdf's diffuse): no rack object may look
# like it to the camera.
DISTRACTOR_RGB = (0.15, 0.45, 0.95)


@dataclass(frozen=True)
class RackObject:
    """A rack object in the plant: its rack index, the tool it is, its free
    body (frame O) and its feet's geometry ids."""

    index: int
    tool: ToolSpec
    body: RigidBody
    foot_ids: tuple

    @property
    def name(self) -> str:
        return self.tool.name


def outline_W(tool: ToolSpec, pose_W) -> Polygon:
    """The tool's outline in W at planar pose (x, y, θ)."""
    x, y, theta = (float(v) for v in pose_W)
    turned = affinity.rotate(tool.shape_G, theta, origin=(0.0, 0.0),
                             use_radians=True)
    return affinity.translate(turned, x, y)


def foot_points_O(tool: ToolSpec) -> np.ndarray:
    """(3, 2): where the feet stand under the outline, in O. Of the inset
    outline's vertices, the triangle whose edges are farthest from the
    centre of mass (which it contains) carries the object most stably;
    ties go to the larger triangle, then to the first in vertex order."""
    com = tool.mass_properties().com_G[:2]
    inset = tool.shape_G.buffer(-_FOOT_INSET_M, join_style="mitre")
    if inset.is_empty:
        inset = tool.shape_G
    points = np.asarray(shapely.get_coordinates(inset.boundary))
    points = np.unique(np.round(points, 12), axis=0)
    if len(points) > _MAX_FOOT_CANDIDATES:
        step = len(points) / _MAX_FOOT_CANDIDATES
        points = points[(np.arange(_MAX_FOOT_CANDIDATES) * step).astype(int)]
    best, best_key = None, None
    for triple in itertools.combinations(range(len(points)), NUM_FEET):
        corners = points[list(triple)]
        triangle = Polygon(corners)
        if triangle.area <= 0 or not triangle.covers(Point(com)):
            continue
        key = (triangle.exterior.distance(Point(com)), triangle.area)
        if best_key is None or key > best_key:
            best, best_key = corners, key
    if best is None:
        raise ValueError(f"{tool.source}: no three points under the "
                         "outline carry its centre of mass")
    return best


def foot_centre_O() -> float:
    """The feet's centre height in O: their bottoms on the table (z = 0)
    when O is in the working plane."""
    return FOOT_RADIUS_M - WORKING_PLANE_Z


def rest_pose(pose_W) -> RigidTransform:
    """X_WO of a rack object standing at planar pose (x, y, θ)."""
    x, y, theta = (float(v) for v in pose_W)
    return RigidTransform(RotationMatrix.MakeZRotation(theta),
                          [x, y, WORKING_PLANE_Z])


def AddRackObject(plant: MultibodyPlant, tool: ToolSpec, index: int,
                  friction: CoulombFriction) -> RackObject:
    """Adds the tool as a free body (its true mass properties) with its
    three feet (collision only). Call before Finalize; set its default pose
    and the feet's filters after (set_rack_default_poses,
    filter_feet_collisions)."""
    body = AddToolBody(plant, tool, instance_name=f"rack{index}",
                       body_name=tool.name, friction=friction)
    proximity = ProximityProperties()
    AddContactMaterial(friction=friction, properties=proximity)
    foot_ids = [plant.RegisterCollisionGeometry(
        body, RigidTransform([px, py, foot_centre_O()]),
        Sphere(FOOT_RADIUS_M), f"rack{index}_foot{k}", proximity)
        for k, (px, py) in enumerate(foot_points_O(tool))]
    return RackObject(index, tool, body, tuple(foot_ids))


def set_rack_default_poses(plant: MultibodyPlant, rack, poses_W):
    """Each rack object stands at its planar pose in the plant's default
    state."""
    for item, pose in zip(rack, poses_W):
        plant.SetDefaultFloatingBaseBodyPose(item.body, rest_pose(pose))


def filter_feet_collisions(plant: MultibodyPlant, scene_graph, rack,
                           support: list[RigidBody]):
    """A rack object's feet touch the `support` bodies (the table) and
    nothing else."""
    manager = scene_graph.collision_filter_manager()
    keep = {body.index() for body in support}
    others = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())
              if BodyIndex(i) not in keep]
    feet = GeometrySet([g for item in rack for g in item.foot_ids])
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(
        feet, plant.CollectRegisteredGeometries(others)))


def _distractor_sweep(s):
    centre = Point(s.distractor.center_W)
    outer = centre.buffer(s.distractor.radius_m + _DISTRACTOR_HALF_DIAGONAL_M)
    inner_radius = s.distractor.radius_m - _DISTRACTOR_HALF_DIAGONAL_M
    if inner_radius > 0:
        return outer.difference(centre.buffer(inner_radius))
    return outer


def fixed_obstacles(s) -> list[tuple[str, object]]:
    """What a rack object must not overlap in scenario `s`: the arm's base,
    the target, the post and the distractor's sweep (when present)."""
    obstacles = [("the arm's base", Point(0.0, 0.0).buffer(_BASE_RADIUS_M))]
    if s.target.present:
        obstacles.append(("the target", Point(s.target.position_W).buffer(
            _TARGET_RADIUS_M)))
    if s.post.present:
        obstacles.append(("the post", Point(s.post.position_W).buffer(
            s.post.radius_m)))
    if s.distractor.present:
        obstacles.append(("the distractor's path", _distractor_sweep(s)))
    return obstacles


def rack_problem(s, tools: list[ToolSpec], held_name: str | None,
                 table_x, table_y, where: str) -> str | None:
    """Why scenario `s`'s rack (its entries' tools already loaded, in
    order; `held_name` the tool held at start, if any) cannot be laid out,
    or None. `where` names the scenario."""
    table = box(table_x[0], table_y[0], table_x[1], table_y[1])
    (x0, x1), (y0, y1) = s.blinder.x_range, s.blinder.y_range
    screen = box(x0, y0, x1, y1) if s.blinder.present else None
    held = [held_name] if held_name is not None else []
    outlines = []
    for i, (entry, tool) in enumerate(zip(s.rack, tools)):
        what = f"{where}: rack[{i}] ({tool.name} at {list(entry.pose_W)})"
        if any(tool.name == other.name for other in tools[:i]):
            return f"{what}: {tool.name} is in the rack twice"
        if tool.name in held:
            return f"{what}: {tool.name} is also the tool held at start"
        if entry.in_hand:
            continue  # not on the table
        shape = outline_W(tool, entry.pose_W)
        if not table.contains(shape):
            return f"{what}: off the table"
        if screen is not None and shape.intersects(screen):
            return f"{what}: under the screen"
        for name, obstacle in fixed_obstacles(s):
            if shape.intersects(obstacle):
                return f"{what}: overlaps {name}"
        for j, other in outlines:
            if shape.intersects(other):
                return f"{what}: overlaps rack[{j}] ({tools[j].name})"
        if shape.distance(Point(0.0, 0.0)) > MAX_RACK_DISTANCE_M:
            return (f"{what}: out of the bare arm's reach (no point of it "
                    f"within {MAX_RACK_DISTANCE_M} m of the base)")
        outlines.append((i, shape))
    return None


def rack_start_poses(plant: MultibodyPlant, arm, scenario,
                     initial_arm_q) -> list:
    """Each rack object's planar pose at start: its scenario pose, or for
    the one in the hand, G's pose with the arm at `initial_arm_q` (the
    object's frame is its file's G)."""
    poses = [list(entry.pose_W) for entry in scenario.rack]
    held = scenario.rack_in_hand()
    if held is not None:
        if initial_arm_q is None:
            raise ValueError("a rack object in the hand needs the arm's "
                             "initial configuration")
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, arm, np.asarray(initial_arm_q, float))
        X_WG = plant.GetFrameByName("grip", arm).CalcPoseInWorld(context)
        R = X_WG.rotation().matrix()
        p = X_WG.translation()
        poses[held] = [float(p[0]), float(p[1]),
                       float(np.arctan2(R[1, 0], R[0, 0]))]
    return poses
