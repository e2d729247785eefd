"""The record's action_log: the planner's ActionRecords joined with the
memory's Experiences, on hand-made ones, the expected entries written out
by hand."""

import json

import numpy as np

from tbas_drake.action.planner.status import ActionKind, ActionRecord
from tbas_drake.core.messages import Experience
from tbas_drake.experiments.action_record import (
    action_index,
    action_log_record,
)

FACE = ((0.26, 0.064), (0.26, 0.028))
STRIKE_FACE = ((0.3, -0.1), (0.3, 0.1))
ACTIONS = [
    ActionRecord(ActionKind.SWEEP, 5.6, 10.2, hand_radius_m=0.65),
    ActionRecord(ActionKind.RETRIEVE, 10.2, 17.95, face_G=FACE),
    ActionRecord(ActionKind.LOOK, 17.95, 19.5),
    ActionRecord(ActionKind.STRIKE, 19.5, None, face_G=STRIKE_FACE,
                 expected={"gain_m": np.float64(0.05),
                           "target_W": np.array([0.1, 0.7])}),
]


def _blow(onset, impulse, predicted, sigma, observed=None):
    return Experience(
        t_onset_s=onset, t_release_s=onset + 0.05,
        start_W=np.array([0.05, 0.78]), impulse_W=np.array(impulse),
        torque_impulse_Nms=0.001, predicted_displacement_m=predicted,
        predicted_sigma_m=sigma, observed_displacement_m=observed,
        observed_t_s=None if observed is None else onset + 1.0)


EXPERIENCES = [
    _blow(3.0, [0.1, 0.0], 0.02, 0.01),  # in the swing: in no action
    _blow(9.35, [0.03, 0.04], 0.01, 0.004, observed=0.012),
    # Float noise below the millisecond: on the sweep's end, the start of
    # the retrieve, so the retrieve's.
    _blow(10.2 - 3e-10, [0.0, -0.3], 0.05, 0.02, observed=0.06),
    _blow(14.32, [0.6, 0.8], 0.2, 0.05),
    _blow(21.0, [-0.5, 1.2], 0.15, float("nan")),  # the running strike's
]


def _entry(kind, start, end, *, face=None, radius=None, expected=None,
           contacts=0, onset=None, impulse=None, predicted=None, sigma=None,
           observed=None):
    return {"kind": kind, "t_start_s": start, "t_end_s": end,
            "face_G": face, "hand_radius_m": radius, "expected": expected,
            "contacts": contacts, "t_onset_s": onset, "impulse_Ns": impulse,
            "predicted_displacement_m": predicted,
            "predicted_sigma_m": sigma, "observed_displacement_m": observed}


def test_each_blow_joins_the_action_that_holds_its_onset():
    face = [[0.26, 0.064], [0.26, 0.028]]
    expected = [
        # |(0.03, 0.04)| = 0.05 N s.
        _entry("sweep", 5.6, 10.2, radius=0.65, contacts=1, onset=9.35,
               impulse=0.05, predicted=0.01, sigma=0.004, observed=0.012),
        # Two blows: the first's figures (|(0, -0.3)| = 0.3), both counted.
        _entry("retrieve", 10.2, 17.95, face=face, contacts=2, onset=10.2,
               impulse=0.3, predicted=0.05, sigma=0.02, observed=0.06),
        _entry("look", 17.95, 19.5),
        # Still running at the end: it holds every later onset. |(-0.5,
        # 1.2)| = 1.3; a NaN σ is null; never observed: null.
        _entry("strike", 19.5, None, face=[[0.3, -0.1], [0.3, 0.1]],
               expected={"gain_m": 0.05, "target_W": [0.1, 0.7]},
               contacts=1, onset=21.0, impulse=1.3, predicted=0.15),
    ]
    log = action_log_record(ACTIONS, EXPERIENCES)
    assert len(log) == len(expected)
    for entry, want in zip(log, expected):
        assert entry.keys() == want.keys()
        for key, value in want.items():
            if isinstance(value, float):
                assert abs(entry[key] - value) < 1e-12, (entry["kind"], key)
            else:
                assert entry[key] == value, (entry["kind"], key)
    # Plain JSON: no NaN, no numpy.
    assert json.loads(json.dumps(log, allow_nan=False)) == log


def test_boundaries_belong_to_the_action_that_starts_there():
    assert action_index(5.599, ACTIONS) is None  # before the first
    assert action_index(5.6, ACTIONS) == 0
    assert action_index(10.1994, ACTIONS) == 0  # 10.199 to the ms
    assert action_index(10.1996, ACTIONS) == 1  # 10.2 to the ms
    assert action_index(19.5, ACTIONS) == 3
    closed = ACTIONS[:2]  # the last action ended at 17.95
    assert action_index(17.95, closed) == 1
    assert action_index(40.0, closed) == 1


def test_without_a_memory_the_contact_fields_are_null():
    log = action_log_record(ACTIONS[:2], None)
    assert log == [
        _entry("sweep", 5.6, 10.2, radius=0.65, contacts=None),
        _entry("retrieve", 10.2, 17.95,
               face=[[0.26, 0.064], [0.26, 0.028]], contacts=None),
    ]
    assert action_log_record([], EXPERIENCES) == []


def test_the_same_input_gives_the_same_record_whatever_the_memorys_order():
    shuffled = [EXPERIENCES[i] for i in (3, 0, 4, 2, 1)]
    assert (json.dumps(action_log_record(ACTIONS, shuffled))
            == json.dumps(action_log_record(ACTIONS, EXPERIENCES)))
