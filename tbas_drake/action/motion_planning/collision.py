"""The robot's own collision model for planning: the bare arm
(models/arm.sdf and ArmParameters) plus the tool polygon it learned, never
the plant of the world, and obstacles (vertical cylinders, flat outlines),
checked by Drake's SceneGraphCollisionChecker. The learned polygon is cut
into convex pieces first (convex_decomposition).
"""

from dataclasses import dataclass
import functools
import logging
import time

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.tree import SpatialInertia
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
import shapely
from shapely.geometry import Polygon

from tbas_drake.core.arm_model import WORKING_PLANE_Z, ArmParameters
from tbas_drake.core.arm_plant import AddArm

ARM_LINK_NAMES = ("link1", "link2", "link3")
DEFAULT_EDGE_STEP_RAD = 0.02
DEFAULT_PADDING_M = 0.01
OBSTACLE_HEIGHT_M = 2 * WORKING_PLANE_Z  # table top to twice the plane
TOOL_THICKNESS_M = 0.02
# Planning needs no inertia for the tool; any valid one will do.
_TOOL_MASS_KG = 0.1
_TOOL_RADIUS_M = 0.05
# A joint value this far outside its limit still counts as within it.
_LIMIT_TOLERANCE_RAD = 1e-9
# The outline's simplification is doubled until the triangles are few
# enough, up to this tolerance.
_MAX_SIMPLIFY_TOLERANCE_M = 0.05
# Slivers of less area than this are no pieces.
_MIN_PIECE_AREA_M2 = 1e-12
# Pieces that share less boundary than this (and overlap by less area
# than _NO_AREA_M2) are no neighbours; a union within a relative
# _HULL_RTOL of its hull's area (or _NO_AREA_M2) is convex already.
_NO_LENGTH_M = 1e-9
_NO_AREA_M2 = 1e-14
_HULL_RTOL = 1e-9


@dataclass(frozen=True)
class CylinderObstacle:
    """A vertical cylinder standing on the table: centre (x, y) in W and
    radius, e.g. a fixed post or the region where the target likely is."""

    center_W: tuple[float, float]
    radius_m: float

    @staticmethod
    def of(value) -> "CylinderObstacle":
        if isinstance(value, CylinderObstacle):
            return value
        x, y, r = (float(v) for v in value)
        return CylinderObstacle((x, y), r)


@dataclass(frozen=True)
class PolygonObstacle:
    """A flat object lying on the table in the working plane, e.g. a tool
    the camera sees there: its outline (n, 2) in W, extruded over the
    obstacle height."""

    outline_W: tuple

    @staticmethod
    def of(outline_W) -> "PolygonObstacle":
        return PolygonObstacle(tuple(map(tuple, np.asarray(outline_W,
                                                           float))))


def _obstacle_of(value):
    if isinstance(value, (CylinderObstacle, PolygonObstacle)):
        return value
    return CylinderObstacle.of(value)


def convex_decomposition(
    polygon,
    *,
    simplify_tolerance_m: float = 0.002,
    concavity_tolerance_m: float = 0.003,
    max_pieces: int = 32,
) -> list[np.ndarray]:
    """Convex pieces (each (n, 2), counter-clockwise) covering the
    (possibly non-convex) simple polygon `polygon` (n, 2): the outline is
    simplified (topology preserved) by `simplify_tolerance_m`,
    triangulated (constrained Delaunay) and neighbouring pieces greedily
    merged into their convex hull while the hull departs from their union
    by at most `concavity_tolerance_m` (Hausdorff; Hertel–Mehlhorn style,
    so a noisy contour's small dents do not split the shape). The union of
    the pieces covers the polygon, within the simplification."""
    points = np.ascontiguousarray(polygon, dtype=float)
    pieces = _convex_decomposition(
        points.tobytes(), points.shape, simplify_tolerance_m,
        concavity_tolerance_m, max_pieces)
    return [piece.copy() for piece in pieces]


# A planner builds several collision models of one learned polygon in an
# action (its transits, strikes and pulls); the pieces are a pure function
# of the outline's bytes.
@functools.lru_cache(maxsize=32)
def _convex_decomposition(points_bytes, points_shape, simplify_tolerance_m,
                          concavity_tolerance_m, max_pieces):
    polygon = np.frombuffer(points_bytes).reshape(points_shape)
    shape = Polygon(polygon)
    if not shape.is_valid:
        shape = shapely.make_valid(shape)
    if shape.geom_type != "Polygon":
        parts = [
            g for g in getattr(shape, "geoms", []) if g.geom_type == "Polygon"
        ]
        if not parts:
            raise ValueError("tool polygon has no area")
        shape = max(parts, key=lambda g: g.area)
    if shape.area <= 0:
        raise ValueError("tool polygon has no area")
    tolerance = simplify_tolerance_m
    while True:
        simple = shape.simplify(tolerance, preserve_topology=True)
        pieces = list(shapely.constrained_delaunay_triangles(simple).geoms)
        if len(pieces) <= 2 * max_pieces or tolerance > (
                _MAX_SIMPLIFY_TOLERANCE_M):
            break
        tolerance *= 2
    pieces = [p for p in pieces if p.area > _MIN_PIECE_AREA_M2]

    def merge_cost(a: Polygon, b: Polygon) -> float:
        """How far the hull of a ∪ b departs from a ∪ b; inf if a and b
        are not neighbours (no common edge, no overlap)."""
        shared = a.boundary.intersection(b.boundary)
        if shared.length < _NO_LENGTH_M and a.intersection(b).area < (
                _NO_AREA_M2):
            return np.inf
        union = shapely.union(a, b)
        hull = union.convex_hull
        if union.area >= hull.area * (1 - _HULL_RTOL) - _NO_AREA_M2:
            return 0.0
        return float(hull.hausdorff_distance(union))

    # Best-first merging; costs are cached and only the merged piece's
    # pairs are recomputed.
    alive = dict(enumerate(pieces))
    costs = {
        (i, j): merge_cost(alive[i], alive[j])
        for i in alive
        for j in alive
        if i < j
    }
    next_id = len(pieces)
    while costs:
        (i, j), cost = min(costs.items(), key=lambda item: item[1])
        if cost > concavity_tolerance_m:
            break
        merged = shapely.union(alive.pop(i), alive.pop(j)).convex_hull
        costs = {k: c for k, c in costs.items() if i not in k and j not in k}
        for k, other in alive.items():
            costs[(k, next_id)] = merge_cost(other, merged)
        alive[next_id] = merged
        next_id += 1
    pieces = list(alive.values())
    result = []
    for p in pieces:
        ring = shapely.orient_polygons(p.convex_hull).exterior
        result.append(np.asarray(ring.coords)[:-1])
    return tuple(result)


def _add_tool(plant, arm, pieces_G, thickness_m: float):
    """The learned tool as one body welded at G: each convex piece (in G)
    extruded ±thickness/2. Returns the tool's body and model instance."""
    tool = plant.AddModelInstance("tool")
    body = plant.AddRigidBody(
        "tool", tool,
        SpatialInertia.SolidSphereWithMass(_TOOL_MASS_KG, _TOOL_RADIUS_M)
    )
    half = thickness_m / 2
    for i, piece in enumerate(pieces_G):
        n = len(piece)
        points = np.vstack(
            [
                np.hstack([piece, np.full((n, 1), -half)]),
                np.hstack([piece, np.full((n, 1), half)]),
            ]
        ).T
        plant.RegisterCollisionGeometry(
            body,
            RigidTransform(),
            Convex(points, f"tool{i}"),
            f"tool_piece{i}",
            ProximityProperties(),
        )
    plant.WeldFrames(
        plant.GetFrameByName("grip", arm),
        body.body_frame(),
        RigidTransform(),
    )
    return body, tool


def _add_polygon_obstacle(plant, index: int, obstacle: PolygonObstacle):
    """The outline's convex pieces, each extruded from the table top to the
    obstacle height and fixed to the world."""
    for k, piece in enumerate(convex_decomposition(
            np.asarray(obstacle.outline_W))):
        n = len(piece)
        points = np.vstack([
            np.hstack([piece, np.zeros((n, 1))]),
            np.hstack([piece, np.full((n, 1), OBSTACLE_HEIGHT_M)]),
        ]).T
        plant.RegisterCollisionGeometry(
            plant.world_body(), RigidTransform(),
            Convex(points, f"obstacle{index}_{k}"),
            f"obstacle{index}_piece{k}", ProximityProperties())


def _add_obstacles(plant, obstacles):
    """Each CylinderObstacle as a cylinder fixed to the world, standing on
    the table; each PolygonObstacle as its extruded outline."""
    for i, obstacle in enumerate(obstacles):
        if isinstance(obstacle, PolygonObstacle):
            _add_polygon_obstacle(plant, i, obstacle)
            continue
        x, y = obstacle.center_W
        plant.RegisterCollisionGeometry(
            plant.world_body(),
            RigidTransform([x, y, OBSTACLE_HEIGHT_M / 2]),
            Cylinder(obstacle.radius_m, OBSTACLE_HEIGHT_M),
            f"obstacle{i}",
            ProximityProperties(),
        )


def _build_diagram(pieces_G, obstacles, thickness_m: float):
    """The planning RobotDiagram (arm, tool pieces, obstacles; the robot
    never collides with itself) and the robot's model instances."""
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    arm = AddArm(plant, builder.parser())
    robot_bodies = [plant.GetBodyByName(n, arm) for n in ARM_LINK_NAMES]
    robot_instances = [arm]
    if pieces_G:
        body, tool = _add_tool(plant, arm, pieces_G, thickness_m)
        robot_bodies.append(body)
        robot_instances.append(tool)
    _add_obstacles(plant, obstacles)
    plant.Finalize()
    builder.scene_graph().collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(
            plant.CollectRegisteredGeometries(robot_bodies)
        )
    )
    return builder.Build(), robot_instances


def _collision_checker(diagram, robot_instances, *, edge_step_rad: float,
                       padding_m: float) -> SceneGraphCollisionChecker:
    drake_logger = logging.getLogger("drake")
    level = drake_logger.level
    drake_logger.setLevel(logging.WARNING)  # no context-allocation INFO
    try:
        return SceneGraphCollisionChecker(
            model=diagram,
            robot_model_instances=robot_instances,
            edge_step_size=edge_step_rad,
            env_collision_padding=padding_m,
            self_collision_padding=0.0,
            implicit_context_parallelism=Parallelism(1),
        )
    finally:
        drake_logger.setLevel(level)


class CollisionModel:
    """The robot's own collision model for planning: the arm from
    models/arm.sdf (base welded at z = WORKING_PLANE_Z), the learned tool as
    one body welded at G (convex pieces of `tool_polygon_G`, extruded
    ±thickness/2), and obstacles (vertical cylinders, extruded outlines),
    checked by Drake's SceneGraphCollisionChecker. The arm and its tool
    never collide with themselves (as in the world). `padding_m` inflates
    every robot-obstacle distance; it also covers the distance a robot
    point moves between two edge samples `edge_step_rad` apart."""

    def __init__(
        self,
        tool_polygon_G=None,
        obstacles=(),
        *,
        padding_m: float = DEFAULT_PADDING_M,
        edge_step_rad: float = DEFAULT_EDGE_STEP_RAD,
        tool_thickness_m: float = TOOL_THICKNESS_M,
        parameters: ArmParameters | None = None,
    ):
        start = time.perf_counter()
        self.parameters = parameters or ArmParameters()
        self.obstacles = tuple(_obstacle_of(o) for o in obstacles)
        self.edge_step_rad = float(edge_step_rad)
        self.padding_m = float(padding_m)
        self.lower = np.asarray(self.parameters.position_lower_rad, float)
        self.upper = np.asarray(self.parameters.position_upper_rad, float)
        self.tool_pieces_G = (
            []
            if tool_polygon_G is None
            else convex_decomposition(tool_polygon_G)
        )
        self.diagram, robot_instances = _build_diagram(
            self.tool_pieces_G, self.obstacles, tool_thickness_m)
        self.checker = _collision_checker(
            self.diagram, robot_instances, edge_step_rad=self.edge_step_rad,
            padding_m=self.padding_m)
        self.build_time_s = time.perf_counter() - start

    def within_limits(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(
            np.all(q >= self.lower - _LIMIT_TOLERANCE_RAD)
            and np.all(q <= self.upper + _LIMIT_TOLERANCE_RAD)
        )

    def is_free(self, q) -> bool:
        """q within the joint limits and collision free."""
        q = np.asarray(q, dtype=float)
        return self.within_limits(q) and bool(
            self.checker.CheckConfigCollisionFree(q)
        )

    def is_edge_free(self, q1, q2) -> bool:
        """The straight joint-space segment q1 → q2 is free at every
        sample `edge_step_rad` apart."""
        return (
            self.within_limits(q1)
            and self.within_limits(q2)
            and bool(
                self.checker.CheckEdgeCollisionFree(
                    np.asarray(q1, float), np.asarray(q2, float)
                )
            )
        )

    def is_path_free(self, path) -> bool:
        path = [np.asarray(q, float) for q in path]
        if len(path) == 1:
            return self.is_free(path[0])
        return all(self.is_edge_free(a, b) for a, b in zip(path, path[1:]))
