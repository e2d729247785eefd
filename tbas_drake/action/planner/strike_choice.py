"""Strikes in the retrieval: the strikes the arm can make, planned, and
the best of them by what each is expected to do (strike_expectation.py).

A strike swings a face of the tool into the likely target toward the base
(swing_blows.py: the hand angle free, the face at full speed at the
contact, braking from there on), so that the target slides out from
under the screen on the impulse alone.
The impulse is the one the associative memory says moves the target that
far (its recall inverted: |J| = √(s/a)); the speed that delivers it follows
from the arm and tool's effective mass at the struck point (strikes.py),
so a heavy tool needs less speed, and reaches farther within the joints'
speed limits. What the strike is expected to do is the probability, over
the likelihood of where the target is and the memory's spread of how far
it slides, that it ends clear of the screen and within the bare hand's
reach.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.arm_controller import payload_from_schema
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.kinematics import (
    solve_ik_nearest,
    tool_point_W,
)
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.motions import CHECK_S
from tbas_drake.action.planner.strike_expectation import (
    ActionOption,
    StrikeRecall,
    aimed_slide_m,
    furthest_slide_m,
    impulse_for_slide,
    least_slide_m,
    strike_chain,
    strike_success,
    with_delivery,
)
from tbas_drake.action.planner.strikes import (
    contact_speed_for_impulse,
    effective_mass_kg,
    strike_impulse_Ns,
)
from tbas_drake.action.planner.swing_blows import (
    face_swing,
    face_travel_m,
    fastest_rates,
    touching,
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
# The arm plans to a strike's start round the likely target with the
# first of these margins (the target's radius added) in which the start is
# free: the larger keeps off a target off its estimate, the smaller lets a
# pocket's sides start beside it (a touch on the way stops the approach).
_PLAN_MARGINS_M = (0.02, 0.005)
# A strike reaches a target centred within this fraction of the target's
# radius beyond the ends of the struck edge (a glancing blow is no strike).
_EDGE_OVERHANG = 0.5
# The slide is checked against the arm and tool this often, from this far
# beyond where the struck face stops.
_SLIDE_STEP_M = 0.005
_FACE_STOP_CLEARANCE_M = 0.01
# A strike's run is sampled this often for the speed at which its face
# meets a target off its aim (the braking ramp lasts a few tens of ms).
_RUN_SAMPLE_S = 0.001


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
    and direction whose strike could clear the screen and whose contact
    pose the arm reaches: first those whose speed the joints' limits
    allow (the hand angle free, as a swing moves it), the slowest first
    (the limits spare them most), then the rest by the share of their
    speed the limits allow (the farthest-sliding first, for a chain);
    ties: the order of directions, then faces."""
    setup = planning.setup
    radius = float(np.linalg.norm(target))
    inward = -np.asarray(target, float) / radius
    payload = payload_from_schema(schema)
    faces = geometry.face_candidates(polygon, setup.target_radius_m,
                                     gap_m=planning.config.face_gap_m,
                                     min_enclosure=0.0)
    limits = planning.arm.parameters.velocity_limit_rad_s
    found = []
    for deviation in _DEVIATIONS_RAD:
        c, s = math.cos(deviation), math.sin(deviation)
        u = np.array([c * inward[0] - s * inward[1],
                      s * inward[0] + c * inward[1]])
        low = least_slide_m(setup, target, u)
        high = furthest_slide_m(setup, target, u)
        if not (math.isfinite(low) and high > low):
            continue
        impulse = impulse_for_slide(memory, aimed_slide_m(
            memory, low, high, planning.config.strike_delivery_spread))
        for face in faces:
            hand = geometry.hand_pose_for_face(
                touching(face, setup.target_radius_m), target, u)
            q_hit = solve_ik_nearest(hand, q)
            if q_hit is None:
                continue
            _, cap = fastest_rates(planning.arm, q_hit, face.point_G, u,
                                   limits)
            if cap <= 0.0:
                continue
            mass = effective_mass_kg(planning.arm, q_hit, face.point_G, u,
                                     payload)
            speed = contact_speed_for_impulse(impulse, mass, target_mass_kg)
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
                        effective_mass, target_mass_kg,
                        planning.config.strike_delivery_spread)


def _duration(trajectory) -> float:
    return float(trajectory.end_time() - trajectory.start_time())


def _back_off(blow):
    """After the swing the arm goes back the way it came, through the
    contact pose to the swing's start, at the planner's joint limits: the
    target slid off ahead of the face, and the tool no longer lies where
    the camera must see it come to rest (the segmenter masks the tool's
    outline)."""
    return time_parameterize([blow.end_q, blow.contact_q, blow.start_q])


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
    payload = payload_from_schema(schema)
    for face, u, mass, speed in _candidates(
            planning, polygon, target, schema, memory, target_mass_kg, q):
        if tried >= _MAX_STRIKES_PLANNED:
            break
        tried += 1
        swing = next(filter(None, (
            face_swing(planning, q, polygon, model, face, target,
                       setup.target_radius_m, u, speed, payload,
                       seed=setup.seed) for model in models)), None)
        if swing is None:
            continue
        push = swing.blow.trajectory
        contact_speed = swing.speed_at_estimate_m_s
        impulse = strike_impulse_Ns(contact_speed, mass, target_mass_kg)
        prediction = predict(memory, impulse * u)
        spread = planning.config.strike_delivery_spread
        prediction = replace(prediction, sigma_m=float(with_delivery(
            prediction.sigma_m, prediction.mean_m, spread)))
        touch = touching(face, setup.target_radius_m)
        run_on = face_travel_m(planning.arm, swing.blow, touch.target_G, u,
                               push.end_time()) - swing.gap_m
        blocked = blocked_slide_m(
            planning.arm, polygon, push.value(push.end_time())[:, 0],
            target, u, setup.target_radius_m,
            run_on + _FACE_STOP_CLEARANCE_M,
            furthest_slide_m(setup, target, u))
        span = _face_span(polygon, face, setup.target_radius_m)
        recall = _strike_recall(planning, push, touch, u, swing.gap_m, mass,
                                target_mass_kg, memory)
        probability = strike_success(setup, likelihood, target, u, span,
                                     recall, blocked)
        back = _back_off(swing.blow)
        duration = (time_parameterize(swing.path).end_time()
                    + _duration(push)
                    + (0.0 if back is None else _duration(back))
                    + planning.config.strike_settle_s + CHECK_S)
        option = ActionOption("strike", probability, duration)
        chain = strike_chain(setup, memory, likelihood, target, u, span,
                             prediction, blocked, duration, recall, spread)
        if chain is not None and chain.rate_per_s > option.rate_per_s:
            option = chain
        if best is None or option.rate_per_s > best.option.rate_per_s:
            best = StrikePlan(face, u, swing.path, push, back, contact_speed,
                              mass, impulse, prediction, option)
    return best
