"""Scoring felt contacts against ground truth: the robot's located
contacts against Drake's point contacts between the tool and the target,
and the tool–target contacts that none felt."""

import numpy as np

# Drake's tool–target contact, sampled at the monitor's contact rate,
# chatters during a pull (the target bounces on the face): samples less
# than this apart are one contact.
CONTACT_JOIN_S = 0.1
# A tool–target contact the robot should have felt: at least this impulse
# (Σ |f| Δt over its samples; 1 N for 10 ms).
MIN_CONTACT_IMPULSE_NS = 0.01
# A felt contact and a Drake contact this close in time are the same
# event (the wrist sensor's window and the solver's onset delay).
CONTACT_TIME_TOLERANCE_S = 0.05
# Sample times are keyed to the microsecond: the point contacts of one
# sample meet under one key whatever the float noise of their times.
TIME_KEY_DECIMALS = 6
# Two times this close are the same (rounding).
TIME_SLACK_S = 1e-9


def _time_key(t) -> float:
    return round(float(t), TIME_KEY_DECIMALS)


def tool_target_events(target_contacts, *, period_s: float,
                       join_s: float = CONTACT_JOIN_S,
                       min_impulse_Ns: float = MIN_CONTACT_IMPULSE_NS):
    """The tool–target contacts that count, from Drake's point contacts
    between the tool and the target [(t, point in W, |force|), ...]
    sampled every `period_s`: samples less than `join_s` apart form one
    event, kept when its impulse (the sum of |force| × period_s over its
    samples) is at least `min_impulse_Ns`. Returns [(start_s, end_s,
    impulse_Ns)]."""
    force_at = {}
    for t, _point, force in target_contacts:
        key = _time_key(t)
        force_at[key] = force_at.get(key, 0.0) + float(force)
    events = []
    for t in sorted(force_at):
        if events and t - events[-1][1] < join_s:
            events[-1][1] = t
            events[-1][2] += force_at[t] * period_s
        else:
            events.append([t, t, force_at[t] * period_s])
    return [(a, b, j) for a, b, j in events if j >= min_impulse_Ns]


def _felt_contacts(contact_estimates):
    """The times of every felt tool contact, and the located ones by
    contact_count: [(t, estimate in W)] each."""
    felt_times = []
    by_contact = {}
    for t, estimate in contact_estimates:
        if estimate.on_arm:
            continue
        felt_times.append(float(t))
        if estimate.chosen_W is not None:
            by_contact.setdefault(estimate.contact_count, []).append(
                (float(t), np.asarray(estimate.chosen_W, float)[:2]))
    return felt_times, by_contact


def _contact_entry(samples, truth_times, points_at,
                   tolerance_s: float) -> dict:
    """One felt contact's entry in the record's `contacts`: scored at its
    sample nearest to a tool–target contact sample (the middle one of
    ties), or a false contact with none within `tolerance_s`."""
    gaps = []
    for t, _ in samples:
        if len(truth_times):
            i = int(np.argmin(np.abs(truth_times - t)))
            gaps.append((abs(truth_times[i] - t), truth_times[i]))
        else:
            gaps.append((np.inf, None))
    best = min(g for g, _ in gaps)
    if best > tolerance_s + TIME_SLACK_S:
        t, chosen = samples[len(samples) // 2]
        return {"t_s": t, "estimate_W": chosen.tolist(),
                "truth_W": None, "error_m": None,
                "false_contact": True}
    ties = [k for k, (g, _) in enumerate(gaps) if g <= best + TIME_SLACK_S]
    k = ties[len(ties) // 2]
    t, chosen = samples[k]
    candidates = points_at[gaps[k][1]]
    truth = min(candidates, key=lambda p: float(np.linalg.norm(
        p - chosen)))
    return {"t_s": t, "estimate_W": chosen.tolist(),
            "truth_W": truth.tolist(),
            "error_m": float(np.linalg.norm(truth - chosen)),
            "false_contact": False}


def _missed_contacts(events, felt_times, tolerance_s: float) -> int:
    """The tool–target events with no felt sample within `tolerance_s`."""
    felt = np.array(sorted(felt_times))
    missed = 0
    for start, end, _ in events:
        lo = np.searchsorted(felt, start - tolerance_s - TIME_SLACK_S)
        if lo >= len(felt) or felt[lo] > end + tolerance_s + TIME_SLACK_S:
            missed += 1
    return missed


def score_contacts(contact_estimates, target_contacts, *, period_s: float,
                   tolerance_s: float = CONTACT_TIME_TOLERANCE_S):
    """The record's `contacts` and `contact_scoring`, scored against
    Drake's contacts between the tool and the target only.

    `contact_estimates` are the robot's (t, ContactEstimate) while it felt
    something (at the contact solver's rate), `target_contacts` Drake's
    tool–target point contacts (t, point in W, |force|) sampled every
    `period_s` (the monitor samples them at every plant step: a strike of
    1-2 ms falls between the solver's 10 ms samples).

    A felt contact (one contact_count of the solver, felt through the tool
    and located) is scored at its sample nearest in time to a tool–target
    contact sample (the middle one of ties), against the nearest
    tool–target contact point of that sample: its entry has truth_W and
    error_m. With no tool–target contact within `tolerance_s` of any of
    its samples it is a false contact (truth_W and error_m null,
    false_contact true): the robot felt the target where it was not (or
    felt the table, the distractor, its own motion). A missed contact is a
    tool–target event (tool_target_events: joined, at least
    MIN_CONTACT_IMPULSE_NS) with no sample of a felt tool contact, located
    or not, within `tolerance_s` of it.

    contact_scoring: felt (located felt contacts), scored, false_contacts,
    target_contacts (tool–target events that count), missed_contacts."""
    points_at = {}
    for t, point, _force in target_contacts:
        points_at.setdefault(_time_key(t), []).append(
            np.asarray(point, float)[:2])
    truth_times = np.array(sorted(points_at))
    felt_times, by_contact = _felt_contacts(contact_estimates)
    entries = [_contact_entry(samples, truth_times, points_at, tolerance_s)
               for _, samples in sorted(by_contact.items())]
    events = tool_target_events(target_contacts, period_s=period_s)
    missed = _missed_contacts(events, felt_times, tolerance_s)
    scored = sum(not e["false_contact"] for e in entries)
    return entries, {
        "felt": len(entries),
        "scored": scored,
        "false_contacts": len(entries) - scored,
        "target_contacts": len(events),
        "missed_contacts": missed,
    }
