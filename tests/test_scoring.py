"""Scoring against ground truth: felt contacts against Drake's tool–target
contacts (hand-made logs, counted by hand), and the evaluation's pull reach
against hand-computed geometry, without the planner's code."""

import math

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import Point, Polygon, box

from tbas_drake.action import retrieval_geometry
from tbas_drake.core.arm_model import ArmModel, ArmParameters
from tbas_drake.core.messages import ContactEstimate
from tbas_drake.experiments.scoring.contacts import (
    _contact_entry,
    _missed_contacts,
    score_contacts,
    tool_target_events,
)
from tbas_drake.experiments.scoring.outcome import tool_pull_reach_m
from tbas_drake.experiments.scoring.pull_reach import (
    _pose_grid,
    pull_reach_m,
    pull_search,
)
from tbas_drake.world.tools import load_tool

PERIOD_S = 0.01


def _times(start, end):
    return [round(t, 2) for t in np.arange(start, end + 1e-9, PERIOD_S)]


def _felt(times, count, chosen=None, on_arm=False):
    return [(t, ContactEstimate(
        time_s=t, in_contact=True, on_arm=on_arm, contact_count=count,
        chosen_W=None if chosen is None else np.array(chosen)))
        for t in times]


def test_events_join_chatter_and_need_an_impulse():
    # A pull that chatters (samples 30 ms apart) is one event; a lone
    # 0.5 N sample (5 mN·s) is below the 10 mN·s that counts.
    chatter = [(t, np.zeros(3), 2.0) for t in (1.00, 1.03, 1.06, 1.12)]
    graze = [(3.0, np.zeros(3), 0.5)]
    events = tool_target_events(chatter + graze, period_s=PERIOD_S)
    assert len(events) == 1
    start, end, impulse = events[0]
    assert (start, end) == (1.00, 1.12)
    assert impulse == pytest.approx(4 * 2.0 * PERIOD_S)


def test_felt_contacts_scored_false_and_missed_by_hand():
    point_a = np.array([0.10, 0.80, 0.03])
    target = (
        # A: 1.00–1.05 s, 2 N, two point pairs at each sample (the
        # nearest is the truth).
        [(t, point_a, 2.0) for t in _times(1.00, 1.05)]
        + [(t, point_a + [0.05, 0.0, 0.0], 2.0) for t in _times(1.00, 1.05)]
        # B: 3.00–3.02 s, 1 N (30 mN·s): nobody feels it through the tool.
        + [(t, np.array([0.0, 0.7, 0.03]), 1.0) for t in _times(3.00, 3.02)]
        # C: one 0.5 N sample, too small to count.
        + [(5.0, np.array([0.2, 0.7, 0.03]), 0.5)]
        # D: at 7.00 s; felt 40 ms later only (within the tolerance).
        + [(7.0, np.array([0.3, 0.6, 0.03]), 3.0)]
    )
    estimates = (
        _felt(_times(1.01, 1.08), 0, chosen=[0.11, 0.80])  # A, 1 cm off
        + _felt(_times(2.00, 2.05), 1, chosen=[0.0, 0.9])  # none there
        + _felt([3.01], 2, chosen=[0.0, 0.7], on_arm=True)  # the skin
        + _felt([5.0], 2)  # felt, not located: no entry
        + _felt([7.04, 7.05], 3, chosen=[0.3, 0.62])  # D, 2 cm off
    )
    entries, counts = score_contacts(estimates, target, period_s=PERIOD_S)
    assert counts == {"felt": 3, "scored": 2, "false_contacts": 1,
                      "target_contacts": 3, "missed_contacts": 1}
    a, false, d = entries
    # A's samples 1.01–1.05 coincide with Drake's: the middle one, 1.03.
    assert a["t_s"] == 1.03 and not a["false_contact"]
    assert a["truth_W"] == pytest.approx([0.10, 0.80])
    assert a["error_m"] == pytest.approx(0.01)
    assert false["false_contact"] and false["error_m"] is None
    assert false["truth_W"] is None and false["t_s"] == 2.03
    assert d["t_s"] == 7.04 and d["error_m"] == pytest.approx(0.02)


def test_a_contact_with_anything_but_the_target_is_false():
    # Only tool–target contacts are passed in: a felt contact while the
    # tool touched, say, the distractor has nothing to be scored against.
    entries, counts = score_contacts(
        _felt(_times(1.0, 1.1), 0, chosen=[0.0, 0.5]), [],
        period_s=PERIOD_S)
    assert counts["false_contacts"] == 1 and counts["scored"] == 0
    assert counts["target_contacts"] == counts["missed_contacts"] == 0
    assert entries[0]["error_m"] is None


ARM = ArmParameters()


def _reach(shape_G, radius=0.03, **kwargs):
    return pull_reach_m(shape_G, radius, link_lengths=ARM.link_lengths_m,
                        q_lower=ARM.position_lower_rad,
                        q_upper=ARM.position_upper_rad, **kwargs)


def test_pull_reach_of_the_t_by_hand():
    # The T pulls with its cross piece's near face (x = 0.26 m in G,
    # |y| <= 0.1 m): a target resting on it has its centre at
    # c_G = (0.23, y). Farthest with the first two links straight and the
    # hand turned so that (L3, 0) + c_G points away from the base:
    # L1 + L2 + hypot(L3 + 0.23, 0.1); from there a push along the face's
    # normal has an inward component and the arm can follow it.
    L1, L2, L3 = ARM.link_lengths_m
    by_hand = L1 + L2 + math.hypot(L3 + 0.23, 0.1)
    shape = load_tool("T").shape_G
    reach = _reach(shape)
    assert by_hand - 0.003 <= reach <= by_hand + 1e-9
    # The pose it found, placed by the robot model's own kinematics: the
    # target there touches the T's outline, on the cross piece's near face.
    found, (q2, q3), centre = pull_search(
        shape, 0.03, link_lengths=ARM.link_lengths_m,
        q_lower=ARM.position_lower_rad, q_upper=ARM.position_upper_rad)
    assert found == reach == pytest.approx(np.linalg.norm(centre))
    pose = ArmModel().hand_pose(np.array([0.0, q2, q3]))
    outline_W = affinity.translate(affinity.rotate(
        shape, pose[2], origin=(0, 0), use_radians=True), *pose[:2])
    assert outline_W.distance(Point(*centre)) == pytest.approx(0.03, abs=1e-9)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    centre_G = np.array([[c, s], [-s, c]]) @ (centre - pose[:2])
    assert centre_G[0] == pytest.approx(0.23, abs=1e-9)


def test_pull_reach_needs_a_face_that_fits_the_target():
    # A fork whose slot (2 cm) is narrower than the target (6 cm): its
    # inner faces cannot hold it, so the reach is that of the outer faces
    # only, the same as the fork's outline with the slot filled.
    fork = Polygon([(0, -0.04), (0.3, -0.04), (0.3, -0.01), (0.1, -0.01),
                    (0.1, 0.01), (0.3, 0.01), (0.3, 0.04), (0, 0.04)])
    filled = box(0, -0.04, 0.3, 0.04)
    assert _reach(fork) == pytest.approx(_reach(filled), abs=0.003)


def test_the_scoring_reach_is_not_the_planners(monkeypatch):
    def planner_reach(*args, **kwargs):
        raise AssertionError("the oracle called the planner's reach")

    monkeypatch.setattr(retrieval_geometry, "inward_reach_m", planner_reach)
    tool = load_tool("T")
    assert tool_pull_reach_m(tool) == pytest.approx(
        _reach(tool.shape_G))


# ------------------------------------------ the pieces, worked by hand


def test_a_target_event_is_missed_without_a_felt_sample_near_it():
    # Event 1 (1.00–1.10 s) is felt 20 ms after its end, within the 50 ms
    # tolerance; event 2 (2.00 s) has its nearest felt sample 60 ms later.
    events = [(1.00, 1.10, 0.02), (2.00, 2.00, 0.02)]
    assert _missed_contacts(events, [1.12, 2.06], 0.05) == 1
    assert _missed_contacts(events, [], 0.05) == 2
    assert _missed_contacts([], [1.0], 0.05) == 0


def test_a_felt_contact_is_scored_at_the_middle_of_its_nearest_samples():
    # Felt at 1.00, 1.01, 1.02 s; Drake's contact samples at 1.00–1.02 s
    # too: three ties, the middle one (1.01 s) is scored, against the
    # nearer of that sample's two points.
    truth_times = np.array([1.00, 1.01, 1.02])
    points_at = {t: [np.array([0.1, 0.8]), np.array([0.2, 0.8])]
                 for t in truth_times}
    samples = [(t, np.array([0.1, 0.83])) for t in truth_times]
    entry = _contact_entry(samples, truth_times, points_at, 0.05)
    assert entry["t_s"] == 1.01 and not entry["false_contact"]
    assert entry["truth_W"] == [0.1, 0.8]
    assert entry["error_m"] == pytest.approx(0.03)
    # 0.1 s away from any of Drake's samples: false, at its middle sample.
    late = [(t + 0.1, p) for t, p in samples]
    entry = _contact_entry(late, truth_times, points_at, 0.05)
    assert entry["false_contact"] and entry["t_s"] == pytest.approx(1.11)
    assert entry["truth_W"] is None and entry["error_m"] is None


def test_the_pose_grid_has_the_straight_arm_on_both_branches():
    # q2 in {-0.02, 0, 0.02}, q3 in {0, 0.02}: six poses, and the two with
    # q2 = 0 again on the other elbow branch.
    q2, q3, branch, phi, hand = _pose_grid(
        (0.3, 0.2, 0.1), [0, -0.02, 0], [0, 0.02, 0.02], 0.02)
    assert len(q2) == 8
    assert branch.tolist() == [-1, -1, 1, 1, 1, 1, -1, -1]
    assert q2[-2:].tolist() == [0.0, 0.0] and q3[-2:] == pytest.approx(
        [0.0, 0.02])
    assert phi == pytest.approx(q2 + q3)
    # q2 = q3 = 0: the arm straight along x.
    straight = np.nonzero((np.abs(q2) < 1e-12) & (np.abs(q3) < 1e-12))[0]
    for i in straight:
        assert hand[i] == pytest.approx([0.6, 0.0])
