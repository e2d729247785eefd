"""Tests for the motion-planning library: IK against the forward kinematics
of ArmModel, the collision model against shapely geometry of the same
outlines, RRT-Connect paths checked densely by that independent oracle, and
the time parameterisations against the joint limits."""

import time

import numpy as np
from pydrake.trajectories import PiecewisePolynomial
import pytest
import shapely
from shapely.geometry import Point, Polygon

from tbas_drake.action.motion_planning.cartesian import cartesian_pull
from tbas_drake.action.motion_planning.collision import (
    CollisionModel,
    CylinderObstacle,
    PolygonObstacle,
    convex_decomposition,
)
from tbas_drake.action.motion_planning.kinematics import (
    hand_pose_at_angle,
    hand_pose_for_tool_point,
    ik_solutions,
    reachable,
    solve_ik,
    tool_point_W,
)
from tbas_drake.action.motion_planning.rrt_connect import (
    MAX_STATE_CHECKS,
    plan_joint_path,
    plan_to_hand_pose,
)
from tbas_drake.action.motion_planning.timing import (
    StateEvaluator,
    desired_state,
    time_parameterize,
)
from tbas_drake.core.arm_model import ArmModel, ArmParameters
from tbas_drake.core.planar import wrap_angle
from tbas_drake.world.tools import load_tool

ARM = ArmModel()
PARAMS = ArmParameters()
LOWER = np.asarray(PARAMS.position_lower_rad)
UPPER = np.asarray(PARAMS.position_upper_rad)
V_MAX = np.asarray(PARAMS.velocity_limit_rad_s)

# An L-shaped (non-convex) hook, as a learned outline might be.
HOOK_G = np.array(
    [
        [0.0, -0.012],
        [0.30, -0.012],
        [0.30, 0.10],
        [0.276, 0.10],
        [0.276, 0.012],
        [0.0, 0.012],
    ]
)


def t_tool_polygon() -> np.ndarray:
    return np.asarray(load_tool("T").shape_G.exterior.coords)[:-1]


def robot_shapes_W(q, tool_polygon_G=None) -> list[Polygon]:
    """Oracle: the arm's link rectangles and the tool in W, from ArmModel
    and shapely alone."""
    shapes = [Polygon(outline) for outline in ARM.link_outlines_W(q)]
    if tool_polygon_G is not None:
        x, y, phi = ARM.hand_pose(q)
        c, s = np.cos(phi), np.sin(phi)
        points = np.asarray(tool_polygon_G) @ np.array([[c, s], [-s, c]])
        shapes.append(Polygon(points + [x, y]))
    return shapes


def clearance(q, tool_polygon_G, obstacles) -> float:
    """Oracle: the smallest distance between the robot and the discs."""
    discs = [
        Point(o.center_W).buffer(o.radius_m, quad_segs=64) for o in obstacles
    ]
    return min(
        shape.distance(disc)
        for shape in robot_shapes_W(q, tool_polygon_G)
        for disc in discs
    )


def checker_verdicts(dut, distance_of, *, seed: int, samples: int = 300,
                     margin: float = 0.002) -> tuple[int, int]:
    """Random configurations checked against the oracle `distance_of(q)`:
    free where the distance clears the padding by `margin`, not free where
    it falls short by as much. Returns (decided, in collision)."""
    rng = np.random.default_rng(seed)
    decided = hits = 0
    for q in rng.uniform(LOWER, UPPER, (samples, 3)):
        d = distance_of(q)
        if d > dut.padding_m + margin:
            assert dut.is_free(q), (q, d)
            decided += 1
        elif d < dut.padding_m - margin:
            assert not dut.is_free(q), (q, d)
            decided += 1
            hits += 1
    return decided, hits


def densify(path, step=0.004):
    points = []
    for a, b in zip(path, path[1:]):
        n = max(2, int(np.ceil(np.max(np.abs(b - a)) / step)) + 1)
        points.extend(a + w * (b - a) for w in np.linspace(0, 1, n))
    return points


# ---------------------------------------------------------------- IK


def test_ik_round_trip():
    rng = np.random.default_rng(7)
    for q in rng.uniform(LOWER, UPPER, (500, 3)):
        pose = ARM.hand_pose(q)
        dut = solve_ik(pose, elbow=1 if q[1] >= 0 else -1)
        assert dut is not None
        np.testing.assert_allclose(dut, q, atol=1e-7)
        for q_other in ik_solutions(pose):
            other = ARM.hand_pose(q_other)
            np.testing.assert_allclose(other[:2], pose[:2], atol=1e-9)
            assert abs(wrap_angle(other[2] - pose[2])) < 1e-9
            assert np.all(q_other >= LOWER) and np.all(q_other <= UPPER)


def test_ik_out_of_reach_and_limits():
    assert solve_ik([0.0, 0.70, np.pi / 2]) is None
    assert not reachable([0.0, 0.70, np.pi / 2])
    # Wrist at the base: needs |q2| = π, beyond the elbow limit.
    assert not reachable([0.10, 0.0, 0.0])
    assert reachable([0.0, 0.5, np.pi / 2])
    assert len(ik_solutions([0.0, 0.5, np.pi / 2])) == 2


def test_hand_pose_for_tool_point():
    point_G = np.array([0.26, 0.05])
    normal_G = np.array([-1.0, 0.0])
    direction_W = np.array([0.3, -1.0]) / np.hypot(0.3, 1.0)
    pose = hand_pose_for_tool_point((0.05, 0.8), direction_W, point_G, normal_G)
    np.testing.assert_allclose(
        tool_point_W(pose, point_G), [0.05, 0.8], atol=1e-12
    )
    c, s = np.cos(pose[2]), np.sin(pose[2])
    np.testing.assert_allclose(
        np.array([[c, -s], [s, c]]) @ normal_G, direction_W, atol=1e-12
    )
    q = solve_ik(pose)
    assert q is not None
    np.testing.assert_allclose(
        tool_point_W(ARM.hand_pose(q), point_G), [0.05, 0.8], atol=1e-9
    )


# ---------------------------------------------------------------- geometry


@pytest.mark.parametrize("polygon", [HOOK_G, t_tool_polygon()])
def test_convex_decomposition(polygon):
    pieces = convex_decomposition(polygon)
    shapes = [Polygon(p) for p in pieces]
    for shape in shapes:
        assert shape.is_valid
        assert shape.area == pytest.approx(shape.convex_hull.area, rel=1e-9)
        assert shapely.geometry.LinearRing(shape.exterior).is_ccw
    truth = Polygon(polygon)
    union = shapely.union_all(shapes)
    assert union.symmetric_difference(truth).area < 1e-3 * truth.area
    assert len(pieces) <= 3


def test_convex_decomposition_of_noisy_contour():
    """A dense, jittered outline (as a camera contour) of the hook still
    gives a few convex pieces that cover it within a few millimetres."""
    rng = np.random.default_rng(2)
    truth = Polygon(HOOK_G)
    ring = shapely.segmentize(truth.exterior, 0.002)
    contour = np.asarray(ring.coords)[:-1]
    contour = contour + rng.normal(0.0, 0.0005, contour.shape)
    pieces = convex_decomposition(contour)
    union = shapely.union_all([Polygon(p) for p in pieces])
    assert len(pieces) <= 4
    assert union.hausdorff_distance(truth) < 0.006
    assert truth.difference(union).area < 0.02 * truth.area
    assert union.difference(truth).area < 0.1 * truth.area


@pytest.fixture(scope="module")
def t_scene():
    obstacles = [CylinderObstacle((0.0, 0.6), 0.06)]
    return CollisionModel(t_tool_polygon(), obstacles), obstacles


def test_checker_agrees_with_shapely(t_scene):
    dut, obstacles = t_scene
    polygon = t_tool_polygon()
    decided, _ = checker_verdicts(
        dut, lambda q: clearance(q, polygon, obstacles), seed=3)
    assert decided > 250


def test_polygon_obstacle_agrees_with_shapely():
    """An L-shaped object lying on the table: the checker's verdict on
    random configurations against shapely's distance from the link
    rectangles to the outline."""
    outline_W = HOOK_G + [-0.35, 0.15]
    dut = CollisionModel(None, [PolygonObstacle.of(outline_W)])
    obstacle = Polygon(outline_W)
    decided, hits = checker_verdicts(dut, lambda q: min(
        shape.distance(obstacle) for shape in robot_shapes_W(q)), seed=4)
    assert decided > 250 and hits > 20


def test_tool_changes_collisions():
    """A pose where only the tool reaches the obstacle."""
    obstacles = [(0.0, 0.85, 0.04)]
    q = solve_ik(hand_pose_at_angle((0.0, 0.55), (0, 0), np.pi / 2))
    bare = CollisionModel(None, obstacles)
    with_tool = CollisionModel(HOOK_G, obstacles)
    assert bare.is_free(q)
    assert not with_tool.is_free(q)


# ---------------------------------------------------------------- RRT


def _left_right():
    qa = solve_ik(hand_pose_at_angle((-0.35, 0.5), (0, 0), np.pi / 2 + 0.3))
    qb = solve_ik(
        hand_pose_at_angle((0.35, 0.5), (0, 0), np.pi / 2 - 0.3), elbow=-1
    )
    return qa, qb


def _assert_path_clear(path, q_start, q_goal, polygon, obstacles):
    np.testing.assert_array_equal(path[0], q_start)
    np.testing.assert_array_equal(path[-1], q_goal)
    for q in densify(path):
        assert np.all(q >= LOWER - 1e-9) and np.all(q <= UPPER + 1e-9)
        assert clearance(q, polygon, obstacles) > 0.0


def test_rrt_around_cylinder_bare_arm():
    obstacles = [CylinderObstacle((0.0, 0.45), 0.05)]
    dut = CollisionModel(None, obstacles)
    qa = solve_ik(hand_pose_at_angle((-0.45, 0.3), (0, 0), np.pi / 2))
    qb = solve_ik(hand_pose_at_angle((0.45, 0.3), (0, 0), np.pi / 2), elbow=-1)
    assert dut.is_free(qa) and dut.is_free(qb)
    assert not dut.is_edge_free(qa, qb)  # the straight line hits it
    stats = {}
    path = plan_joint_path(dut, qa, qb, seed=5, stats=stats)
    assert 0 < stats["state_checks"] < MAX_STATE_CHECKS
    assert path is not None and len(path) >= 3
    assert dut.is_path_free(path)
    _assert_path_clear(path, qa, qb, None, obstacles)


def test_rrt_with_t_tool(t_scene):
    dut, obstacles = t_scene
    qa, qb = _left_right()
    assert dut.is_free(qa) and dut.is_free(qb)
    assert not dut.is_edge_free(qa, qb)
    path = plan_joint_path(dut, qa, qb, seed=3)
    assert path is not None
    assert dut.is_path_free(path)
    _assert_path_clear(path, qa, qb, t_tool_polygon(), obstacles)


def test_rrt_is_deterministic(t_scene):
    dut, _ = t_scene
    qa, qb = _left_right()
    first = plan_joint_path(dut, qa, qb, seed=11)
    # An unrelated query in between must not change the next answer.
    plan_joint_path(dut, qb, qa, seed=4)
    second = plan_joint_path(dut, qa, qb, seed=11)
    assert len(first) == len(second)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)


def test_unreachable_goals_return_none_quickly(t_scene):
    dut, obstacles = t_scene
    qa, _ = _left_right()
    # Quickly means without a search: RRT-Connect makes no state check
    # (its cost on a machine is benchmarks/motion_planning.py's question).
    stats = {}
    assert plan_to_hand_pose(dut, qa, [0.0, 0.9, np.pi / 2],
                             stats=stats) is None
    # A goal whose tool sits inside the obstacle.
    inside = solve_ik(hand_pose_at_angle((0.0, 0.6), (0.27, 0.0), np.pi / 2))
    assert inside is not None and not dut.is_free(inside)
    assert plan_joint_path(dut, qa, inside, stats=stats) is None
    beyond_limits = np.array([0.0, 3.0, 0.0])
    assert plan_joint_path(dut, qa, beyond_limits, stats=stats) is None
    assert stats.get("state_checks", 0) == 0


def test_plan_to_hand_pose(t_scene):
    dut, _ = t_scene
    qa, _ = _left_right()
    goal = hand_pose_at_angle((0.3, 0.45), (0, 0), np.pi / 2 - 0.4)
    path = plan_to_hand_pose(dut, qa, goal, seed=2)
    assert path is not None
    reached = ARM.hand_pose(path[-1])
    np.testing.assert_allclose(reached[:2], goal[:2], atol=1e-9)
    assert abs(wrap_angle(reached[2] - goal[2])) < 1e-9


# ---------------------------------------------------------------- timing


def test_time_parameterisation_respects_limits(t_scene):
    dut, _ = t_scene
    qa, qb = _left_right()
    path = plan_joint_path(dut, qa, qb, seed=3)
    acceleration = np.array([6.0, 8.0, 10.0])
    dut_trajectory = time_parameterize(
        path, acceleration_limits=acceleration, start_time_s=2.0
    )
    assert dut_trajectory.start_time() == 2.0
    times = np.linspace(2.0, dut_trajectory.end_time(), 2000)
    v = np.array([dut_trajectory.EvalDerivative(t, 1)[:, 0] for t in times])
    a = np.array([dut_trajectory.EvalDerivative(t, 2)[:, 0] for t in times])
    assert np.all(np.abs(v) <= V_MAX * (1 + 1e-6))
    assert np.all(np.abs(a) <= acceleration * (1 + 1e-6))
    # Some joint uses its limit on some segment (the timing is not lazy).
    assert (
        np.max(
            np.maximum(np.abs(v) / V_MAX, np.abs(a) / acceleration), axis=0
        ).max()
        > 0.99
    )
    for t in (dut_trajectory.start_time(), dut_trajectory.end_time()):
        np.testing.assert_allclose(
            dut_trajectory.EvalDerivative(t, 1)[:, 0], 0.0, atol=1e-9
        )
    np.testing.assert_allclose(
        dut_trajectory.value(2.0)[:, 0], path[0], atol=1e-12
    )
    np.testing.assert_allclose(
        dut_trajectory.value(dut_trajectory.end_time())[:, 0],
        path[-1],
        atol=1e-9,
    )
    # The motion stays on the checked edges.
    assert dut.is_path_free(
        [dut_trajectory.value(t)[:, 0] for t in times[::10]]
    )
    state = desired_state(dut_trajectory, dut_trajectory.end_time() + 1.0)
    np.testing.assert_allclose(state[:3], path[-1], atol=1e-9)
    np.testing.assert_array_equal(state[3:], 0.0)
    middle = desired_state(dut_trajectory, times[700])
    np.testing.assert_allclose(middle[3:6], v[700])


def test_single_point_path_holds():
    q = np.array([1.0, 0.5, -0.3])
    dut = time_parameterize([q, q])
    np.testing.assert_allclose(
        desired_state(dut, 0.01), np.concatenate([q, np.zeros(6)])
    )


@pytest.mark.parametrize("kind", ["quintic_path", "cubic_hermite"])
def test_state_evaluator_agrees_with_drake(kind):
    """The control-rate evaluator gives Drake's value and first two
    derivatives, inside segments, at the breaks and beyond both ends."""
    if kind == "quintic_path":
        trajectory = time_parameterize(
            [np.array([0.1, 0.2, 0.3]), np.array([1.0, -0.5, 0.2]),
             np.array([0.4, 0.9, -1.0])], start_time_s=2.0)
    else:
        times = np.linspace(0.5, 1.5, 11)
        trajectory = PiecewisePolynomial.CubicHermite(
            times, np.vstack([np.sin(times), np.cos(2 * times), times**2]),
            np.vstack([np.cos(times), -2 * np.sin(2 * times), 2 * times]))
    dut = StateEvaluator(trajectory)
    breaks = trajectory.get_segment_times()
    start, end = trajectory.start_time(), trajectory.end_time()
    times = np.concatenate([np.linspace(start - 0.5, end + 0.5, 997),
                            breaks])
    for t in times:
        expected = desired_state(trajectory, float(t))
        np.testing.assert_allclose(dut(float(t)), expected, rtol=1e-9,
                                   atol=1e-9)
    assert dut(end + 1.0)[3:] == [0.0] * 6


# ---------------------------------------------------------------- pulls


def test_cartesian_pull_follows_line():
    point_G = np.array([0.26, 0.05])
    hand = hand_pose_for_tool_point((0.05, 0.85), (0, -1), point_G, (-1, 0))
    q0 = solve_ik(hand)
    speed = 0.08
    dut = cartesian_pull(
        q0, point_G, (0.05, 0.55), speed_m_s=speed, start_time_s=1.0
    )
    assert dut is not None
    times = np.linspace(dut.start_time(), dut.end_time(), 800)
    points = np.array(
        [
            tool_point_W(ARM.hand_pose(dut.value(t)[:, 0]), point_G)
            for t in times
        ]
    )
    np.testing.assert_allclose(points[:, 0], 0.05, atol=2e-4)
    np.testing.assert_allclose(points[0], [0.05, 0.85], atol=1e-9)
    np.testing.assert_allclose(points[-1], [0.05, 0.55], atol=1e-9)
    angles = [ARM.hand_pose(dut.value(t)[:, 0])[2] for t in times]
    assert np.ptp(angles) < 1e-3
    measured = np.linalg.norm(np.diff(points, axis=0), axis=1) / np.diff(times)
    assert measured.max() <= speed * 1.02
    v = np.array([dut.EvalDerivative(t, 1)[:, 0] for t in times])
    assert np.all(np.abs(v) <= V_MAX)
    np.testing.assert_allclose(v[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(dut.value(1.0)[:, 0], q0, atol=1e-12)


def test_cartesian_pull_out_of_reach():
    point_G = np.array([0.26, 0.05])
    hand = hand_pose_for_tool_point((0.05, 0.85), (0, -1), point_G, (-1, 0))
    q0 = solve_ik(hand)
    assert cartesian_pull(q0, point_G, (0.05, 0.30)) is None
    partial = cartesian_pull(q0, point_G, (0.05, 0.30), allow_partial=True)
    assert partial is not None
    end = tool_point_W(
        ARM.hand_pose(partial.value(partial.end_time())[:, 0]), point_G
    )
    assert abs(end[0] - 0.05) < 1e-6 and 0.30 < end[1] < 0.6


def test_cartesian_pull_rejects_collisions():
    point_G = np.array([0.26, 0.05])
    hand = hand_pose_for_tool_point((0.05, 0.85), (0, -1), point_G, (-1, 0))
    q0 = solve_ik(hand)
    free = CollisionModel(HOOK_G, [(-0.4, 0.2, 0.04)])
    pull = cartesian_pull(q0, point_G, (0.05, 0.55), model=free)
    assert pull is not None
    # A post where the elbow ends up, clear of the arm at the start.
    q_end = pull.value(pull.end_time())[:, 0]
    post = CylinderObstacle(tuple(ARM.joint_positions_W(q_end)[1]), 0.03)
    assert clearance(q0, HOOK_G, [post]) > 0.02
    dut = cartesian_pull(
        q0, point_G, (0.05, 0.55), model=CollisionModel(HOOK_G, [post])
    )
    assert dut is None


class _SlowModel:
    """A collision model whose checker takes a millisecond a check, as on
    a loaded machine; everything else is the wrapped model's."""

    def __init__(self, model):
        self._model = model
        self.checker = self

    def CheckConfigCollisionFree(self, q):
        time.sleep(0.001)
        return self._model.checker.CheckConfigCollisionFree(q)

    def __getattr__(self, name):
        return getattr(self._model, name)


def test_rrt_is_bounded_by_work_not_time(t_scene):
    """RRT-Connect stops after a number of state checks, not seconds: a
    checker 10-100 times slower gives the very same path, and a budget too
    small for the query ends the search with no path after that work."""
    dut, _ = t_scene
    qa, qb = _left_right()
    fast_stats, slow_stats = {}, {}
    fast = plan_joint_path(dut, qa, qb, seed=11, stats=fast_stats)
    slow = plan_joint_path(_SlowModel(dut), qa, qb, seed=11, stats=slow_stats)
    assert fast is not None and len(fast) == len(slow)
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)
    assert fast_stats == slow_stats
    spent = {}
    assert plan_joint_path(dut, qa, qb, seed=11, max_state_checks=20,
                           stats=spent) is None
    # RRT-Connect looks at the budget once per extension of its trees.
    assert 20 <= spent["state_checks"] < 20 + 200
