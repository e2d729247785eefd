"""RRT-Connect in joint space (OMPL) on the robot's own collision model:
seeded, bounded by a number of state checks (never by wall-clock time, so a
loaded machine plans the same), then simplified by seeded shortcuts that
Drake's edge checker decides.
"""

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import ik_solutions
from tbas_drake.core.arm_model import NUM_JOINTS

# A shortcut is kept only if it makes the path shorter by more than this
# (rounding aside).
_SHORTER_BY = 1e-9
# Waypoints that differ by no more than this in every joint are one.
_SAME_WAYPOINT_RAD = 1e-12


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
        if new_length < cumulative[-1] - _SHORTER_BY:
            path = candidate
    path = line_of_sight(path)
    return [
        q
        for k, q in enumerate(path)
        if k == 0 or np.max(np.abs(q - path[k - 1])) > _SAME_WAYPOINT_RAD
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
