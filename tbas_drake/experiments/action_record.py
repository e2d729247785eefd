"""The record's `action_log`: one entry per action of the planner's log
(ActionRecords), joined with the blows the visual-haptic memory felt
(core.messages.Experience).

The join: an experience belongs to the action whose interval holds its
onset, [t_start_s, t_end_s) (an onset on the boundary of two actions
belongs to the one that starts there; the last action, or one still
running at the episode's end, holds every later onset). Times are compared
to the millisecond, the action log's own resolution. An action that holds
several experiences gives the first one's figures (the earliest onset) and
counts them all in `contacts`. An experience in no action's interval (one
before the first action: a touch during the swing) is in no entry.

Each entry: `kind`, `t_start_s`, `t_end_s` (null while it ran at the
end), `face_G` (the face's two ends in G; null for a sweep or a look),
`hand_radius_m` (a sweep's), `expected` (what the planner's choice
expected of it), `contacts` (the blows it holds), and the first blow's
`t_onset_s` (to the millisecond), `impulse_Ns` (|impulse_W|),
`predicted_displacement_m`, `predicted_sigma_m` and
`observed_displacement_m` (null until the robot located the target
again). With no blow the contact figures are null and
`contacts` 0; without a memory that reports its experiences (the
baseline, `identify`, `learn`, a replaced memory module) `contacts` is
null too. A number that is not finite is null."""

import dataclasses
import math

import numpy as np

# The action log's times are rounded to the millisecond (planner.status).
TIME_DECIMALS = 3

CONTACT_FIELDS = ("t_onset_s", "impulse_Ns", "predicted_displacement_m",
                  "predicted_sigma_m", "observed_displacement_m")


def _ms(t: float) -> float:
    return round(float(t), TIME_DECIMALS)


def _number(value) -> float | None:
    """A finite float, or None (null in JSON) for None, NaN or ±inf."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _plain(value):
    """`value` with numpy arrays and scalars made lists and numbers,
    dataclasses dicts and non-finite floats None, for JSON."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _number(value)
    return value


def action_index(t_onset_s: float, actions) -> int | None:
    """The index of the action that holds an onset at `t_onset_s` (the
    module docstring's rule), or None before the first action."""
    t = _ms(t_onset_s)
    held = None
    for i, action in enumerate(actions):
        if t < _ms(action.t_start_s):
            break
        if action.t_end_s is None or t < _ms(action.t_end_s) or (
                i == len(actions) - 1):
            held = i
    return held


def experiences_by_action(actions, experiences) -> list[list]:
    """Per action, the experiences it holds, earliest onset first (ties:
    the memory's order)."""
    held = [[] for _ in actions]
    for experience in sorted(experiences, key=lambda e: _ms(e.t_onset_s)):
        i = action_index(experience.t_onset_s, actions)
        if i is not None:
            held[i].append(experience)
    return held


def _contact_figures(felt: list | None) -> dict:
    if felt is None:
        return {"contacts": None, **{name: None for name in CONTACT_FIELDS}}
    figures = {"contacts": len(felt),
               **{name: None for name in CONTACT_FIELDS}}
    if felt:
        first = felt[0]
        figures.update(
            t_onset_s=_number(_ms(first.t_onset_s)),
            impulse_Ns=_number(np.linalg.norm(
                np.asarray(first.impulse_W, float))),
            predicted_displacement_m=_number(
                first.predicted_displacement_m),
            predicted_sigma_m=_number(first.predicted_sigma_m),
            observed_displacement_m=_number(first.observed_displacement_m))
    return figures


def action_entry(action, felt: list | None) -> dict:
    """One action's entry; `felt` its experiences (None: no memory)."""
    return {
        "kind": str(action.kind),
        "t_start_s": _number(action.t_start_s),
        "t_end_s": _number(action.t_end_s),
        "face_G": None if action.face_G is None else _plain(action.face_G),
        "hand_radius_m": _number(action.hand_radius_m),
        "expected": None if action.expected is None
        else _plain(action.expected),
        **_contact_figures(felt),
    }


def action_log_record(actions, experiences=None) -> list[dict]:
    """The record's `action_log` from the planner's ActionRecords and the
    memory's Experiences (None: no memory that reports them)."""
    actions = list(actions)
    if experiences is None:
        return [action_entry(action, None) for action in actions]
    held = experiences_by_action(actions, experiences)
    return [action_entry(action, felt)
            for action, felt in zip(actions, held)]
