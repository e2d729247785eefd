"""The task's rules (search and retrieve), as plain functions over the
planner's status and its inputs at one step: each rule either acts (sets
a motion, ends the task) and returns True, or leaves the step to the next
rule. The first rules are common to the task with the localisation and the
baseline; then each has its own (LOCALIZED_RULES here, the baseline's in
baseline.py)."""

from dataclasses import dataclass, field
import math

import numpy as np

from tbas_drake.action.motion_planning.timing import hold
from tbas_drake.action.planner import motions
from tbas_drake.action.planner.adaptive import (
    feel_strike,
    plan_adaptive_retrieval,
)
from tbas_drake.action.planner.baseline import BASELINE_RULES
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import (
    concentrated,
    out_from_under,
    pull_reach,
    searchable_mass,
    target_seen,
    tool_polygon,
    under_screen,
    weighted_peak,
)
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    PlannerStatus,
    finish,
    say,
    shifted,
)
from tbas_drake.action.planner.swap import swap_if_better
from tbas_drake.core.messages import (
    BodySchema,
    ContactEstimate,
    Likelihood,
    Observations,
)
from tbas_drake.sensation.associative_memory import AssociativeMemory

# A hold that lasts until the next step decides (a release the arm cannot
# make; a check whose frame was lost).
SHORT_HOLD_S = 0.1
# A touch the likelihood's peak lies within this of is placed at the
# peak (the likelihood holds the push the touch gave the target).
_PEAK_HOLDS_TOUCH_M = 0.1
# A felt target no retrieval plans for is looked for when it lies within
# this beyond retrieved_radius_m.
_LOOK_BEYOND_RETRIEVED_M = 0.03
# Motions after which the camera's view says nothing new yet (the tool
# has just left the target).
_UNSETTLED = (MotionKind.RETREAT, MotionKind.RELEASE)


@dataclass
class TaskInputs:
    """What the rules read at one step: the planner's input ports' values
    (the system reads each port when a rule first asks for it)."""

    contact: ContactEstimate = field(default_factory=ContactEstimate)
    observations: Observations = field(default_factory=Observations)
    schema: BodySchema = field(default_factory=BodySchema)
    likelihood: Likelihood = field(default_factory=Likelihood)
    # The memory as learned so far (None: the one the task started with).
    memory: AssociativeMemory | None = None


def felt_at(contact: ContactEstimate, radius_m: float, push) -> np.ndarray:
    """Where the target is when the tool felt it at contact.chosen_W: one
    radius beyond the touch along the push it was given."""
    return np.asarray(contact.chosen_W) + (
        radius_m * np.asarray(push) / np.linalg.norm(push))


def released_at(contact: ContactEstimate, pull: Motion,
                radius_m: float) -> np.ndarray | None:
    """Where the target is at the end of `pull`: where the tool still
    presses on it, or where it slipped off the face during the pull (it
    lies about where the tool last felt it); None if the pull never felt
    it."""
    if contact.in_contact and contact.chosen_W is not None and (
            np.linalg.norm(contact.force_W) > 0):
        return felt_at(contact, radius_m, contact.force_W)
    if (contact.chosen_W is not None and contact.onset_s is not None
            and contact.onset_s >= pull.trajectory.start_time()
            and np.linalg.norm(contact.impulse_W) > 0):
        return felt_at(contact, radius_m, contact.impulse_W)
    return None


def _new_contact(status: PlannerStatus, contact: ContactEstimate) -> bool:
    return contact.contact_count > status.contacts_seen or (
        contact.in_contact)


def _felt_in_last_pull(status: PlannerStatus) -> bool:
    motion = status.motion
    return (motion is not None and motion.kind == MotionKind.CHECK
            and status.released_W is not None)


def _settled(status: PlannerStatus) -> bool:
    """Whether the camera's view may show the target apart from the
    tool (not just after a retreat or a release)."""
    return status.motion is None or status.motion.kind not in _UNSETTLED


# The rules, in the order they are tried.


def end_at_time_bound(planning: Planning, status, inputs, t, q) -> bool:
    """The task ends not found time_bound_margin_s before the episode's
    time bound, so the episode always closes with an outcome."""
    if t < planning.setup.time_limit_s - planning.config.time_bound_margin_s:
        return False
    finish(status, t, "not_found", "time bound", q)
    return True


def stop_on_contact(planning: Planning, status, inputs, t, q) -> bool:
    """A new contact stops a motion that stops on contact: back off, and
    remember where on the tool a swing-in was stopped and (on the way in
    behind the target, where a touch barely moves it) where the target
    was felt."""
    motion, contact = status.motion, inputs.contact
    if not (motion is not None and motion.stop_on_contact
            and _new_contact(status, contact) and t < motion.end_s):
        return False
    say(status, t, f"contact during {motion.kind.value}: stop and back off")
    if motion.kind in (MotionKind.SWING_IN, MotionKind.APPROACH) and (
            status.face is not None):
        status.swing_in_misses.append(tuple(status.face.target_G))
    motions.start_retreat(planning, status, motion, contact, t, q)
    # The contact under way completes later and raises the count.
    status.contacts_seen = contact.contact_count + int(contact.in_contact)
    status.touched_W = None
    push = (contact.force_W if np.linalg.norm(contact.force_W) > 0
            else contact.impulse_W)
    if (motion.kind in (MotionKind.SWING_IN, MotionKind.APPROACH)
            and contact.chosen_W is not None
            and np.linalg.norm(push) > 0):
        status.touched_W = felt_at(contact, planning.setup.target_radius_m,
                                   push)
    return True


def wait_for_motion(planning: Planning, status, inputs, t, q) -> bool:
    """Nothing to decide while a motion runs."""
    return status.motion is not None and t < status.motion.end_s


def count_contacts(planning: Planning, status, inputs, t, q) -> bool:
    """The motion is over: the contacts so far are seen."""
    status.contacts_seen = max(status.contacts_seen,
                               inputs.contact.contact_count)
    return False


def start_queued_motion(planning: Planning, status, inputs, t, q) -> bool:
    """The next queued motion starts now."""
    if not status.queue:
        return False
    following = status.queue.pop(0)
    status.motion = Motion(following.kind,
                           shifted(following.trajectory, t),
                           following.stop_on_contact)
    if following.kind in (MotionKind.SWEEP, MotionKind.PULL):
        say(status, t, f"{following.kind.value} starts")
    if following.kind == MotionKind.PULL:
        status.swing_in_misses = []  # the target moves from here
    return True


def release_after_pull(planning: Planning, status, inputs, t, q) -> bool:
    """After a pull, let go of the target (back off against the pull) so
    the camera sees it apart from the tool, then look."""
    motion = status.motion
    if motion is None or motion.kind != MotionKind.PULL:
        return False
    status.released_W = released_at(inputs.contact, motion,
                                    planning.setup.target_radius_m)
    release = None
    if status.pull_direction_W is not None:
        polygon = (None if status.face is None
                   else tool_polygon(inputs.schema))
        release = motions.release_move(planning, status, t, q, polygon)
    if release is None:
        release = hold(q, t, SHORT_HOLD_S)
    status.motion = Motion(MotionKind.RELEASE, release)
    status.queue = [Motion(MotionKind.CHECK, hold(
        release.value(release.end_time())[:, 0], 0.0, motions.CHECK_S))]
    return True


def look_again_on_lost_frame(planning: Planning, status, inputs, t,
                             q) -> bool:
    """The frame a check looks at was lost: look at the next one."""
    motion = status.motion
    if not (motion is not None and motion.kind == MotionKind.CHECK
            and inputs.observations.frame_dropped):
        return False
    status.motion = Motion(MotionKind.CHECK, hold(q, t, SHORT_HOLD_S))
    return True


def retrieved_when_seen(planning: Planning, status, inputs, t, q) -> bool:
    """After any action, and before the first: a target in plain view,
    wholly clear of the screen and within the bare hand's reach, is
    retrieved."""
    if not _settled(status):
        return False
    seen = target_seen(planning.setup, inputs.observations, inputs.schema)
    # Partly under the screen, the camera sees only the part outside it
    # (its centre lies outward of the target's): not yet out.
    if seen is None or not out_from_under(planning.setup, seen):
        return False
    finish(status, t, "retrieved",
           f"target seen at {np.round(seen, 3).tolist()}", q)
    return True


def end_when_budget_spent(planning: Planning, status, inputs, t,
                          q) -> bool:
    if status.actions < planning.config.max_actions:
        return False
    finish(status, t, "not_found", "action budget spent", q)
    return True


COMMON_RULES = (end_at_time_bound, feel_strike, stop_on_contact,
                wait_for_motion,
                count_contacts, start_queued_motion, release_after_pull,
                look_again_on_lost_frame, retrieved_when_seen,
                end_when_budget_spent)


def retrieve_seen_beyond_reach(planning: Planning, status, inputs, t,
                               q) -> bool:
    """A drag (or a pull that lost it) may leave the target in view but
    beyond the bare hand, or at the screen's edge, partly under it: the
    camera says where to go next."""
    if not _settled(status):
        return False
    seen = target_seen(planning.setup, inputs.observations, inputs.schema,
                       max_radius_m=math.inf)
    if seen is None:
        return False
    say(status, t, f"target seen at {np.round(seen, 3).tolist()}, beyond "
        "the bare hand's reach or not yet clear of the screen")
    return plan_adaptive_retrieval(planning, status, t, q, None,
                                   tool_polygon(inputs.schema), seen, inputs)


def not_found_without_mass(planning: Planning, status, inputs, t,
                           q) -> bool:
    """The target was hidden under the screen: what counts is the mass
    there (and where it may have been pushed) within the tool's pull
    reach, unless the tool has just felt it (on the way in, or in the last
    pull). A target the last pull let go of out from under the screen,
    where the likelihood says nothing, is looked for first."""
    likelihood = inputs.likelihood
    if not (likelihood.probability.size and status.touched_W is None
            and not _felt_in_last_pull(status)):
        return False
    polygon = tool_polygon(inputs.schema)
    mass = searchable_mass(planning, likelihood, polygon)
    if not mass < planning.config.not_found_mass:
        return False
    released = status.released_W
    if released is not None and not under_screen(planning.setup, released):
        # The camera has not seen it yet (the arm may hide it): look.
        status.released_W = None
        if motions.plan_look(planning, status, t, q, polygon, released):
            return True
    if swap_if_better(planning, status, t, q, polygon, likelihood):
        return True
    finish(status, t, "not_found",
           f"mass within reach {mass:.3f} (where a face of the tool can "
           f"pull the target in: r ≤ {pull_reach(planning, polygon):.3f} m)",
           q)
    return True


def _where_felt(planning: Planning, likelihood: Likelihood, touched):
    """Where a touch puts the target: at the likelihood's peak if it is
    concentrated near the touch (it holds the touch and the push the
    touch gave the target: a slow swing-in can still shove it several
    cm), else where the tool felt it."""
    peak = (weighted_peak(likelihood, planning.config.peak_radius_m)
            if concentrated(planning, likelihood) else None)
    if peak is not None and np.linalg.norm(peak - touched) < (
            _PEAK_HOLDS_TOUCH_M):
        return peak
    return touched


def retrieve_where_felt(planning: Planning, status, inputs, t, q) -> bool:
    """The tool felt the target (on the way in behind it, or at the end of
    the last pull): retrieve it from there. Let go in the open within the
    bare hand's reach, where the arm over it hides it from the camera, it
    is looked for first; near enough the base, looked for if no retrieval
    plans."""
    setup = planning.setup
    felt_in_last_pull = _felt_in_last_pull(status)
    touched, status.touched_W = status.touched_W, None
    if touched is None and status.motion is not None and (
            status.motion.kind == MotionKind.CHECK):
        touched = status.released_W
    if touched is None:
        return False
    touched = _where_felt(planning, inputs.likelihood, touched)
    say(status, t, f"felt the target at {np.round(touched, 3).tolist()}")
    polygon = tool_polygon(inputs.schema)
    if (felt_in_last_pull and out_from_under(setup, touched)
            and np.linalg.norm(touched) <= setup.bare_reach_m):
        status.released_W = None
        if motions.plan_look(planning, status, t, q, polygon, touched):
            return True
    if plan_adaptive_retrieval(planning, status, t, q, None, polygon,
                               touched, inputs):
        return True
    return bool(np.linalg.norm(touched) <= (
        planning.config.retrieved_radius_m + _LOOK_BEYOND_RETRIEVED_M)
        and motions.plan_look(planning, status, t, q, polygon, touched))


def retrieve_at_peak(planning: Planning, status, inputs, t, q) -> bool:
    """A concentrated likelihood (after a contact): retrieve the target
    from the mean of the mass about its peak."""
    likelihood = inputs.likelihood
    if not concentrated(planning, likelihood):
        return False
    return plan_adaptive_retrieval(
        planning, status, t, q, likelihood, tool_polygon(inputs.schema),
        weighted_peak(likelihood, planning.config.peak_radius_m), inputs)


def sweep(planning: Planning, status, inputs, t, q) -> bool:
    """Otherwise: the innate sweep over the likeliest band."""
    motions.plan_sweep(planning, status, t, q, inputs.likelihood,
                       tool_polygon(inputs.schema))
    return True


LOCALIZED_RULES = (retrieve_seen_beyond_reach, not_found_without_mass,
                   retrieve_where_felt, retrieve_at_peak, sweep)


def task_rules(planning: Planning) -> tuple:
    """The rules of the task the planner runs: with the localisation, or
    the baseline (the innate strategy alone)."""
    return COMMON_RULES + (LOCALIZED_RULES if planning.setup.use_localization
                           else BASELINE_RULES)


def step_task(planning: Planning, status: PlannerStatus, inputs, t,
              q) -> None:
    """One step of the search and retrieve phases: the first rule that
    acts decides it."""
    for rule in task_rules(planning):
        if rule(planning, status, inputs, t, q):
            return
