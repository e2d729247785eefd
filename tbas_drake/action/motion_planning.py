"""Motion planning for the arm with an assimilated tool, from the robot's
own model only: the bare arm (models/arm.sdf and ArmParameters) plus the
tool polygon it learned, never the plant of the world.

- Planar inverse kinematics of the 3-link arm, closed form, within the
  joint limits, and hand poses that put a point of the tool somewhere.
- A collision model: a small RobotDiagram (arm, learned tool, vertical
  cylinder obstacles) with Drake's SceneGraphCollisionChecker.
- RRT-Connect in joint space (OMPL), seeded, bounded by a number of state
  checks (never by wall-clock time, so a loaded machine plans the same),
  simplified.
- Time parameterisation of joint paths (rest-to-rest quintic segments
  within velocity and acceleration limits) and straight-line Cartesian
  "pulls" of a tool point.

Frames: W is the world (z up, base at the origin, working plane
z = WORKING_PLANE_Z); G is the grip frame at the tip of link 3, x along the
hand. A planar pose is (x, y, φ) with φ = q1 + q2 + q3. `point_G` is a
point of the tool in G; `normal_G` a unit direction in G.
"""

import bisect
from dataclasses import dataclass
import logging
import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou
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
from pydrake.trajectories import PiecewisePolynomial
import shapely
from shapely.geometry import Polygon

from tbas_drake.core.arm_model import (
    NUM_JOINTS,
    WORKING_PLANE_Z,
    ArmModel,
    ArmParameters,
)
from tbas_drake.core.arm_plant import AddArm
from tbas_drake.core.planar import rotation, wrap_angle

ARM_LINK_NAMES = ("link1", "link2", "link3")
DEFAULT_ACCELERATION_LIMITS_RAD_S2 = (6.0, 8.0, 10.0)
DEFAULT_EDGE_STEP_RAD = 0.02
DEFAULT_PADDING_M = 0.01
OBSTACLE_HEIGHT_M = 2 * WORKING_PLANE_Z  # table top to twice the plane
TOOL_THICKNESS_M = 0.02

_TWO_PI = 2.0 * np.pi
# A q2 = acos(c) argument this far beyond ±1 still counts as the boundary.
_IK_TOLERANCE = 1e-9


# --------------------------------------------------------------------------
# Planar kinematics helpers.


def tool_point_W(hand_pose, point_G) -> np.ndarray:
    """p_WP: where the tool point `point_G` is when G is at `hand_pose`."""
    x, y, phi = np.asarray(hand_pose, dtype=float)
    return np.array([x, y]) + rotation(phi) @ np.asarray(point_G, float)


def hand_angle_for_normal(normal_G, direction_W) -> float:
    """φ such that the tool direction `normal_G` points along
    `direction_W` in W."""
    n = np.asarray(normal_G, dtype=float)
    d = np.asarray(direction_W, dtype=float)
    return wrap_angle(np.arctan2(d[1], d[0]) - np.arctan2(n[1], n[0]))


def hand_pose_at_angle(p_W, point_G, hand_angle_rad: float) -> np.ndarray:
    """X_WG (x, y, φ) that puts `point_G` at `p_W` with the hand at φ."""
    phi = float(hand_angle_rad)
    p = np.asarray(p_W, dtype=float) - rotation(phi) @ np.asarray(
        point_G, dtype=float
    )
    return np.array([p[0], p[1], phi])


def hand_pose_for_tool_point(p_W, direction_W, point_G, normal_G) -> np.ndarray:
    """X_WG (x, y, φ) that puts the tool point `point_G` at `p_W` with the
    tool face's outward normal `normal_G` pointing along `direction_W`."""
    phi = hand_angle_for_normal(normal_G, direction_W)
    return hand_pose_at_angle(p_W, point_G, phi)


def _in_range(angle: float, lower: float, upper: float) -> float | None:
    """The representative angle + 2πk inside [lower, upper], or None."""
    k = np.ceil((lower - angle) / _TWO_PI)
    candidate = angle + k * _TWO_PI
    if candidate <= upper + 1e-12:
        return float(min(candidate, upper))
    return None


def solve_ik(
    hand_pose, elbow: int = 1, parameters: ArmParameters | None = None
) -> np.ndarray | None:
    """Closed-form IK of the planar 3-link arm: q with G at `hand_pose`
    (x, y, φ; φ taken modulo 2π), on the elbow branch sign(q2) = `elbow`
    (+1 or -1), within the joint limits; None if out of reach or limits."""
    params = parameters or ArmParameters()
    L1, L2, L3 = params.link_lengths_m
    lower = params.position_lower_rad
    upper = params.position_upper_rad
    x, y, phi = np.asarray(hand_pose, dtype=float)
    wrist = np.array([x, y]) - L3 * np.array([np.cos(phi), np.sin(phi)])
    r2 = float(wrist @ wrist)
    c2 = (r2 - L1**2 - L2**2) / (2 * L1 * L2)
    if abs(c2) > 1 + _IK_TOLERANCE:
        return None
    q2 = (1.0 if elbow >= 0 else -1.0) * float(np.arccos(np.clip(c2, -1, 1)))
    q1 = float(
        np.arctan2(wrist[1], wrist[0])
        - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    )
    if not lower[1] <= q2 <= upper[1]:
        return None
    q1 = _in_range(q1, lower[0], upper[0])
    if q1 is None:
        return None
    q3 = _in_range(phi - q1 - q2, lower[2], upper[2])
    if q3 is None:
        return None
    return np.array([q1, q2, q3])


def ik_solutions(
    hand_pose, parameters: ArmParameters | None = None
) -> list[np.ndarray]:
    """Every IK solution within the joint limits (at most one per elbow
    branch; one when the arm is stretched or folded flat)."""
    solutions = []
    for elbow in (1, -1):
        q = solve_ik(hand_pose, elbow, parameters)
        if q is not None and not any(
            np.allclose(q, other, atol=1e-9) for other in solutions
        ):
            solutions.append(q)
    return solutions


def solve_ik_nearest(
    hand_pose, q_reference, parameters: ArmParameters | None = None
) -> np.ndarray | None:
    """The IK solution closest (joint-space norm) to `q_reference`."""
    solutions = ik_solutions(hand_pose, parameters)
    if not solutions:
        return None
    q_ref = np.asarray(q_reference, dtype=float)
    return min(solutions, key=lambda q: float(np.linalg.norm(q - q_ref)))


def reachable(hand_pose, parameters: ArmParameters | None = None) -> bool:
    """Whether some joint configuration within the limits puts G at
    `hand_pose` (collisions not considered)."""
    return bool(ik_solutions(hand_pose, parameters))


# --------------------------------------------------------------------------
# Collision model.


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
    shape = Polygon(np.asarray(polygon, dtype=float))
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
        if len(pieces) <= 2 * max_pieces or tolerance > 0.05:
            break
        tolerance *= 2
    pieces = [p for p in pieces if p.area > 1e-12]

    def merge_cost(a: Polygon, b: Polygon) -> float:
        """How far the hull of a ∪ b departs from a ∪ b; inf if a and b
        are not neighbours (no common edge, no overlap)."""
        shared = a.boundary.intersection(b.boundary)
        if shared.length < 1e-9 and a.intersection(b).area < 1e-14:
            return np.inf
        union = shapely.union(a, b)
        hull = union.convex_hull
        if union.area >= hull.area * (1 - 1e-9) - 1e-14:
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
    return result


class CollisionModel:
    """The robot's own collision model for planning: the arm from
    models/arm.sdf (base welded at z = WORKING_PLANE_Z), the learned tool as
    one body welded at G (convex pieces of `tool_polygon_G`, extruded
    ±thickness/2), and vertical cylinders as obstacles, checked by Drake's
    SceneGraphCollisionChecker. The arm and its tool never collide with
    themselves (as in the world). `padding_m` inflates every robot-obstacle
    distance; it also covers the distance a robot point moves between two
    edge samples `edge_step_rad` apart."""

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
        self.obstacles = tuple(CylinderObstacle.of(o) for o in obstacles)
        self.edge_step_rad = float(edge_step_rad)
        self.padding_m = float(padding_m)
        self.lower = np.asarray(self.parameters.position_lower_rad, float)
        self.upper = np.asarray(self.parameters.position_upper_rad, float)
        self.tool_pieces_G = (
            []
            if tool_polygon_G is None
            else convex_decomposition(tool_polygon_G)
        )

        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        arm = AddArm(plant, builder.parser())
        robot_bodies = [plant.GetBodyByName(n, arm) for n in ARM_LINK_NAMES]
        robot_instances = [arm]
        if self.tool_pieces_G:
            tool = plant.AddModelInstance("tool")
            # Planning needs no inertia; any valid one will do.
            body = plant.AddRigidBody(
                "tool", tool, SpatialInertia.SolidSphereWithMass(0.1, 0.05)
            )
            half = tool_thickness_m / 2
            for i, piece in enumerate(self.tool_pieces_G):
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
            robot_bodies.append(body)
            robot_instances.append(tool)
        for i, obstacle in enumerate(self.obstacles):
            x, y = obstacle.center_W
            plant.RegisterCollisionGeometry(
                plant.world_body(),
                RigidTransform([x, y, OBSTACLE_HEIGHT_M / 2]),
                Cylinder(obstacle.radius_m, OBSTACLE_HEIGHT_M),
                f"obstacle{i}",
                ProximityProperties(),
            )
        plant.Finalize()
        builder.scene_graph().collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(
                plant.CollectRegisteredGeometries(robot_bodies)
            )
        )
        self.diagram = builder.Build()
        drake_logger = logging.getLogger("drake")
        level = drake_logger.level
        drake_logger.setLevel(logging.WARNING)  # no context-allocation INFO
        try:
            self.checker = SceneGraphCollisionChecker(
                model=self.diagram,
                robot_model_instances=robot_instances,
                edge_step_size=self.edge_step_rad,
                env_collision_padding=self.padding_m,
                self_collision_padding=0.0,
                implicit_context_parallelism=Parallelism(1),
            )
        finally:
            drake_logger.setLevel(level)
        self.build_time_s = time.perf_counter() - start

    def within_limits(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(
            np.all(q >= self.lower - 1e-9) and np.all(q <= self.upper + 1e-9)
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


# --------------------------------------------------------------------------
# RRT-Connect (OMPL).


class _OmplQuiet:
    """Lowers OMPL's log level for a block and restores it."""

    def __init__(self, level=ou.LOG_WARN):
        self._level = level

    def __enter__(self):
        self._previous = ou.getLogLevel()
        ou.setLogLevel(self._level)

    def __exit__(self, *exc):
        ou.setLogLevel(self._previous)


def _to_state(space, q):
    state = space.allocState()
    for i, value in enumerate(q):
        state[i] = float(value)
    return state


# RRT-Connect's budget per attempt, in state validity checks (each edge it
# adds is checked state by state). The work, not the time, bounds the
# search: the same seed gives the same path on an idle or a loaded machine.
# Random blocked queries need a median 1.2k-1.6k checks and at most 5.4k
# (benchmarks/motion_planning.py prints the counts); leaving a fork's pocket
# round the target it holds (tests/test_retrieval_planner.py) needs 69k.
# 150k is twice that: about what the old limit of 1 s allowed on an idle
# core, and what a query with no path spends.
MAX_STATE_CHECKS = 150_000


class _CountedChecker:
    """The collision checker as OMPL's state validity checker, counting
    its calls so that the search can stop after a fixed amount of work."""

    def __init__(self, checker, budget: int):
        self._checker = checker
        self.budget = int(budget)
        self.count = 0

    def __call__(self, state) -> bool:
        self.count += 1
        return bool(self._checker.CheckConfigCollisionFree(
            np.array([state[0], state[1], state[2]])))

    def spent(self) -> bool:
        return self.count >= self.budget


def _plan_once(
    model: CollisionModel,
    q_start,
    q_goal,
    seed: int,
    max_state_checks: int,
    simplify: bool,
    stats: dict | None = None,
):
    with _OmplQuiet(ou.LOG_NONE):
        # Re-seeding the global generator before anything allocates an RNG
        # makes this query reproducible whatever came before it.
        ou.RNG.setSeed(max(1, int(seed)))
    space = ob.RealVectorStateSpace(NUM_JOINTS)
    bounds = ob.RealVectorBounds(NUM_JOINTS)
    for i in range(NUM_JOINTS):
        bounds.setLow(i, float(model.lower[i]))
        bounds.setHigh(i, float(model.upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    checker = _CountedChecker(model.checker, max_state_checks)
    setup.setStateValidityChecker(checker)
    information = setup.getSpaceInformation()
    information.setStateValidityCheckingResolution(
        model.edge_step_rad / space.getMaximumExtent()
    )
    setup.setPlanner(og.RRTConnect(information))
    setup.setStartAndGoalStates(
        _to_state(space, q_start), _to_state(space, q_goal)
    )
    with _OmplQuiet():
        setup.solve(ob.PlannerTerminationCondition(checker.spent))
        if stats is not None:
            stats["state_checks"] = stats.get("state_checks", 0) + (
                checker.count)
        if not setup.haveExactSolutionPath():
            return None
        path = setup.getSolutionPath()
        if simplify:
            simplifier = setup.getPathSimplifier()
            while simplifier.reduceVertices(path):
                pass
    waypoints = [
        np.array([path.getState(k)[i] for i in range(NUM_JOINTS)])
        for k in range(path.getStateCount())
    ]
    waypoints[0] = np.asarray(q_start, float).copy()
    waypoints[-1] = np.asarray(q_goal, float).copy()
    if simplify:
        waypoints = shortcut_path(model, waypoints, seed=seed)
    return waypoints


def _point_at(path, cumulative, s):
    k = int(np.clip(np.searchsorted(cumulative, s) - 1, 0, len(path) - 2))
    span = cumulative[k + 1] - cumulative[k]
    w = 0.0 if span <= 0 else (s - cumulative[k]) / span
    return k, path[k] + w * (path[k + 1] - path[k])


def shortcut_path(
    model: CollisionModel, path, *, seed: int = 1, rounds: int = 60
) -> list[np.ndarray]:
    """A shorter path through free edges: greedy line of sight over the
    waypoints, then `rounds` seeded random shortcuts between two points on
    the path (Drake's edge checker decides), then line of sight again."""
    path = [np.asarray(q, dtype=float) for q in path]

    def line_of_sight(points):
        result, i = [points[0]], 0
        while i < len(points) - 1:
            j = len(points) - 1
            while j > i + 1 and not model.is_edge_free(points[i], points[j]):
                j -= 1
            result.append(points[j])
            i = j
        return result

    path = line_of_sight(path)
    rng = np.random.default_rng(seed)
    for _ in range(rounds):
        if len(path) < 3:
            break
        lengths = [np.linalg.norm(b - a) for a, b in zip(path, path[1:])]
        cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
        s1, s2 = np.sort(rng.uniform(0.0, cumulative[-1], 2))
        k1, a = _point_at(path, cumulative, s1)
        k2, b = _point_at(path, cumulative, s2)
        if k1 == k2 or not model.is_edge_free(a, b):
            continue
        candidate = path[: k1 + 1] + [a, b] + path[k2 + 1 :]
        new_length = sum(
            np.linalg.norm(y - x) for x, y in zip(candidate, candidate[1:])
        )
        if new_length < cumulative[-1] - 1e-9:
            path = candidate
    path = line_of_sight(path)
    return [
        q
        for k, q in enumerate(path)
        if k == 0 or np.max(np.abs(q - path[k - 1])) > 1e-12
    ]


def plan_joint_path(
    model: CollisionModel,
    q_start,
    q_goal,
    *,
    seed: int = 1,
    max_state_checks: int = MAX_STATE_CHECKS,
    simplify: bool = True,
    attempts: int = 2,
    stats: dict | None = None,
) -> list[np.ndarray] | None:
    """A collision-free joint-space path (list of waypoints, q_start first,
    q_goal last) by RRT-Connect, simplified; None when the start or goal is
    in collision or out of limits, or no path is found within
    `max_state_checks` collision checks per attempt. Every edge is
    re-checked with Drake's edge checker; an attempt whose path fails it is
    retried with the next seed. The same seed gives the same path,
    whatever the machine's speed or load. `stats`, if given, gains the
    number of RRT-Connect's state checks ("state_checks")."""
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    if not (model.is_free(q_start) and model.is_free(q_goal)):
        return None
    if model.is_edge_free(q_start, q_goal):
        return [q_start.copy(), q_goal.copy()]
    for attempt in range(attempts):
        path = _plan_once(
            model, q_start, q_goal, seed + attempt, max_state_checks,
            simplify, stats,
        )
        if path is None:
            return None
        if model.is_path_free(path):
            return path
    return None


def plan_to_hand_pose(
    model: CollisionModel, q_start, hand_pose, **options
) -> list[np.ndarray] | None:
    """A path to any IK solution for `hand_pose` that is collision free,
    trying the solution nearest to q_start first (options as
    plan_joint_path)."""
    q_start = np.asarray(q_start, dtype=float)
    goals = sorted(
        ik_solutions(hand_pose, model.parameters),
        key=lambda q: float(np.linalg.norm(q - q_start)),
    )
    for q_goal in goals:
        if not model.is_free(q_goal):
            continue
        path = plan_joint_path(model, q_start, q_goal, **options)
        if path is not None:
            return path
    return None


# --------------------------------------------------------------------------
# Time parameterisation.

# Rest-to-rest quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: peak ds/dτ and d²s/dτ².
_QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
_QUINTIC_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)


def _limits(values, default) -> np.ndarray:
    return np.asarray(default if values is None else values, dtype=float)


def segment_duration(
    q_from, q_to, velocity_limits, acceleration_limits
) -> float:
    """The shortest duration of a rest-to-rest quintic q_from → q_to whose
    joint velocities and accelerations stay within the limits."""
    delta = np.abs(np.asarray(q_to, float) - np.asarray(q_from, float))
    by_velocity = _QUINTIC_PEAK_VELOCITY * delta / velocity_limits
    by_acceleration = np.sqrt(
        _QUINTIC_PEAK_ACCELERATION * delta / acceleration_limits
    )
    return float(max(np.max(by_velocity), np.max(by_acceleration)))


def time_parameterize(
    path,
    *,
    velocity_limits=None,
    acceleration_limits=None,
    start_time_s: float = 0.0,
    parameters: ArmParameters | None = None,
    min_segment_s: float = 0.05,
) -> PiecewisePolynomial:
    """q(t) along the piecewise-linear joint path `path`, stopping at every
    waypoint: each edge is a rest-to-rest quintic in time (q, v, v̇
    continuous, v = v̇ = 0 at each waypoint), so the motion stays exactly on
    the checked edges. Limits default to ArmParameters.velocity_limit_rad_s
    and DEFAULT_ACCELERATION_LIMITS_RAD_S2."""
    params = parameters or ArmParameters()
    v_max = _limits(velocity_limits, params.velocity_limit_rad_s)
    a_max = _limits(acceleration_limits, DEFAULT_ACCELERATION_LIMITS_RAD_S2)
    points = [np.asarray(q, dtype=float) for q in path]
    kept = [points[0]]
    for q in points[1:]:
        if np.max(np.abs(q - kept[-1])) > 1e-12:
            kept.append(q)
    t = float(start_time_s)
    if len(kept) == 1:
        q = kept[0][:, None]
        return PiecewisePolynomial.FirstOrderHold(
            [t, t + min_segment_s], np.hstack([q, q])
        )
    trajectory = None
    tau = np.linspace(0.0, 1.0, 6)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    for q_from, q_to in zip(kept, kept[1:]):
        duration = max(
            min_segment_s, segment_duration(q_from, q_to, v_max, a_max)
        )
        samples = q_from[:, None] + np.outer(q_to - q_from, s)
        # Six samples of a quintic determine it exactly.
        segment = PiecewisePolynomial.LagrangeInterpolatingPolynomial(
            t + duration * tau, samples
        )
        if trajectory is None:
            trajectory = segment
        else:
            trajectory.ConcatenateInTime(segment)
        t += duration
    return trajectory


def desired_state(trajectory: PiecewisePolynomial, t: float) -> np.ndarray:
    """[q_d, v_d, v̇_d] (9,) for the ArmController at time t; before the
    start and after the end the trajectory's end point, at rest."""
    start, end = trajectory.start_time(), trajectory.end_time()
    if t <= start or t >= end:
        q = trajectory.value(start if t <= start else end)[:, 0]
        return np.concatenate([q, np.zeros(2 * len(q))])
    return np.concatenate(
        [
            trajectory.value(t)[:, 0],
            trajectory.EvalDerivative(t, 1)[:, 0],
            trajectory.EvalDerivative(t, 2)[:, 0],
        ]
    )


class StateEvaluator:
    """desired_state(trajectory, ·) for one trajectory, at the control rate:
    each segment's polynomials (and their first two derivatives) as plain
    coefficient lists, evaluated by Horner's rule. Drake's value and
    EvalDerivative allocate three arrays per call, most of the planner's
    cost at 1 kHz; this agrees with them to rounding."""

    def __init__(self, trajectory: PiecewisePolynomial):
        self._breaks = list(trajectory.get_segment_times())
        self._rows = trajectory.rows()
        self._segments = []
        for k in range(trajectory.get_number_of_segments()):
            rows = []
            for r in range(self._rows):
                c = [float(a) for a in
                     trajectory.getPolynomial(k, r, 0).GetCoefficients()]
                d1 = [i * c[i] for i in range(1, len(c))]
                d2 = [i * d1[i] for i in range(1, len(d1))]
                rows.append((c[::-1], d1[::-1], d2[::-1]))  # highest first
            self._segments.append(rows)
        self._start, self._end = self._breaks[0], self._breaks[-1]
        self._at_start = desired_state(trajectory, self._start).tolist()
        self._at_end = desired_state(trajectory, self._end).tolist()

    def __call__(self, t: float) -> list[float]:
        """[q_d, v_d, v̇_d] at time t, as desired_state."""
        if t <= self._start:
            return self._at_start
        if t >= self._end:
            return self._at_end
        k = bisect.bisect_right(self._breaks, t) - 1
        x = t - self._breaks[k]
        n = self._rows
        out = [0.0] * (3 * n)
        for r, polynomials in enumerate(self._segments[k]):
            for order, coefficients in enumerate(polynomials):
                value = 0.0
                for a in coefficients:
                    value = value * x + a
                out[order * n + r] = value
        return out


# --------------------------------------------------------------------------
# Straight-line Cartesian pulls.


def _speed_profile(length: float, speed: float, acceleration: float):
    """s(t), ṡ(t) along a straight line of `length`: ṡ ramps up and down
    smoothly (quintic smoothstep) with peak acceleration ≤ `acceleration`
    and cruises at `speed`. Returns (duration, function t -> (s, ṡ))."""
    ramp = _QUINTIC_PEAK_VELOCITY * speed / acceleration
    if speed * ramp > length:  # too short to reach the cruise speed
        speed = np.sqrt(length * acceleration / _QUINTIC_PEAK_VELOCITY)
        ramp = _QUINTIC_PEAK_VELOCITY * speed / acceleration
    duration = length / speed + ramp

    def h(x):  # smoothstep: ṡ/speed during the ramp up
        return 10 * x**3 - 15 * x**4 + 6 * x**5

    def integral_h(x):  # ∫ h, with ∫₀¹ h = 1/2
        return 2.5 * x**4 - 3 * x**5 + x**6

    def profile(t: float) -> tuple[float, float]:
        if t <= ramp:
            x = t / ramp
            return speed * ramp * integral_h(x), speed * h(x)
        if t >= duration - ramp:
            x = (duration - t) / ramp
            return length - speed * ramp * integral_h(x), speed * h(x)
        return speed * ramp / 2 + speed * (t - ramp), speed

    return duration, profile


def _reachable_fraction(
    q_start,
    point_G,
    p0,
    p1,
    phi0,
    phi1,
    params,
    max_joint_jump_rad,
    step_m: float = 0.002,
) -> float:
    """The largest fraction of the line p0 → p1 (hand angle φ0 → φ1) that
    IK follows continuously from q_start."""
    count = max(2, int(np.ceil(np.linalg.norm(p1 - p0) / step_m)) + 1)
    q_previous = np.asarray(q_start, dtype=float)
    reached = 0.0
    for fraction in np.linspace(0.0, 1.0, count):
        hand = hand_pose_at_angle(
            p0 + fraction * (p1 - p0), point_G, phi0 + fraction * (phi1 - phi0)
        )
        q = solve_ik_nearest(hand, q_previous, params)
        if q is None or np.max(np.abs(q - q_previous)) > max_joint_jump_rad:
            break
        reached, q_previous = float(fraction), q
    # Keep clear of the boundary, where the Jacobian is singular.
    return max(0.0, reached - 2.0 / (count - 1)) if reached < 1.0 else 1.0


def cartesian_pull(
    q_start,
    point_G,
    end_W,
    *,
    speed_m_s: float = 0.05,
    acceleration_m_s2: float = 0.3,
    hand_angle_end_rad: float | None = None,
    sample_period_s: float = 0.02,
    velocity_limits=None,
    start_time_s: float = 0.0,
    model: CollisionModel | None = None,
    parameters: ArmParameters | None = None,
    max_joint_jump_rad: float = 0.3,
    allow_partial: bool = False,
) -> PiecewisePolynomial | None:
    """q(t) that moves the tool point `point_G` from where it is at
    `q_start` along the straight line to `end_W` at `speed_m_s` (smooth
    ramps, starting and ending at rest), the hand angle turning linearly
    from its start value to `hand_angle_end_rad` (None: kept). IK on samples
    `sample_period_s` apart, on the branch continuous from q_start, joint
    velocities from the Jacobian; the speed is lowered as needed to respect
    the joint velocity limits. None when a sample is out of reach or
    limits, the IK branch jumps, or (with `model`) the swept path is in
    collision. With `allow_partial`, the line is first cut where it leaves
    the arm's reach (IK continuous from q_start), and the pull ends there
    (None only if it cannot move at all)."""
    params = parameters or ArmParameters()
    arm = ArmModel(params)
    v_max = _limits(velocity_limits, params.velocity_limit_rad_s)
    q_start = np.asarray(q_start, dtype=float)
    point_G = np.asarray(point_G, dtype=float)
    x0, y0, phi0 = arm.hand_pose(q_start)
    p0 = tool_point_W((x0, y0, phi0), point_G)
    p1 = np.asarray(end_W, dtype=float)
    phi1 = (
        phi0
        if hand_angle_end_rad is None
        else phi0 + wrap_angle(hand_angle_end_rad - phi0)
    )
    if allow_partial:
        fraction = _reachable_fraction(
            q_start, point_G, p0, p1, phi0, phi1, params, max_joint_jump_rad
        )
        if fraction <= 0.0:
            return None
        p1 = p0 + fraction * (p1 - p0)
        phi1 = phi0 + fraction * (phi1 - phi0)
    length = float(np.linalg.norm(p1 - p0))
    if length < 1e-6 and abs(phi1 - phi0) < 1e-6:
        return time_parameterize([q_start], start_time_s=start_time_s)
    direction = (p1 - p0) / length if length >= 1e-6 else np.zeros(2)
    # Parameterise by the longer of the line and the arc the point sweeps.
    arc = abs(phi1 - phi0) * max(float(np.linalg.norm(point_G)), 0.05)
    path_length = max(length, arc)
    speed = float(speed_m_s)
    for _ in range(4):
        duration, profile = _speed_profile(
            path_length, speed, acceleration_m_s2
        )
        count = max(2, int(np.ceil(duration / sample_period_s)) + 1)
        times = np.linspace(0.0, duration, count)
        qs, vs = [], []
        q_previous = q_start
        for t in times:
            s, s_dot = profile(t)
            fraction = s / path_length
            phi = phi0 + fraction * (phi1 - phi0)
            phi_dot = s_dot / path_length * (phi1 - phi0)
            p = p0 + fraction * length * direction
            p_dot = s_dot / path_length * length * direction
            hand = hand_pose_at_angle(p, point_G, phi)
            q = solve_ik_nearest(hand, q_previous, params)
            if q is None or np.max(np.abs(q - q_previous)) > (
                max_joint_jump_rad
            ):
                return None
            # ṗ_G = ṗ_P − φ̇ ẑ × (R(φ) p_GP).
            r = rotation(phi) @ point_G
            hand_velocity = np.array(
                [p_dot[0] + phi_dot * r[1], p_dot[1] - phi_dot * r[0], phi_dot]
            )
            J = arm.hand_jacobian(q)
            if abs(np.linalg.det(J)) < 1e-9:
                return None
            qs.append(q)
            vs.append(np.linalg.solve(J, hand_velocity))
            q_previous = q
        qs, vs = np.array(qs).T, np.array(vs).T
        ratio = float(np.max(np.abs(vs) / v_max[:, None]))
        if ratio <= 1.0:
            break
        speed = speed / ratio * 0.95
    else:
        return None
    qs[:, 0] = q_start
    vs[:, 0] = 0.0
    vs[:, -1] = 0.0
    if model is not None and not model.is_path_free(list(qs.T)):
        return None
    return PiecewisePolynomial.CubicHermite(times + start_time_s, qs, vs)


__all__ = [
    "CollisionModel",
    "CylinderObstacle",
    "DEFAULT_ACCELERATION_LIMITS_RAD_S2",
    "cartesian_pull",
    "convex_decomposition",
    "desired_state",
    "hand_angle_for_normal",
    "hand_pose_at_angle",
    "hand_pose_for_tool_point",
    "ik_solutions",
    "plan_joint_path",
    "plan_to_hand_pose",
    "reachable",
    "segment_duration",
    "shortcut_path",
    "solve_ik",
    "solve_ik_nearest",
    "time_parameterize",
    "tool_point_W",
    "wrap_angle",
]
