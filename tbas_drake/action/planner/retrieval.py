"""Planning a retrieval: every face of the tool polygon is checked for how
well it holds the target and whether the arm can put it behind the likely
target; RRT-Connect takes the tool round the target to a pre-pose beside
it, joint 1 swings the face in behind, and a straight Cartesian pull brings
it toward the base. A target too far out for any face to get behind it
with the margin a retrieval keeps is first dragged: a face that fits
behind it pushes it in (up to 80° off the line to the base) as far as the
arm reaches."""

from dataclasses import dataclass
import math

import numpy as np
from shapely.geometry import Point, Polygon

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.cartesian import cartesian_pull
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import (
    reachable,
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import out_from_under, spread
from tbas_drake.action.planner.motions import (
    ROUND_TARGET_SHRINK_M,
    backed_off,
)
from tbas_drake.action.planner.pickup_motions import table_obstacles
from tbas_drake.action.planner.status import (
    ActionKind,
    ActionRecord,
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
    enter,
    log_action,
    say,
    shifted,
)
from tbas_drake.core.ties import rank_key

# Pull directions off the straight line to the base: a retrieval's up to
# 1.2 rad (about 70°), a drag's up to 1.4 rad (80°), in steps of 0.2 rad.
_RETRIEVE_DEVIATIONS_RAD = np.linspace(-1.2, 1.2, 13)
_DRAG_DEVIATIONS_RAD = np.linspace(-1.4, 1.4, 15)
# A retrieval's pull that cannot reach retrieved_radius_m may still end at
# the line's closest point to the base if it is this far inside the bare
# hand's reach.
_INSIDE_BARE_REACH_M = 0.07
# A placement's score: the face's enclosure less this much per radian off
# the line to the base.
_DEVIATION_PENALTY_PER_RAD = 0.15
# The best placements tried, at most.
_MAX_PLACEMENTS_TRIED = 40
# Swing-ins stopped by the target, with a face at one place on the tool
# (within _MISS_RADIUS_M), before faces elsewhere are tried first.
_MAX_SWING_IN_MISSES = 2
_MISS_RADIUS_M = 0.02
# Far from the target the tool keeps the radius that holds this fraction
# of the likelihood's mass about the target (at most _MAX_SPREAD_M; with
# no likelihood, _DEFAULT_SPREAD_M) as a margin for the estimate's error.
_SPREAD_FRACTION = 0.8
_MAX_SPREAD_M = 0.06
_DEFAULT_SPREAD_M = 0.03
# Leaving a target the tool lies against, the arm keeps this margin.
_CLOSE_MARGIN_M = 0.01
# A placement whose tool comes closer than this to the target's disk is
# no placement behind it.
_MIN_BEHIND_GAP_M = 0.002
# The pre-poses beside the target: joint 1 this far from q_behind, either
# side; pre-poses are ranked by their clearance to the millimetre.
_PRE_POSE_OFFSETS_RAD = (0.3, -0.3, 0.5, -0.5)
_CLEARANCE_DECIMALS = 3
# The swing-in's clearance is checked from this far short of q_behind
# (at q_behind the face is next to the target by design) to this far, at
# this many samples.
_SWING_IN_FIRST_RAD = 0.05
_SWING_IN_LAST_RAD = 0.3
_SWING_IN_SAMPLES = 11


def misses_near(misses: list, target_G) -> int:
    """How many swing-ins in `misses` were stopped with the target at a
    place on the tool near `target_G`."""
    return sum(1 for p in misses if np.hypot(p[0] - target_G[0],
                                             p[1] - target_G[1])
               < _MISS_RADIUS_M)


def pull_length(target, direction, radius, acceptable) -> float | None:
    """How far to pull the target along `direction`: until it is within
    `radius` of the base, or else to the line's closest point to the base
    if that is within `acceptable`; None if neither."""
    b = float(np.dot(target, direction))
    c = float(np.dot(target, target)) - radius**2
    disc = b * b - c
    if disc >= 0 and -b - np.sqrt(disc) > 0:
        return float(-b - np.sqrt(disc))
    closest = -b
    if closest > 0 and np.linalg.norm(target + closest * direction) <= (
            acceptable):
        return float(closest)
    return None


def _disk(center, radius):
    return Point(float(center[0]), float(center[1])).buffer(radius)


def placements(planning: Planning, polygon, target, *, drag: bool) -> list:
    """(score, face, direction, hand, length) for every face of the tool
    and pull direction off the straight line to the base whose hand
    pose the arm reaches, best first. A retrieval needs a face that
    holds the target (enclosure, a margin for the estimate's error) and
    a line that brings it within the bare hand's reach; a drag, for a
    target no such face gets behind, takes any face that fits behind it
    and pushes it inward at all (up to 80° off the line to the base),
    as far as the arm can."""
    config, setup = planning.config, planning.setup
    radius = float(np.linalg.norm(target))
    inward = -target / radius
    if drag:
        faces = geometry.face_candidates(
            polygon, setup.target_radius_m, gap_m=config.face_gap_m,
            min_enclosure=config.drag_min_enclosure)
        deviations = _DRAG_DEVIATIONS_RAD
        acceptable = math.inf
    else:
        faces = geometry.face_candidates(
            polygon, setup.target_radius_m, gap_m=config.face_gap_m,
            fit_margin_m=config.face_fit_margin_m)
        deviations = _RETRIEVE_DEVIATIONS_RAD
        acceptable = setup.bare_reach_m - _INSIDE_BARE_REACH_M
    options = []
    for face in faces:
        for deviation in deviations:
            c, s = np.cos(deviation), np.sin(deviation)
            direction = np.array([c * inward[0] - s * inward[1],
                                  s * inward[0] + c * inward[1]])
            length = pull_length(target, direction,
                                 config.retrieved_radius_m, acceptable)
            if length is None or not (drag or out_from_under(
                    setup, target + length * direction)):
                continue
            hand = geometry.hand_pose_for_face(face, target, direction)
            if not reachable(hand):
                continue
            score = face.enclosure - _DEVIATION_PENALTY_PER_RAD * abs(
                deviation)
            options.append((score, face, direction, hand, length))
    # Equal scores (mirror faces) keep the faces' order.
    options.sort(key=lambda option: -rank_key(option[0]))
    return options


class _RoundTarget:
    """The collision models of the arm and tool against the likely target:
    `far` keeps a margin for the estimate's error, `near` only misses the
    target itself (the checker pads obstacles by its own padding), and
    `close`, made when first needed, keeps a centimetre for leaving a
    target the tool lies against; `disk` is the target's outline. Each
    holds the objects lying on the table too (`table`)."""

    def __init__(self, polygon, target, radius_m: float, spread_m: float,
                 table=()):
        self._polygon, self._target, self._radius_m = polygon, target, (
            radius_m)
        self._table = list(table)
        self.far = CollisionModel(polygon, [(
            target[0], target[1], radius_m + spread_m)] + self._table)
        self.near = CollisionModel(polygon, [(
            target[0], target[1], radius_m - ROUND_TARGET_SHRINK_M)]
            + self._table)
        self.disk = _disk(target, radius_m)
        self._close = None

    @property
    def has_close(self) -> bool:
        return self._close is not None

    def close(self) -> CollisionModel:
        if self._close is None:
            target = self._target
            self._close = CollisionModel(self._polygon, [(
                target[0], target[1], self._radius_m + _CLOSE_MARGIN_M)]
                + self._table)
        return self._close


def swing_in_clearance(arm, shape, target, q_behind, side: float) -> float:
    """The least distance from the tool to the estimated target's
    centre while joint 1 swings in from `side` (±1), from
    _SWING_IN_LAST_RAD to _SWING_IN_FIRST_RAD short of q_behind (at
    q_behind the face is next to the target by design)."""
    centre = Point(float(target[0]), float(target[1]))
    return min(
        geometry.polygon_in_W(shape, arm.hand_pose(
            q_behind + np.array([side * d, 0.0, 0.0]))).distance(centre)
        for d in np.linspace(_SWING_IN_FIRST_RAD, _SWING_IN_LAST_RAD,
                             _SWING_IN_SAMPLES))


def _approach(planning: Planning, models: _RoundTarget, q, q_behind, *,
              shape, target):
    """A path round the likely target to a pre-pose beside it, then
    joint 1 swings the face in behind it: from the side along which the
    tool keeps farthest from the target until it arrives (`shape` the
    tool polygon in G, `target` the estimate), so that a target off its
    estimate is not knocked by the rest of the tool on the way in."""
    far, near = models.far, models.near
    if not near.is_free(q_behind):
        return None
    # Just after a pull the tool is within the margin of the target it
    # let go of: leave it with a smaller margin, or round the target
    # itself.
    start_models = (models.close(),) if models.has_close else ()
    model = next((m for m in (far, *start_models, near)
                  if m.is_free(q)), near)
    options = []
    for delta in _PRE_POSE_OFFSETS_RAD:
        q_pre = q_behind + np.array([delta, 0.0, 0.0])
        if not (far.is_free(q_pre) and near.is_edge_free(q_pre,
                                                         q_behind)):
            continue
        clearance = swing_in_clearance(
            planning.arm, shape, target, q_behind, math.copysign(1.0, delta))
        options.append((-round(clearance, _CLEARANCE_DECIMALS),
                        len(options), q_pre))
    for _, _, q_pre in sorted(options):
        path = plan_joint_path(model, q, q_pre, seed=planning.setup.seed)
        if path is not None:
            return path + [q_behind]
    return None


def _plan_placement(planning: Planning, models: _RoundTarget, q, option, *,
                    shape, target, drag: bool):
    """(approach path, pull, where the pull leaves the target) for one
    placement, or None if the arm cannot put the face there, the pull
    does not bring the target in (a drag: by min_drag_gain_m; a
    retrieval: out from under the screen) or no approach plans."""
    config, setup = planning.config, planning.setup
    _, face, direction, hand, length = option
    q_behind = solve_ik_nearest(hand, q)
    if q_behind is None or geometry.polygon_in_W(shape, hand).distance(
            models.disk) < _MIN_BEHIND_GAP_M:
        return None
    pull = cartesian_pull(
        q_behind, face.target_G, target + length * direction,
        speed_m_s=config.pull_speed_m_s, allow_partial=True)
    if pull is None:
        return None
    end = tool_point_W(planning.arm.hand_pose(
        pull.value(pull.end_time())[:, 0]), face.target_G)
    if drag and np.linalg.norm(end) > (
            float(np.linalg.norm(target)) - config.min_drag_gain_m):
        return None  # the arm cannot bring it meaningfully closer
    if not drag and not out_from_under(setup, end):
        return None  # the arm stops short: left under the screen
    if not models.has_close and not models.far.is_free(q):
        models.close()
    approach = _approach(planning, models, q, q_behind, shape=shape,
                         target=target)
    if approach is None:
        return None
    return approach, pull, end


@dataclass(frozen=True)
class RetrievalPlan:
    """A retrieval (or a drag) the arm can make, not yet started."""

    kind: ActionKind
    target: np.ndarray
    polygon: np.ndarray
    option: tuple  # (score, face, direction, hand, length)
    approach: list
    pull: object  # PiecewisePolynomial, from 0
    end: np.ndarray  # where the pull leaves the target
    back_off: object | None  # PiecewisePolynomial from 0, or None

    def duration_s(self, planning: Planning) -> float:
        """The simulated time it takes: the back-off, the transit round
        the target, the slow swing-in behind it and the pull, timed as
        _start_pull times them (the release and the look after it not
        counted)."""
        transit = time_parameterize(self.approach[:-1])
        swing_in = time_parameterize(self.approach[-2:], velocity_limits=(
            _swing_in_limits(planning)))
        back = 0.0 if self.back_off is None else (
            self.back_off.end_time() - self.back_off.start_time())
        return float(back + transit.end_time() + swing_in.end_time()
                     + self.pull.end_time() - self.pull.start_time())


def find_retrieval(planning: Planning, status: PlannerStatus, t, q,
                   likelihood, polygon, target) -> RetrievalPlan | None:
    """Checks every face of the tool (and pull directions up to 70°
    off the straight line to the base) for how well it holds the
    target and whether the arm can put it behind the target and pull;
    the best that plans. When none can, a drag: a face that fits
    behind the target pushes it inward as far as the arm reaches, and
    the next retrieval starts from where the contact leaves it. None
    (and the reason said) when neither plans."""
    config, setup = planning.config, planning.setup
    target = np.asarray(target, float)
    radius = float(np.linalg.norm(target))
    if radius <= config.retrieved_radius_m:
        return None
    # Far from the target the tool keeps a margin for the estimate's
    # error; the last swing-in only has to miss the target itself.
    spread_m = _DEFAULT_SPREAD_M if likelihood is None else min(
        _MAX_SPREAD_M, spread(likelihood, target, _SPREAD_FRACTION))
    models = _RoundTarget(polygon, target, setup.target_radius_m, spread_m,
                          table_obstacles(status))
    shape = Polygon(polygon)
    # Where the tool still overlaps the likely target (a pull let go of
    # it against the tool), no path can start: back off first.
    back_off = None
    if not models.near.is_free(q):
        back_off = backed_off(planning, q, models.close(), shape, target)
        if back_off is not None:
            q = back_off.value(back_off.end_time())[:, 0]
    counts = []
    for drag in (False, True):
        options = placements(planning, polygon, target, drag=drag)
        counts.append(len(options))
        # A place on the tool whose way in a contact stopped twice goes
        # last: the same placement would meet it again.
        options.sort(key=lambda option: misses_near(
            status.swing_in_misses, option[1].target_G)
            >= _MAX_SWING_IN_MISSES)
        for option in options[:_MAX_PLACEMENTS_TRIED]:
            plan = _plan_placement(planning, models, q, option, shape=shape,
                                   target=target, drag=drag)
            if plan is None:
                continue
            approach, pull, end = plan
            return RetrievalPlan(
                ActionKind.DRAG if drag else ActionKind.RETRIEVE, target,
                np.asarray(polygon), option, approach, pull, end, back_off)
    say(status, t, "no face can reach behind the likely target "
        f"at {np.round(target, 3).tolist()} (r {radius:.3f} m; "
        f"{counts[0]} reachable placements, {counts[1]} for a "
        "drag)")
    return None


def start_retrieval(planning: Planning, status: PlannerStatus, t,
                    plan: RetrievalPlan, expected: dict | None = None):
    """Starts a planned retrieval or drag."""
    _start_pull(planning, status, t, plan.target, plan.polygon, plan.option,
                plan.approach, plan.pull, plan.kind, plan.end,
                plan.back_off, expected)


def plan_retrieval(planning: Planning, status: PlannerStatus, t, q,
                   likelihood, polygon, target) -> bool:
    """find_retrieval, started if it plans."""
    plan = find_retrieval(planning, status, t, q, likelihood, polygon,
                          target)
    if plan is None:
        return False
    start_retrieval(planning, status, t, plan)
    return True


def _swing_in_limits(planning: Planning) -> np.ndarray:
    return planning.config.swing_in_speed_scale * np.asarray(
        planning.arm.parameters.velocity_limit_rad_s)


def _start_pull(planning: Planning, status: PlannerStatus, t, target,
                polygon, option, approach, pull, kind: ActionKind, end,
                back_off=None, expected: dict | None = None):
    _, face, direction, _, _ = option
    status.target_estimate_W = target
    status.pull_direction_W = direction
    status.face = face
    # Round the target at full speed, then in behind it slowly, so
    # that touching it where the estimate was wrong barely moves it.
    transit = time_parameterize(approach[:-1], start_time_s=t)
    swing_in = time_parameterize(approach[-2:], velocity_limits=(
        _swing_in_limits(planning)))
    status.motion = Motion(MotionKind.APPROACH, transit,
                           stop_on_contact=True)
    status.queue = [Motion(MotionKind.SWING_IN, swing_in,
                           stop_on_contact=True),
                    Motion(MotionKind.PULL, pull)]
    if back_off is not None:
        # Away from the target it rests against, not stopped by that
        # contact.
        status.queue.insert(0, status.motion)
        status.motion = Motion(MotionKind.BACK_OFF, shifted(back_off, t))
    status.actions += 1
    status.retrieve_attempts += 1
    log_action(status, t, ActionRecord(
        kind, round(t, 3), face_G=geometry.face_points_G(polygon, face),
        expected=expected))
    # A pull moves the target (or loses it): every band may be swept
    # again (the time bound and the action budget still end the task).
    status.lane_sweeps = {}
    if status.phase != Phase.RETRIEVE:
        enter(status, t, Phase.RETRIEVE)
    what = ("drag inward" if kind == ActionKind.DRAG else "retrieve")
    say(status, t, f"action {status.actions}: {what} from "
        f"{np.round(target, 3).tolist()} to "
        f"{np.round(end, 3).tolist()} with face "
        f"{face.edge_index} at {np.round(face.target_G, 3)} "
        f"(enclosure {face.enclosure:.2f})")
