"""Putting the tool down and taking a better one. When the belief says the
target lies where the held tool cannot pull it from (the not-found rule),
but another object on the table could (its predicted pull probability
under the likelihood at least the not-found mass), the robot puts the tool
back where it took it (one held from the start: at a free place), lets
go, backs off, swings the bare hand once (the body schema and the inertia
estimate show the hand empty again), and takes the other. Stages
(status.pickup["stage"]): return → open → back → home → check, then
pickup.py's reach onwards.
"""

import itertools

import numpy as np
from shapely.geometry import Polygon, box

from tbas_drake.action.arm_controller import payload_from_schema
from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.timing import hold
from tbas_drake.action.payload_effort import swing_effort_ratio
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import tool_polygon
from tbas_drake.action.planner.pickup import (
    choice_record,
    look_from_hand,
    new_epoch,
    object_scores,
    ranked,
    say_scores,
    start_reach,
    swing_motion,
)
from tbas_drake.action.planner.pickup_motions import (
    back_off_motion,
    carry_motion,
    obstacles_of,
)
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
    close_action_log,
    enter,
    finish,
    say,
)
from tbas_drake.action.planner.transits import transit
from tbas_drake.action.retrieval_geometry import occluded_region
from tbas_drake.action.table_space import keep_out, outline_at, put_down_places
from tbas_drake.action.tool_choice import pull_probability
from tbas_drake.action.tool_function import ChoiceSetup, pull_reach_m
from tbas_drake.core.messages import Likelihood, ObservedObject

STAGES = ("return", "open", "back", "home", "check")
# A tool held from the start is put down at the first of this many free
# places a carry reaches.
PUT_DOWN_TRIES = 3
# The id of a tool put down in the record's choices (no camera track).
PUT_DOWN_ID = -1
# Once learned, the tool is swapped only for one predicted this much
# likelier to pull the target in (the predictions from the camera's
# outline are a few cm of reach off).
RECHECK_MARGIN = 0.1
# Held still with the hand open before backing off.
OPEN_HOLD_S = 0.4
# The check swing's inertia estimate is read this long after the swing's
# end (when the estimator has taken its last samples in; the record's
# release check reads it as late).
RELEASE_CHECK_AFTER_S = 0.5
# The hand still holds what it put down if the check swing finds at least
# this much beyond the bare hand: half the lightest tool the project
# knows (issue 35's 0.1 kg hook), 500 times the largest error of a bare
# hand's check measured (0.1 g, docs/results/tool_choice.md).
RELEASE_HELD_KG = 0.05
# A hand that failed to let go this many times keeps what it holds (once
# may be a slip; a hand that fails again is jammed).
MAX_RELEASE_FAILURES = 2


def better_object(planning: Planning, status: PlannerStatus,
                  likelihood: Likelihood, at_least: float | None = None):
    """(ranked, scores): the untried objects on the table the hand can
    take, best first under `likelihood`, if the best is at least
    `at_least` likely to pull the target in (default: the not-found
    mass); None otherwise. `scores`: every object's ToolScore at its best
    reachable grip (None: none)."""
    pickup = status.pickup
    objects = pickup.get("_seen") or []
    scores = object_scores(planning, objects, likelihood)
    retriable = _retriable(pickup)
    order = ranked(scores, [k for k in range(len(objects))
                            if k not in pickup["_tried"] or k in retriable])
    needed = planning.config.not_found_mass if at_least is None else at_least
    if not order or scores[order[0]].pull_probability < needed:
        return None
    return order, scores


def _taken_from_table(pickup: dict) -> bool:
    """The hand's tool was taken from the table (not held from the start):
    the hand closed on it at `_q_close`."""
    return "_q_close" in pickup


def _retriable(pickup: dict) -> list[int]:
    """Objects let go where they lay for want of a carry path
    (pickup.let_go), not retried yet, while the hand holds another taken
    from the table: put down elsewhere, that one no longer lies where it
    did, and the way out may be clear. Each is retried once."""
    if not _taken_from_table(pickup):
        return []
    held = pickup.get("chosen")
    return [k for k in pickup.get("_blocked", [])
            if k != held and k not in pickup.get("_retried", [])]


def effort_ratio(planning: Planning, schema) -> float:
    """The swing's peak joint torque with the learned inertia in the hand,
    over the joint's effort limit (payload_effort)."""
    return swing_effort_ratio(planning.arm, payload_from_schema(schema),
                              planning.setup.swing)


def held_probability(planning: Planning, schema, likelihood: Likelihood,
                     effort: float | None = None) -> float:
    """What the choice's own rule predicts of the tool now in the hand,
    from its learned outline and inertia: the belief's mass within its
    pull reach, or 0 when the arm cannot swing what it weighs within its
    effort limits (`effort`, default effort_ratio, over 1)."""
    if effort is None:
        effort = effort_ratio(planning, schema)
    if effort > 1.0:
        return 0.0
    setup = ChoiceSetup.from_planning(planning)
    reach = pull_reach_m(tool_polygon(schema), setup)
    return pull_probability(reach, likelihood, setup)


def recheck_choice(planning: Planning, status: PlannerStatus, t, q, schema,
                   likelihood: Likelihood) -> bool:
    """Once the tool is learned: if another object on the table is
    predicted likelier by RECHECK_MARGIN to pull the target in than the
    learned tool (its outline and its mass: held_probability), put this
    one back and take that one."""
    if not planning.setup.pickup or not status.grip_closed:
        return False
    effort = effort_ratio(planning, schema)
    held = held_probability(planning, schema, likelihood, effort)
    say(status, t, f"the learned tool: p {held:.3f}, the swing needs "
        f"{effort:.2f} of an effort limit")
    return swap_if_better(planning, status, t, q, tool_polygon(schema),
                          likelihood, at_least=held + RECHECK_MARGIN)


def swap_if_better(planning: Planning, status: PlannerStatus, t, q, held_G,
                   likelihood: Likelihood,
                   at_least: float | None = None) -> bool:
    """Starts putting the tool (its learned outline `held_G`) down if
    another object would do better (at least `at_least` likely:
    better_object)."""
    if not planning.setup.pickup or not status.grip_closed or (
            status.pickup.get("release_failures", 0)
            >= MAX_RELEASE_FAILURES):
        return False
    found = better_object(planning, status, likelihood, at_least)
    if found is None:
        return False
    order, scores = found
    pickup = status.pickup
    objects = pickup["_seen"]
    chosen = order[0]
    say_scores(status, t, objects, scores)
    retry = chosen in _retriable(pickup)
    motion, lying = _put_down_motion(planning, status, held_G, t, q,
                                     likelihood, elsewhere=retry)
    if motion is None:
        say(status, t, f"object {objects[chosen].id} would do better, but "
            "no path puts this tool down")
        return False  # it ends not found with this tool
    say(status, t, f"object {objects[chosen].id} reaches where this tool "
        "cannot pull from: put the tool down")
    if retry:
        say(status, t, f"object {objects[chosen].id} was blocked: put this "
            "tool down elsewhere and try it again")
        pickup["_retried"] = pickup.get("_retried", []) + [chosen]
    if lying is not None:
        # Where it will lie is an object on the table, not to be taken;
        # taken from the table, it no longer lies where it did.
        say(status, t, "put it down at ({:.3f}, {:.3f})".format(
            *lying.centroid.coords[0]))
        if _taken_from_table(pickup):
            objects = list(objects)
            objects[pickup["chosen"]] = _put_down_object(lying)
            pickup["_seen"] = objects
        else:
            pickup.update(_tried=pickup["_tried"] + [len(objects)],
                          _seen=objects + [_put_down_object(lying)])
    close_action_log(status, t)
    pickup.update(
        stage="return", _next=order, _scores=scores,
        choices=pickup["choices"] + [choice_record(t, objects, scores,
                                                   chosen)],
        swaps=pickup.get("swaps", []) + [{"t_decided_s": round(t, 3)}])
    status.motion = Motion(MotionKind.TRANSIT, motion)
    enter(status, t, Phase.PICKUP)
    return True


def _put_down_motion(planning: Planning, status: PlannerStatus, held_G, t,
                     q, likelihood: Likelihood | None, *,
                     elsewhere: bool = False):
    """The motion that puts the tool down: out of the hidden region to the
    swing's home if the search left the tool there (transits.transit),
    then the carry back where the hand closed on it, or for one held from
    the start (or `elsewhere`), to the first free place
    (table_space.put_down_places) of PUT_DOWN_TRIES that a carry reaches.
    (motion, where it will lie: its outline in W, None when it goes back
    where it was taken); (None, None) when no carry plans."""
    pickup = status.pickup
    obstacles = obstacles_of(planning, pickup["_seen"],
                             leave_out=pickup.get("chosen"))
    lead = None
    if not CollisionModel(held_G, obstacles).is_free(q):
        setup = planning.setup
        home = np.asarray(setup.swing.home_q, float)
        lead = transit(planning, status, t, q, home, occluded_region(
            setup.blinder_x, setup.blinder_y), held_G,
            likelihood or Likelihood())
        t, q = lead.end_time(), home
    motion, lying = _carry_down(planning, status, held_G, obstacles, t, q,
                                elsewhere)
    if motion is not None and lead is not None:
        lead.ConcatenateInTime(motion)
        motion = lead
    return motion, lying


def _carry_down(planning: Planning, status: PlannerStatus, held_G,
                obstacles, t, q, elsewhere: bool):
    pickup = status.pickup
    if _taken_from_table(pickup) and not elsewhere:
        return carry_motion(planning, held_G, obstacles, pickup["_q_close"],
                            t, q), None
    setup = planning.setup
    (x0, x1), (y0, y1) = setup.blinder_x, setup.blinder_y
    shape = Polygon(held_G)
    (tx0, tx1), (ty0, ty1) = setup.table_x, setup.table_y
    places = put_down_places(shape, [Polygon(o.contour_W)
                                     for o in pickup["_seen"]],
                             keep_out(box(x0, y0, x1, y1), setup.swing),
                             box(tx0, ty0, tx1, ty1))
    for pose, q_goal in itertools.islice(places, PUT_DOWN_TRIES):
        motion = carry_motion(planning, held_G, obstacles, q_goal, t, q)
        if motion is not None:
            return motion, outline_at(shape, pose)
    return None, None


def _put_down_object(lying: Polygon) -> ObservedObject:
    """What the robot knows of a tool it put down: its learned outline where
    it let go (no camera id: PUT_DOWN_ID)."""
    x, y = lying.centroid.coords[0]
    return ObservedObject(
        id=PUT_DOWN_ID, color=(0.0, 0.0, 0.0), center_W=np.array([x, y]),
        axis_angle_rad=0.0, area_m2=float(lying.area),
        contour_W=np.asarray(lying.exterior.coords)[:-1])


def _home(planning: Planning, status: PlannerStatus, t, q):
    """The bare hand to the swing's start, its check swing scheduled."""
    pickup = status.pickup
    motion = carry_motion(planning, None,
                          obstacles_of(planning, pickup["_seen"]),
                          planning.setup.swing.home_q, t, q)
    if motion is None:
        finish(status, t, "not_found", "no path from the rack to the "
               "swing's start", q)
        return
    start = motion.end_time() + planning.setup.swing_settle_s
    new_epoch(status, start, start + planning.setup.swing.duration_s)
    # Exact: the record's tracking compares the arm with this swing's path,
    # and a start rounded to the millisecond is 1 mrad off it.
    pickup.update(stage="home", checks=pickup.get("checks", []) + [{
        "swing_start_s": start,
        "swing_end_s": status.hand_epoch.swing_end_s}])
    say(status, t, "the hand opened: a swing to check that it let go")
    status.motion = Motion(MotionKind.TRANSIT, motion)


def step_swap(planning: Planning, status: PlannerStatus, schema, t,
              q, inertia=None) -> bool:
    """One update of a swap; True when the hand's command changed.
    `inertia`: the inertia estimator's estimate (None: not connected)."""
    pickup = status.pickup
    stage = pickup["stage"]
    if status.motion is not None and t < status.motion.end_s:
        return False
    if stage == "return":
        status.grip_closed = False
        new_epoch(status)  # the hand lets go: the bare arm again
        pickup["stage"] = "open"
        say(status, t, "open the hand")
        status.motion = Motion(MotionKind.HOLD, hold(q, t, OPEN_HOLD_S))
        return True
    if stage == "open":
        pickup["stage"] = "back"
        status.motion = Motion(MotionKind.RELEASE,
                               back_off_motion(planning, t, q))
    elif stage == "back":
        _home(planning, status, t, q)
    elif stage == "home":
        # The swing's own path holds the home until its start: it starts
        # on time (see pickup.to_swing).
        pickup["stage"] = "check"
        status.motion = swing_motion(planning, status.hand_epoch.swing_start_s)
    elif stage == "check":
        return _after_check_swing(planning, status, schema, inertia, t, q)
    return False


def held_mass_kg(inertia) -> float | None:
    """What the inertia estimate says the hand holds beyond the bare hand
    (None: no estimate). An empty hand's is a mass about 0, invalid as a
    body, which is the answer."""
    if inertia is None or inertia.num_samples == 0:
        return None
    return float(inertia.mass_kg)


def _after_check_swing(planning: Planning, status: PlannerStatus, schema,
                       inertia, t, q) -> bool:
    """The bare hand's check swing is over: once its estimate is in
    (RELEASE_CHECK_AFTER_S), a hand that still holds RELEASE_HELD_KG has
    not let go: it closes on what it holds again and goes on with it
    (the swing has learned it again); otherwise it takes the next tool.
    True when the hand's command changed."""
    pickup = status.pickup
    ready = status.hand_epoch.swing_end_s + RELEASE_CHECK_AFTER_S
    if t < ready:
        status.motion = Motion(MotionKind.HOLD, hold(q, t, ready - t))
        return False
    held = held_mass_kg(inertia)
    pickup["checks"][-1].update(held_mass_kg=held, released=(
        None if held is None else held < RELEASE_HELD_KG))
    if held is None:
        say(status, t, "the check swing gave no estimate: taken as let go")
    elif held >= RELEASE_HELD_KG:
        pickup["release_failures"] = pickup.get("release_failures", 0) + 1
        say(status, t, f"the check swing finds {held:.3f} kg in the hand: "
            "it did not let go")
        if not schema.assimilated:
            finish(status, t, "not_found", "the hand holds what it could "
                   "not let go, and the swing did not learn it", q)
            return False
        status.grip_closed = True
        look_from_hand(status, t, q)
        return True
    if not any(start_reach(planning, status, t, q, k)
               for k in pickup["_next"]):
        finish(status, t, "not_found", "no path to a tool that reaches", q)
    return False


__all__ = ["STAGES", "better_object", "step_swap", "swap_if_better"]
