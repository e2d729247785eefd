"""What the robot did, from the records' `action_log`: the action mix
(how many actions of each kind, and their share of all actions), and the
time from the first felt contact to the retrieval, per group of records.

First contact: the earliest of the action log's first onsets
(`t_onset_s`, the memory's) and the record's `contacts` (`t_s`, the
contact solver's located contacts, false ones included). Retrieval: the
planner's "outcome retrieved" event (the record's `sim_time_s` where the
events are missing). Only retrieved episodes count; those with no felt
contact are counted apart (`without_contact`)."""

from tbas_drake.experiments.evaluation.intervals import bootstrap_median
from tbas_drake.experiments.evaluation.numbers import (
    is_finite_number,
    median_of,
)

# planner.status.ActionKind's values, in the tables' order (not imported:
# the evaluation's parent process stays free of pydrake).
ACTION_KINDS = ("sweep", "strike", "retrieve", "drag", "look")
RETRIEVED = "retrieved"
RETRIEVED_EVENT = "outcome retrieved"


def action_log_of(record: dict) -> list[dict] | None:
    """The record's action log, or None where it has none (an error
    record, a record from before the log)."""
    log = record.get("action_log")
    return log if isinstance(log, list) else None


def action_counts(record: dict) -> dict | None:
    """Actions per kind (every kind of ACTION_KINDS, 0 when absent, and
    any other kind logged), or None without an action log."""
    log = action_log_of(record)
    if log is None:
        return None
    counts = dict.fromkeys(ACTION_KINDS, 0)
    for entry in log:
        kind = str(entry.get("kind")) if isinstance(entry, dict) else "?"
        counts[kind] = counts.get(kind, 0) + 1
    return counts


def first_contact_s(record: dict) -> float | None:
    """When the episode's first felt contact began (module docstring), or
    None without one."""
    times = [entry.get("t_onset_s") for entry in action_log_of(record) or []
             if isinstance(entry, dict)]
    times += [contact.get("t_s") for contact in record.get("contacts") or []
              if isinstance(contact, dict)]
    times = [float(t) for t in times if is_finite_number(t)]
    return min(times) if times else None


def retrieval_time_s(record: dict) -> float | None:
    """When a retrieved episode's planner saw the target out (None for
    any other outcome)."""
    if record.get("outcome") != RETRIEVED:
        return None
    for event in record.get("events") or []:
        if str(event.get("event", "")).startswith(RETRIEVED_EVENT):
            return float(event["t_s"])
    sim = record.get("sim_time_s")
    return float(sim) if is_finite_number(sim) else None


def contact_to_retrieval_s(record: dict) -> float | None:
    """A retrieved episode's time from the first felt contact to the
    retrieval; None if not retrieved or never felt."""
    retrieved, first = retrieval_time_s(record), first_contact_s(record)
    if retrieved is None or first is None:
        return None
    return retrieved - first


def action_mix(records: list[dict]) -> dict:
    """The records' actions per kind summed (`counts`), each kind's share
    of all of them (`shares`; None without actions), the total
    (`actions`) and the records that had an action log (`episodes`)."""
    counts = dict.fromkeys(ACTION_KINDS, 0)
    logged = 0
    for record in records:
        per_kind = action_counts(record)
        if per_kind is None:
            continue
        logged += 1
        for kind, n in per_kind.items():
            counts[kind] = counts.get(kind, 0) + n
    total = sum(counts.values())
    return {
        "episodes": logged,
        "actions": total,
        "counts": counts,
        "shares": {kind: (n / total if total else None)
                   for kind, n in counts.items()},
    }


def contact_to_retrieval(records: list[dict]) -> dict:
    """Over the retrieved records: the median (and its seeded bootstrap
    95 % interval, `median_interval_95`), least and greatest time from the
    first felt contact to the retrieval, the retrieved episodes that count
    (`episodes`) and those without a felt contact (`without_contact`)."""
    retrieved = [r for r in records if retrieval_time_s(r) is not None]
    times = [contact_to_retrieval_s(r) for r in retrieved]
    felt = [t for t in times if t is not None]
    median = bootstrap_median(felt)
    return {
        "median_s": median_of(felt),
        "median_interval_95": None if median is None else list(median[1:]),
        "min_s": min(felt) if felt else None,
        "max_s": max(felt) if felt else None,
        "episodes": len(felt),
        "without_contact": len(times) - len(felt),
    }
