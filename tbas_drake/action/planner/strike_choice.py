"""Strikes in the retrieval, and the choice between a strike and a pull by
what each is expected to do.

A strike drives a face of the tool into the likely target toward the base,
so that the target slides out from under the screen on the impulse alone.
The impulse is the one the associative memory says moves the target that
far (its recall inverted: |J| = √(s/a)); the speed that delivers it follows
from the arm and tool's effective mass at the struck point (strikes.py),
so a heavy tool needs less speed, and reaches farther within the joints'
speed limits. What the strike is expected to do is the probability, over
the likelihood of where the target is and the memory's spread of how far
it slides, that it ends clear of the screen and within the bare hand's
reach; a pull's is the likelihood mass near where its face is aimed. The
planner takes the action with the higher probability per second of
simulated time (`choose_action`)."""

from dataclasses import dataclass
import math

import numpy as np
from scipy.stats import norm
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.arm_controller import payload_from_schema
from tbas_drake.action.motion_planning.cartesian import cartesian_pull
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import (
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import CLEAR_OF_SCREEN_M, cell_centers
from tbas_drake.action.planner.motions import CHECK_S
from tbas_drake.action.planner.strikes import (
    CONTACT_SPEED_FRACTION,
    contact_speed_for_impulse,
    effective_mass_kg,
    face_strike,
    joint_limited_speed_m_s,
    strike_impulse_Ns,
    strike_lengths,
)
from tbas_drake.core.messages import BodySchema, Likelihood
from tbas_drake.sensation.associative_memory import (
    AssociativeMemory,
    DisplacementPrediction,
    predict,
)

# Strike directions off the straight line to the base, in steps of 0.2 rad.
_DEVIATIONS_RAD = np.linspace(-1.2, 1.2, 13)
# The strikes planned in full (a path and a trajectory), best first, at
# most: the rest are scored without a path.
_MAX_STRIKES_PLANNED = 6
# A strike aims to slide the target this many σ beyond the least slide
# that clears the screen (and no farther than it may slide).
_AIM_SIGMAS = 1.5
# The arm plans to a strike's start round the likely target with the
# first of these margins (the target's radius added) in which the start is
# free: the larger keeps off a target off its estimate, the smaller lets a
# pocket's sides start beside it (a touch on the way stops the approach).
_PLAN_MARGINS_M = (0.02, 0.005)
# Cells of the likelihood below this share of its peak are left out of
# the expectation (they hold almost no mass).
_NEGLIGIBLE_CELL = 1e-4
# A strike reaches a target centred within this fraction of the target's
# radius beyond the ends of the struck edge (a glancing blow is no strike).
_EDGE_OVERHANG = 0.5
# The slide is checked against the arm and tool this often, from this far
# beyond where the struck face stops.
_SLIDE_STEP_M = 0.005
_FACE_STOP_CLEARANCE_M = 0.01
# A slide's σ is at least this (a memory that claims none), and a sum of
# probabilities this small is none.
_MIN_SIGMA_M = 1e-9
_TINY = 1e-300
# A strike's run is sampled this often for the speed at which its face
# meets a target off its aim (the braking ramp lasts a few tens of ms).
_RUN_SAMPLE_S = 0.001
# After the strike the tool backs off this far at this speed and
# acceleration (the target is already sliding away from the face).
_BACK_OFF_M = 0.05
_BACK_OFF_SPEED_M_S = 0.3
_BACK_OFF_ACCELERATION_M_S2 = 3.0


@dataclass(frozen=True)
class ActionOption:
    """An action the planner may take, as the choice rule sees it: its
    kind, the probability that the target ends clear of the screen and
    within the bare hand's reach, and the simulated time it takes."""

    kind: str
    probability: float
    duration_s: float
    strikes: int = 1  # a strike chain's length (1: one action)

    @property
    def rate_per_s(self) -> float:
        return self.probability / self.duration_s if (
            self.duration_s > 0) else 0.0


def choose_action(options: list[ActionOption],
                  min_probability: float) -> ActionOption | None:
    """The option with the highest probability of success per second
    among those at least `min_probability` likely to succeed; ties: the
    first listed. None when none is."""
    best = None
    for option in options:
        if option.probability < min_probability:
            continue
        if best is None or option.rate_per_s > best.rate_per_s:
            best = option
    return best


def _clearing_slides(setup, points, direction) -> np.ndarray:
    """clearing_slide_m for each row of `points` (n, 2)."""
    clear = setup.target_radius_m + CLEAR_OF_SCREEN_M
    low = np.array([setup.blinder_x[0] - clear, setup.blinder_y[0] - clear])
    high = np.array([setup.blinder_x[1] + clear, setup.blinder_y[1] + clear])
    p, d = np.atleast_2d(np.asarray(points, float)), np.asarray(direction,
                                                                float)
    slides = np.full(len(p), math.inf)
    for k in range(2):
        if d[k] != 0.0:
            edge = high[k] if d[k] > 0 else low[k]
            slides = np.minimum(slides, (edge - p[:, k]) / d[k])
    outside = np.any((p <= low) | (p >= high), axis=1)
    return np.where(outside, 0.0, slides)


def clearing_slide_m(setup, point, direction) -> float:
    """How far a target centred at `point` slides along the unit
    `direction` before it lies wholly clear of the screen (the screen
    grown by the target's radius and CLEAR_OF_SCREEN_M); 0 when it
    already is; inf when the line never leaves it."""
    return float(_clearing_slides(setup, [point], direction)[0])


def _reach_slides(setup, points, direction) -> np.ndarray:
    """For each row of `points`, how far a target there slides along the
    unit `direction` before its centre lies within the bare hand's reach
    (less CLEAR_OF_SCREEN_M): 0 when it already does, inf when the line
    never comes that near the base."""
    reach = setup.bare_reach_m - CLEAR_OF_SCREEN_M
    p, d = np.atleast_2d(np.asarray(points, float)), np.asarray(direction,
                                                                float)
    along = p @ d
    gap = np.sum(p * p, axis=1) - reach**2
    disc = along**2 - gap
    entry = np.where(disc >= 0, -along - np.sqrt(np.maximum(disc, 0.0)),
                     math.inf)
    return np.where(gap <= 0, 0.0, np.where(entry >= 0, entry, math.inf))


def least_slide_m(setup, point, direction) -> float:
    """The least slide along `direction` that leaves a target at `point`
    both wholly clear of the screen and within the bare hand's reach."""
    return float(max(_clearing_slides(setup, [point], direction)[0],
                     _reach_slides(setup, [point], direction)[0]))


def furthest_slide_m(setup, point, direction) -> float:
    """How far a target may slide along `direction` and still end within
    the bare hand's reach on this side of the base: to the line's point
    closest to the base (past it, it would run into the robot)."""
    p, d = np.asarray(point, float), np.asarray(direction, float)
    return max(0.0, float(-p @ d))


def slide_probability(prediction: DisplacementPrediction, low_m,
                      high_m):
    """P(low ≤ s ≤ high) for the slide s ~ N(mean, σ²) (0 where
    high ≤ low); elementwise for arrays."""
    return normal_interval(prediction.mean_m, prediction.sigma_m, low_m,
                           high_m)


def normal_interval(mean_m, sigma_m, low_m, high_m):
    """P(low ≤ s ≤ high) for s ~ N(mean, σ²), elementwise (0 where
    high ≤ low)."""
    low, high = np.asarray(low_m, float), np.asarray(high_m, float)
    mean = np.asarray(mean_m, float)
    sigma = np.maximum(np.asarray(sigma_m, float), _MIN_SIGMA_M)
    probability = norm.cdf((high - mean) / sigma) - norm.cdf(
        (low - mean) / sigma)
    probability = np.where(high > low, probability, 0.0)
    return float(probability) if probability.ndim == 0 else probability


@dataclass(frozen=True)
class StrikeRecall:
    """What a strike does to a target met `offset` beyond where it was
    aimed (along the push; negative: short of it): the face meets it
    `gap_m + offset` into its run, at the speed its planned motion has
    there (`travel_m`, `speed_m_s`: samples of the run; none beyond its
    end), and the memory recalls the slide of the impulse that speed
    delivers against `effective_mass_kg`."""

    memory: AssociativeMemory
    gap_m: float
    travel_m: np.ndarray
    speed_m_s: np.ndarray
    effective_mass_kg: float
    target_mass_kg: float

    def __call__(self, offsets_m) -> tuple[np.ndarray, np.ndarray]:
        """(mean, σ) of the slide for each offset."""
        at = self.gap_m + np.asarray(offsets_m, float)
        speed = np.interp(at, self.travel_m, self.speed_m_s, left=0.0,
                          right=0.0)
        recalls = [predict(self.memory, [strike_impulse_Ns(
            v, self.effective_mass_kg, self.target_mass_kg), 0.0])
            for v in speed]
        return (np.array([r.mean_m for r in recalls]),
                np.array([r.sigma_m for r in recalls]))


def impulse_for_slide(memory: AssociativeMemory, slide_m: float) -> float:
    """The impulse the memory says slides the target `slide_m`: its
    recall s = a·|J|² inverted."""
    return math.sqrt(max(slide_m, 0.0) / memory.a_m_per_N2s2)


def aimed_slide_m(memory: AssociativeMemory, low_m: float,
                  high_m: float) -> float:
    """The slide a strike aims for: _AIM_SIGMAS σ beyond the least that
    clears the screen (σ the memory's spread there), at most halfway
    between that and the furthest it may slide."""
    sigma = predict(memory, [impulse_for_slide(memory, low_m), 0.0]).sigma_m
    return min(low_m + _AIM_SIGMAS * sigma, 0.5 * (low_m + high_m))


def _met_cells(likelihood: Likelihood, aim_W, direction,
               face_span_m: tuple[float, float]):
    """(cell centres, their mass, the map's whole mass) of the
    likelihood's cells that a face reaching `face_span_m` to either side
    of `aim_W`, across the push along `direction`, meets."""
    P = likelihood.probability
    cx, cy = cell_centers(likelihood)
    keep = P > _NEGLIGIBLE_CELL * P.max()
    u = np.asarray(direction, float)
    n = np.array([-u[1], u[0]])
    cells = np.column_stack([cx[keep], cy[keep]])
    across = (cells - np.asarray(aim_W, float)) @ n
    met = (-face_span_m[0] <= across) & (across <= face_span_m[1])
    return cells[met], P[keep][met], max(float(P.sum()), _TINY)


def strike_success(setup, likelihood: Likelihood, aim_W, direction,
                   face_span_m: tuple[float, float],
                   prediction: DisplacementPrediction | StrikeRecall,
                   blocked_at_m: float = math.inf) -> float:
    """The probability that a strike aimed at `aim_W` along `direction`
    with a face reaching `face_span_m` (to either side of the aim, across
    the push) leaves the target clear of the screen and within reach:
    the likelihood's mass over cells the face meets, each weighted by the
    probability that the recalled slide takes it from there into the
    region (and no farther than `blocked_at_m`, where the robot's own arm
    or tool would stop it). The recall is one `prediction` for every
    cell, or a StrikeRecall: then each cell's, for where along its run
    the face meets a target there."""
    cells, mass, total = _met_cells(likelihood, aim_W, direction,
                                    face_span_m)
    if not len(cells):
        return 0.0
    u = np.asarray(direction, float)
    furthest = np.maximum(0.0, -(cells @ u))
    least = np.maximum(_clearing_slides(setup, cells, u),
                       _reach_slides(setup, cells, u))
    mean, sigma = _recalled(prediction, (cells - np.asarray(aim_W)) @ u)
    inside = normal_interval(mean, sigma, least,
                             np.minimum(blocked_at_m, furthest))
    return float(np.sum(mass * inside) / total)


def _recalled(prediction, offsets_m):
    if isinstance(prediction, StrikeRecall):
        return prediction(offsets_m)
    ones = np.ones(len(offsets_m))
    return prediction.mean_m * ones, prediction.sigma_m * ones


def strike_chain(setup, memory: AssociativeMemory, likelihood: Likelihood,
                 aim_W, direction, face_span_m: tuple[float, float],
                 prediction: DisplacementPrediction, blocked_at_m: float,
                 duration_s: float,
                 recall_at: StrikeRecall | None = None) -> ActionOption | None:
    """A strike too weak to clear the screen alone, valued as the first
    of a chain of strikes along `direction`: each slides the target the
    recalled mean of this one (`prediction`, at the aim), the last aims
    past the least slide left as a single strike does (aimed_slide_m).
    Its probability is the chance that this strike does its part (over
    the cells the face meets, that the slide from there, recalled by
    `recall_at` when given, is at least its mean less 2σ) times the last
    strike's recalled chance of ending in the region (the strikes between
    are planned again on the map the memory has moved); its time is that
    of this strike, once per strike. None when one strike clears, or the
    slide would run into the arm or tool (within 2σ), or it does not
    slide at all."""
    step, sigma = prediction.mean_m, prediction.sigma_m
    least = least_slide_m(setup, aim_W, direction)
    furthest = min(furthest_slide_m(setup, aim_W, direction), blocked_at_m)
    if not (0.0 < step < least) or step + 2.0 * sigma >= blocked_at_m:
        return None
    more = math.ceil((least - step) / step)
    covered = more * step  # by this strike and the more − 1 full ones
    last_low, last_high = least - covered, furthest - covered
    if last_high <= last_low:
        return None
    last = predict(memory, [impulse_for_slide(
        memory, aimed_slide_m(memory, last_low, last_high)), 0.0])
    cells, mass, total = _met_cells(likelihood, aim_W, direction,
                                    face_span_m)
    if not len(cells):
        return None
    mean, spread = _recalled(recall_at or prediction,
                             (cells - np.asarray(aim_W)) @ direction)
    does_its_part = normal_interval(mean, spread, step - 2.0 * sigma,
                                    math.inf)
    probability = float(np.sum(mass * does_its_part) / total) * (
        slide_probability(last, last_low, last_high))
    return ActionOption("strike", probability, (1 + more) * duration_s,
                        strikes=1 + more)


@dataclass(frozen=True)
class StrikePlan:
    """A strike the arm can make: the path to its start, the strike, the
    figures it was chosen by."""

    face: geometry.FaceCandidate
    direction_W: np.ndarray
    path: list
    push: object  # PiecewisePolynomial, from 0
    back_off: object | None  # PiecewisePolynomial from 0, or None
    contact_speed_m_s: float
    effective_mass_kg: float
    impulse_Ns: float
    prediction: DisplacementPrediction
    option: ActionOption


def blocked_slide_m(arm, polygon, q_end, target, direction, radius_m,
                    start_m: float, length_m: float) -> float:
    """How far the target may slide along `direction` from `target`
    before it meets the arm or the tool where the strike leaves them
    (joint angles `q_end`), checked every _SLIDE_STEP_M from `start_m`
    (the struck face stops about there) to `length_m`; inf if nowhere."""
    hand = arm.hand_pose(q_end)
    obstacles = unary_union(
        [geometry.polygon_in_W(Polygon(polygon), hand)]
        + [Polygon(outline) for outline in arm.link_outlines_W(q_end)])
    p, u = np.asarray(target, float), np.asarray(direction, float)
    corridor = LineString([p + start_m * u, p + length_m * u]).buffer(
        radius_m)
    if not corridor.intersects(obstacles):
        return math.inf
    for slide in np.arange(start_m, length_m, _SLIDE_STEP_M):
        centre = p + slide * u
        if Point(*centre).buffer(radius_m).intersects(obstacles):
            return float(slide)
    return math.inf


def _face_span(polygon, face, radius_m: float) -> tuple[float, float]:
    """How far across the push, to either side of the face's contact
    point, the struck edge reaches (plus _EDGE_OVERHANG of a radius)."""
    a, b = (np.asarray(p) for p in geometry.face_points_G(polygon, face))
    n = np.asarray(face.normal_G, float)
    across = np.array([-n[1], n[0]])
    ends = sorted(float((p - face.point_G) @ across) for p in (a, b))
    overhang = _EDGE_OVERHANG * radius_m
    return (max(0.0, -ends[0]) + overhang, max(0.0, ends[1]) + overhang)


def _candidates(planning: Planning, polygon, target, schema: BodySchema,
                memory: AssociativeMemory, target_mass_kg: float, q):
    """(face, direction, effective mass, contact speed) for each face
    and direction whose strike could clear the screen and whose start
    and contact poses the arm reaches: first those whose speed the
    joints' limits allow, the slowest first (the limits spare them most),
    then the rest by the share of their speed the limits allow (the
    farthest-sliding first, for a chain); ties: the order of directions,
    then faces."""
    setup = planning.setup
    radius = float(np.linalg.norm(target))
    inward = -np.asarray(target, float) / radius
    payload = payload_from_schema(schema)
    faces = geometry.face_candidates(polygon, setup.target_radius_m,
                                     gap_m=planning.config.face_gap_m,
                                     min_enclosure=0.0)
    found = []
    for deviation in _DEVIATIONS_RAD:
        c, s = math.cos(deviation), math.sin(deviation)
        u = np.array([c * inward[0] - s * inward[1],
                      s * inward[0] + c * inward[1]])
        low = least_slide_m(setup, target, u)
        high = furthest_slide_m(setup, target, u)
        if not (math.isfinite(low) and high > low):
            continue
        impulse = impulse_for_slide(memory, aimed_slide_m(memory, low, high))
        for face in faces:
            hand = geometry.hand_pose_for_face(face, target, u)
            q_hit = solve_ik_nearest(hand, q)
            if q_hit is None:
                continue
            mass = effective_mass_kg(planning.arm, q_hit, face.point_G, u,
                                     payload)
            speed = contact_speed_for_impulse(impulse, mass, target_mass_kg)
            gap, _ = strike_lengths(speed / CONTACT_SPEED_FRACTION)
            start = hand - np.array([*(gap * u), 0.0])
            if solve_ik_nearest(start, q_hit) is None:
                continue
            cap = joint_limited_speed_m_s(
                planning.arm, q_hit, face.point_G, u,
                planning.arm.parameters.velocity_limit_rad_s)
            found.append((-min(1.0, cap / speed), speed, len(found), face, u,
                          mass))
    found.sort(key=lambda c: c[:3])
    return [(face, u, mass, speed) for _, speed, _, face, u, mass in found]


def _strike_recall(planning: Planning, push, face, direction, gap_m,
                   effective_mass: float, target_mass_kg: float,
                   memory: AssociativeMemory) -> StrikeRecall:
    """The StrikeRecall of a planned strike: its face's run along the
    push and speed, sampled every _RUN_SAMPLE_S."""
    times = np.arange(push.start_time(), push.end_time(), _RUN_SAMPLE_S)
    points = np.array([tool_point_W(
        planning.arm.hand_pose(push.value(t)[:, 0]), face.target_G)
        for t in times])
    # The run only goes forward (np.interp needs it non-decreasing).
    travel = np.maximum.accumulate(
        (points - points[0]) @ np.asarray(direction, float))
    speed = np.gradient(travel, times)
    return StrikeRecall(memory, gap_m, travel, np.maximum(speed, 0.0),
                        effective_mass, target_mass_kg)


def _duration(trajectory) -> float:
    return float(trajectory.end_time() - trajectory.start_time())


def _back_off(planning: Planning, push, direction):
    """After the strike the hand backs straight off along −direction."""
    end_q = push.value(push.end_time())[:, 0]
    hand = planning.arm.hand_pose(end_q)
    return cartesian_pull(end_q, [0.0, 0.0],
                          hand[:2] - _BACK_OFF_M * np.asarray(direction),
                          speed_m_s=_BACK_OFF_SPEED_M_S,
                          acceleration_m_s2=_BACK_OFF_ACCELERATION_M_S2,
                          allow_partial=True)


def plan_strike_retrieval(planning: Planning, q, likelihood: Likelihood,
                          polygon, target, schema: BodySchema,
                          memory: AssociativeMemory,
                          target_mass_kg: float) -> StrikePlan | None:
    """The strike most likely to leave the target clear of the screen
    and within the bare hand's reach per second, among those the arm
    can make (None if none plans)."""
    setup = planning.setup
    target = np.asarray(target, float)
    models = [CollisionModel(polygon, [(
        target[0], target[1], setup.target_radius_m + margin)])
        for margin in _PLAN_MARGINS_M]
    models = [m for m in models if m.is_free(q)]
    if not models:
        return None
    best = None
    tried = 0
    for face, u, mass, speed in _candidates(
            planning, polygon, target, schema, memory, target_mass_kg, q):
        if tried >= _MAX_STRIKES_PLANNED:
            break
        tried += 1
        cruise = speed / CONTACT_SPEED_FRACTION
        gap, _ = strike_lengths(cruise)
        strike = next(filter(None, (
            face_strike(planning, q, polygon, model, face, target,
                        setup.target_radius_m, u, gap, cruise,
                        seed=setup.seed) for model in models)), None)
        if strike is None:
            continue
        path, push, cruise = strike
        contact_speed = cruise * CONTACT_SPEED_FRACTION
        impulse = strike_impulse_Ns(contact_speed, mass, target_mass_kg)
        prediction = predict(memory, impulse * u)
        _, overshoot = strike_lengths(cruise)
        blocked = blocked_slide_m(
            planning.arm, polygon, push.value(push.end_time())[:, 0],
            target, u, setup.target_radius_m,
            overshoot + _FACE_STOP_CLEARANCE_M,
            furthest_slide_m(setup, target, u))
        span = _face_span(polygon, face, setup.target_radius_m)
        recall = _strike_recall(planning, push, face, u, gap, mass,
                                target_mass_kg, memory)
        probability = strike_success(setup, likelihood, target, u, span,
                                     recall, blocked)
        back = _back_off(planning, push, u)
        duration = (time_parameterize(path).end_time() + _duration(push)
                    + (0.0 if back is None else _duration(back))
                    + planning.config.strike_settle_s + CHECK_S)
        option = ActionOption("strike", probability, duration)
        chain = strike_chain(setup, memory, likelihood, target, u, span,
                             prediction, blocked, duration, recall)
        if chain is not None and chain.rate_per_s > option.rate_per_s:
            option = chain
        if best is None or option.rate_per_s > best.option.rate_per_s:
            best = StrikePlan(face, u, path, push, back, contact_speed, mass,
                              impulse, prediction, option)
    return best
