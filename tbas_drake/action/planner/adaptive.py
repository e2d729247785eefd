"""The adaptive retrieval: at each decision the planner weighs a strike
against a pull (or a drag) by what each is expected to do
(strike_expectation.choose_action) and starts the one it chose. No rule names a
tool: a heavy tool's strikes reach farther for the same speed, a tool
whose faces hold the target pulls it; what is chosen follows from the
assimilated shape and mass and from the memory's recall."""

import statistics

import numpy as np

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.timing import hold, time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import mass_near
from tbas_drake.action.planner.motions import CHECK_S, release_duration_s
from tbas_drake.action.planner.retrieval import (
    find_retrieval,
    plan_retrieval,
    start_retrieval,
)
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
)
from tbas_drake.action.planner.strike_choice import (
    StrikePlan,
    plan_strike_retrieval,
)
from tbas_drake.action.planner.strike_expectation import (
    ActionOption,
    choose_action,
)
from tbas_drake.action.planner.strikes import target_mass_from_strike
from tbas_drake.core.messages import ContactEstimate

# Figures in the record are rounded to these decimals.
_DECIMALS = 4


def target_mass_kg(planning: Planning, status: PlannerStatus) -> float:
    """The mass the robot expects of the target: the median of what its
    felt strikes implied, or the prior before any."""
    if status.strike_masses_kg:
        return float(statistics.median(status.strike_masses_kg))
    return planning.config.strike_target_mass_prior_kg


def _pull_option(planning: Planning, likelihood, plan) -> ActionOption:
    """A retrieval holds the target if it lies within the capture radius
    of where the face is aimed; a drag only brings it nearer (0)."""
    probability = 0.0
    if plan.kind == ActionKind.RETRIEVE:
        probability = 1.0 if likelihood is None else mass_near(
            likelihood, plan.target, planning.config.pull_capture_radius_m)
    return ActionOption(plan.kind.value, float(probability),
                        plan.duration_s(planning)
                        + release_duration_s(planning) + CHECK_S)


def _expected(chosen: ActionOption, options, strike: StrikePlan | None):
    """What the record keeps of a choice: every option's figures, and the
    strike's impulse and recall when a strike was chosen."""
    expected = {
        "probability": round(chosen.probability, _DECIMALS),
        "duration_s": round(chosen.duration_s, _DECIMALS),
        "strikes": chosen.strikes,
        "options": [{"kind": o.kind,
                     "probability": round(o.probability, _DECIMALS),
                     "duration_s": round(o.duration_s, _DECIMALS),
                     "strikes": o.strikes}
                    for o in options],
    }
    if strike is not None and chosen is strike.option:
        expected.update(
            impulse_Ns=round(strike.impulse_Ns, _DECIMALS),
            contact_speed_m_s=round(strike.contact_speed_m_s, _DECIMALS),
            effective_mass_kg=round(strike.effective_mass_kg, _DECIMALS),
            predicted_displacement_m=round(strike.prediction.mean_m,
                                           _DECIMALS),
            predicted_sigma_m=round(strike.prediction.sigma_m, _DECIMALS))
    return expected


def plan_adaptive_retrieval(planning: Planning, status: PlannerStatus, t, q,
                            likelihood, polygon, target, inputs) -> bool:
    """A strike or a pull at the likely target, whichever is likelier to
    bring it out per second, weighed over the likelihood map and the
    memory as learned so far in `inputs` (task_rules.TaskInputs);
    `likelihood` is what the pull keeps its margin by (None: the default
    margin, as plan_retrieval). With the "drag" strategy, or no memory,
    or no map, the pull alone."""
    belief, schema = inputs.likelihood, inputs.schema
    memory = inputs.memory or planning.setup.memory
    if (planning.config.strategy == "drag" or memory is None
            or belief is None or not belief.probability.size):
        return plan_retrieval(planning, status, t, q, likelihood, polygon,
                              target)
    pull = find_retrieval(planning, status, t, q, likelihood, polygon,
                          target)
    strike = plan_strike_retrieval(
        planning, q, belief, polygon, target, schema, memory,
        target_mass_kg(planning, status))
    options = []
    if pull is not None:
        options.append(_pull_option(planning, belief, pull))
    if strike is not None:
        options.append(strike.option)
    chosen = choose_action(options, planning.config.min_success_probability)
    say(status, t, "options: " + "; ".join(
        f"{o.kind} p {o.probability:.2f} in {o.duration_s:.1f} s"
        + (f" ({o.strikes} strikes)" if o.strikes > 1 else "")
        for o in options) + (f": {chosen.kind}" if chosen is not None
                             else ""))
    if strike is not None and chosen is strike.option:
        start_strike(planning, status, t, polygon, strike,
                     _expected(chosen, options, strike))
        return True
    if pull is None:
        return False
    start_retrieval(planning, status, t, pull, _expected(
        options[0], options, strike))
    return True


def start_strike(planning: Planning, status: PlannerStatus, t, polygon,
                 strike: StrikePlan, expected: dict):
    """The path to the strike's start, the strike, a back-off, the settle
    and the look."""
    push, back = strike.push, strike.back_off
    end_q = push.value(push.end_time())[:, 0]
    status.motion = Motion(MotionKind.APPROACH, time_parameterize(
        strike.path, start_time_s=t), stop_on_contact=True)
    status.queue = [Motion(MotionKind.STRIKE, push)]
    back_q = end_q
    if back is not None:
        status.queue.append(Motion(MotionKind.RELEASE, back))
        back_q = back.value(back.end_time())[:, 0]
    status.queue.append(Motion(MotionKind.SETTLE, hold(
        back_q, 0.0, planning.config.strike_settle_s)))
    status.queue.append(Motion(MotionKind.CHECK, hold(back_q, 0.0, CHECK_S)))
    status.strike = (strike, status.contacts_seen)
    status.target_estimate_W = None
    status.pull_direction_W = None
    status.released_W = None
    status.face = None
    status.actions += 1
    status.retrieve_attempts += 1
    status.lane_sweeps = {}
    log_action(status, t, ActionRecord(
        ActionKind.STRIKE, round(t, 3),
        face_G=geometry.face_points_G(polygon, strike.face),
        expected=expected))
    if status.phase != Phase.RETRIEVE:
        enter(status, t, Phase.RETRIEVE)
    say(status, t, f"action {status.actions}: strike toward "
        f"{np.round(strike.direction_W, 2).tolist()} at "
        f"{strike.contact_speed_m_s:.2f} m/s for "
        f"{strike.impulse_Ns:.3f} N·s (effective mass "
        f"{strike.effective_mass_kg:.2f} kg): the memory expects "
        f"{strike.prediction.mean_m:.3f} ± {strike.prediction.sigma_m:.3f} m,"
        f" out with p {strike.option.probability:.2f}"
        + (f" after {strike.option.strikes} strikes"
           if strike.option.strikes > 1 else ""))


def feel_strike(planning: Planning, status: PlannerStatus, inputs, t,
                q) -> bool:
    """Once a strike has settled: the impulse the tool felt says what the
    target weighs (for the next strike's speed), when the strike was felt
    as one contact of the tool (the solver keeps only the last contact's
    impulse: a blow felt as several has no single impulse). Never acts."""
    motion = status.motion
    if status.strike is None or motion is None or (
            motion.kind != MotionKind.SETTLE):
        return False
    (strike, contacts_before), status.strike = status.strike, None
    contact: ContactEstimate = inputs.contact
    felt = contact.contact_count - contacts_before
    impulse = float(np.linalg.norm(contact.impulse_W))
    if felt == 0:
        say(status, t, "the strike felt no contact: the target is not "
            "where it was aimed")
        return False
    if felt != 1 or contact.on_arm:
        # on_arm is the last contact's: the strike's only when it felt one.
        say(status, t, f"the strike was felt as {felt} contacts"
            f"{' on the arm' if contact.on_arm else ''}: its impulse "
            "says nothing of the target's mass")
        return False
    mass = target_mass_from_strike(impulse, strike.contact_speed_m_s,
                                   strike.effective_mass_kg)
    if mass is not None:
        status.strike_masses_kg.append(mass)
    say(status, t, f"strike felt {impulse:.3f} N·s (planned "
        f"{strike.impulse_Ns:.3f}): the target weighs about "
        f"{target_mass_kg(planning, status):.2f} kg")
    return False
