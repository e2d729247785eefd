"""The planner's task rules, phases and poke geometry as plain functions
on fixed statuses and inputs, without a simulator; the expected outcomes
are computed by hand."""

import math

import numpy as np
from pydrake.common.yaml import yaml_load_typed
import pytest
from shapely.geometry import box

from tbas_drake.action.arm_controller import ArmControllerConfig
from tbas_drake.action.motion_planning.timing import hold
from tbas_drake.action.planner import learning, task_rules
from tbas_drake.action.planner.baseline import BASELINE_RULES, baseline_places
from tbas_drake.action.planner.config import (
    PlannerConfig,
    PlannerSetup,
    Planning,
)
from tbas_drake.action.planner.status import (
    Motion,
    MotionKind,
    Phase,
    PlannerStatus,
)
from tbas_drake.action.planner.system import step_assimilate, step_swing
from tbas_drake.action.planner.task_rules import TaskInputs
from tbas_drake.action.retrieval_geometry import FaceCandidate
from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_model import ArmModel
from tbas_drake.core.messages import (
    BodySchema,
    ContactEstimate,
    InertiaEstimate,
    Likelihood,
    Observations,
    ObservedObject,
)

RED = (0.9, 0.1, 0.1)
SETUP = PlannerSetup(target_radius_m=0.03, target_color=RED,
                     swing=Swing(rest_s=0.1, duration_s=0.4),
                     time_limit_s=10.0)
PLANNING = Planning(PlannerConfig(), SETUP, ArmModel())
Q = np.asarray(SETUP.swing.home_q, float)


def _held(kind, start_s=0.0, duration_s=2.0, **options):
    return Motion(kind, hold(Q, start_s, duration_s), **options)


def _red_at(center, **options):
    return ObservedObject(id=5, color=RED, center_W=np.asarray(center),
                          axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                          area_m2=0.003, **options)


def test_motion_kinds_are_the_strings_the_record_holds():
    assert MotionKind.SWING_IN.value == "swing-in"
    assert f"{MotionKind.BACK_OFF}" == "back-off"
    assert Motion("pull", hold(Q, 0.0, 1.0)).kind is MotionKind.PULL
    assert PlannerStatus(phase="retrieve").phase is Phase.RETRIEVE


def test_the_task_ends_one_second_before_the_time_bound():
    status = PlannerStatus(phase=Phase.SEARCH)
    # Time limit 10 s, margin 1 s: 8.99 s goes on, 9 s ends.
    assert not task_rules.end_at_time_bound(PLANNING, status, TaskInputs(),
                                            8.99, Q)
    assert status.phase == Phase.SEARCH
    assert task_rules.end_at_time_bound(PLANNING, status, TaskInputs(),
                                        9.0, Q)
    assert status.phase == Phase.DONE and status.outcome == "not_found"
    assert status.reason == "time bound"
    assert status.motion.kind == MotionKind.HOLD
    assert status.events[-1] == (9.0, "outcome not_found: time bound")


def test_a_running_motion_waits_and_a_finished_one_counts_the_contacts():
    status = PlannerStatus(phase=Phase.SEARCH, motion=_held(MotionKind.SWEEP),
                           contacts_seen=1)
    inputs = TaskInputs(contact=ContactEstimate(contact_count=3))
    assert task_rules.wait_for_motion(PLANNING, status, inputs, 1.0, Q)
    assert not task_rules.wait_for_motion(PLANNING, status, inputs, 2.0, Q)
    assert not task_rules.count_contacts(PLANNING, status, inputs, 2.0, Q)
    assert status.contacts_seen == 3


def test_the_queued_pull_starts_now_and_forgets_the_misses():
    queued = Motion(MotionKind.PULL, hold(Q, 0.0, 0.5))
    status = PlannerStatus(phase=Phase.RETRIEVE, queue=[queued],
                           swing_in_misses=[(0.2, 0.05)])
    assert task_rules.start_queued_motion(PLANNING, status, TaskInputs(),
                                          4.0, Q)
    assert status.motion.kind == MotionKind.PULL
    assert status.motion.trajectory.start_time() == 4.0
    assert status.motion.end_s == pytest.approx(4.5)
    assert status.queue == [] and status.swing_in_misses == []
    assert status.events == [(4.0, "pull starts")]
    assert not task_rules.start_queued_motion(PLANNING, status, TaskInputs(),
                                              4.0, Q)


# A face of the tool, where the tests stop a way in.
_FACE = FaceCandidate(edge_index=2, point_G=np.array([0.25, 0.04]),
                      normal_G=np.array([0.0, -1.0]),
                      target_G=np.array([0.25, 0.07]), enclosure=0.6)


def test_a_touch_during_a_swing_in_stops_it_and_places_the_target():
    face = _FACE
    status = PlannerStatus(phase=Phase.RETRIEVE, face=face, motion=_held(
        MotionKind.SWING_IN, stop_on_contact=True))
    touch = ContactEstimate(in_contact=True, contact_count=0,
                            chosen_W=np.array([0.1, 0.6]),
                            force_W=np.array([0.0, -2.0]))
    # No new contact: the swing-in goes on.
    assert not task_rules.stop_on_contact(
        PLANNING, status, TaskInputs(), 1.0, Q)
    assert task_rules.stop_on_contact(
        PLANNING, status, TaskInputs(contact=touch), 1.0, Q)
    assert status.swing_in_misses == [(0.25, 0.07)]
    # The contact under way counts once it completes.
    assert status.contacts_seen == 1
    # One radius beyond the touch along the force (−y).
    np.testing.assert_allclose(status.touched_W, [0.1, 0.57], atol=1e-15)
    assert status.motion.kind == MotionKind.RETREAT
    assert [m.kind for m in status.queue] == [MotionKind.HOLD]
    assert status.events == [(1.0, "contact during swing-in: stop and "
                                   "back off")]
    # The swing-in held still, so going back is no move: the hand backs
    # 4 cm away from the force instead (+y), its angle kept.
    arm = PLANNING.arm
    retreat = status.motion.trajectory
    moved = arm.hand_pose(retreat.value(retreat.end_time())[:, 0]) - (
        arm.hand_pose(Q))
    np.testing.assert_allclose(moved, [0.0, 0.04, 0.0], atol=1e-4)


def test_where_the_end_of_a_pull_leaves_the_target():
    pull = Motion(MotionKind.PULL, hold(Q, 1.0, 2.0))
    pressing = ContactEstimate(in_contact=True, chosen_W=np.array([0.0, 0.7]),
                               force_W=np.array([0.0, -1.0]))
    np.testing.assert_allclose(task_rules.released_at(pressing, pull, 0.03),
                               [0.0, 0.67])
    slipped = ContactEstimate(in_contact=False, onset_s=1.5,
                              chosen_W=np.array([0.0, 0.7]),
                              impulse_W=np.array([0.3, 0.0]))
    np.testing.assert_allclose(task_rules.released_at(slipped, pull, 0.03),
                               [0.03, 0.7])
    before = ContactEstimate(in_contact=False, onset_s=0.5,
                             chosen_W=np.array([0.0, 0.7]),
                             impulse_W=np.array([0.3, 0.0]))
    assert task_rules.released_at(before, pull, 0.03) is None


def test_after_a_pull_with_no_direction_the_arm_holds_then_checks():
    status = PlannerStatus(phase=Phase.RETRIEVE,
                           motion=_held(MotionKind.PULL, 0.0, 1.0))
    assert task_rules.release_after_pull(PLANNING, status, TaskInputs(),
                                         2.0, Q)
    assert status.motion.kind == MotionKind.RELEASE
    assert status.motion.end_s == pytest.approx(2.1)
    assert status.released_W is None
    (check,) = status.queue
    assert check.kind == MotionKind.CHECK
    assert check.end_s - check.trajectory.start_time() == pytest.approx(0.5)


def test_a_check_on_a_lost_frame_holds_for_the_next_one():
    status = PlannerStatus(phase=Phase.RETRIEVE,
                           motion=_held(MotionKind.CHECK, 0.0, 0.5))
    seen = TaskInputs(observations=Observations(frame_dropped=False))
    assert not task_rules.look_again_on_lost_frame(PLANNING, status, seen,
                                                   3.0, Q)
    lost = TaskInputs(observations=Observations(frame_dropped=True))
    assert task_rules.look_again_on_lost_frame(PLANNING, status, lost, 3.0,
                                               Q)
    assert status.motion.kind == MotionKind.CHECK
    assert status.motion.trajectory.start_time() == 3.0
    assert status.motion.end_s == pytest.approx(3.1)


def test_a_target_in_view_within_the_bare_hand_is_retrieved():
    near = TaskInputs(observations=Observations(objects=[_red_at(
        [0.05, 0.45])]))  # 0.453 m from the base, bare reach 0.65 m
    far = TaskInputs(observations=Observations(objects=[_red_at(
        [0.5, 0.6])]))  # 0.781 m
    status = PlannerStatus(phase=Phase.RETRIEVE)
    assert not task_rules.retrieved_when_seen(PLANNING, status, far, 1.0, Q)
    # Just after a release the view says nothing new yet.
    status.motion = _held(MotionKind.RELEASE)
    assert not task_rules.retrieved_when_seen(PLANNING, status, near, 1.0, Q)
    status.motion = _held(MotionKind.CHECK)
    # Seen at (0.0, 0.52), 0.52 m from the base: the screen's near edge is
    # at y = 0.55 and the target's radius 0.03 m, so its centre must lie
    # at y ≤ 0.55 − 0.03 − 0.01 = 0.51 to be wholly clear: not yet out.
    edge = TaskInputs(observations=Observations(objects=[_red_at(
        [0.0, 0.52])]))
    assert not task_rules.retrieved_when_seen(PLANNING, status, edge, 1.0,
                                              Q)
    assert task_rules.retrieved_when_seen(PLANNING, status, near, 1.0, Q)
    assert status.outcome == "retrieved"
    assert status.reason == "target seen at [0.05, 0.45]"


def test_the_action_budget_ends_the_task():
    status = PlannerStatus(phase=Phase.SEARCH, actions=15)
    assert not task_rules.end_when_budget_spent(PLANNING, status,
                                                TaskInputs(), 1.0, Q)
    status.actions = 16
    assert task_rules.end_when_budget_spent(PLANNING, status, TaskInputs(),
                                            1.0, Q)
    assert status.outcome == "not_found"
    assert status.reason == "action budget spent"


def test_with_nothing_felt_and_no_likelihood_the_felt_rules_pass():
    status = PlannerStatus(phase=Phase.SEARCH, motion=_held(MotionKind.HOLD))
    for rule in (task_rules.not_found_without_mass,
                 task_rules.retrieve_where_felt,
                 task_rules.retrieve_at_peak):
        assert not rule(PLANNING, status, TaskInputs(), 1.0, Q)
    assert status.events == [] and status.actions == 0


def test_the_baseline_and_the_task_share_the_first_rules():
    baseline = Planning(PlannerConfig(), PlannerSetup(
        target_radius_m=0.03, use_localization=False), ArmModel())
    assert task_rules.task_rules(baseline) == (task_rules.COMMON_RULES
                                               + BASELINE_RULES)
    assert task_rules.task_rules(PLANNING) == (task_rules.COMMON_RULES
                                               + task_rules.LOCALIZED_RULES)


def test_the_swing_then_assimilation_then_identified():
    setup = PlannerSetup(swing=Swing(rest_s=0.1, duration_s=0.4),
                         identify_only=True)
    planning = Planning(PlannerConfig(), setup, ArmModel())
    status = PlannerStatus()
    step_swing(planning, status, 0.0)
    assert status.phase == Phase.SWING and status.events == [
        (0.0, "phase swing: 0.4 s of persistently exciting motion")]
    step_swing(planning, status, 0.5)  # the swing ends at 0.1 + 0.4 s
    assert status.phase == Phase.ASSIMILATE
    assert status.motion.kind == MotionKind.HOLD
    np.testing.assert_allclose(
        status.motion.trajectory.value(0.5)[:, 0], setup.swing.home_q)
    # Not assimilated, before the timeout (0.5 + 3 s): holds.
    step_assimilate(planning, status, BodySchema(), Likelihood(), 3.5, Q)
    assert status.phase == Phase.ASSIMILATE
    schema = BodySchema(tool_polygon_G=np.array([[0, 0], [0.2, 0],
                                                 [0.2, 0.02]]),
                        assimilated=True, inertia=InertiaEstimate(
                            valid=True, mass_kg=0.1, izz_com_kgm2=1e-3))
    step_assimilate(planning, status, schema, Likelihood(), 1.0, Q)
    assert status.phase == Phase.DONE and status.reason == "identified"
    assert (1.0, "tool polygon and inertia in the body schema") in (
        status.events)


def test_pokes_push_toward_the_middle_turned_in_turn():
    # From (0.4, 0.5) the middle (0.1, 0.5) lies along −x: π, then
    # π − 0.5 + 0.5 k for k = 0, 1, 2, 3.
    target = np.array([0.4, 0.5])
    angles = [learning._poke_angle(target, k) for k in range(4)]
    np.testing.assert_allclose(angles, [math.pi - 0.5, math.pi,
                                        math.pi + 0.5, math.pi - 0.5])
    # At the middle itself: straight down (−y).
    assert learning._poke_angle(np.array([0.1, 0.52]), 1) == -math.pi / 2


def test_the_visible_target_is_neither_the_arm_nor_the_tool():
    arm = _red_at([0.3, 0.3], is_self=True)
    tool = ObservedObject(id=4, color=(0.5, 0.5, 0.5),
                          center_W=np.array([0.2, 0.3]), axis_angle_rad=0.0,
                          contour_W=np.zeros((0, 2)), area_m2=0.004)
    table = ObservedObject(id=9, color=(0.5, 0.4, 0.3),
                           center_W=np.array([0.0, 0.6]), axis_angle_rad=0.0,
                           contour_W=np.zeros((0, 2)), area_m2=0.5)
    a = _red_at([0.1, 0.5])
    b = ObservedObject(id=6, color=(0.1, 0.9, 0.1),
                       center_W=np.array([0.3, 0.6]), axis_angle_rad=0.0,
                       contour_W=np.zeros((0, 2)), area_m2=0.002)
    schema = BodySchema(tool_id=4)
    observations = Observations(objects=[arm, tool, table, a, b])
    center, color, area = learning.visible_target(observations, schema)
    np.testing.assert_allclose(center, [0.1, 0.5])
    assert color == RED and area == 0.003
    # Near where it was last seen: the other one.
    center, _, _ = learning.visible_target(observations, schema,
                                           np.array([0.3, 0.62]))
    np.testing.assert_allclose(center, [0.3, 0.6])
    assert learning.visible_target(Observations(objects=[arm, tool, table]),
                                   schema) is None


def test_a_poke_is_learned_only_when_felt_as_one_contact():
    start = np.array([0.1, 0.5])
    seen = (np.array([0.12, 0.47]), RED, 0.003)
    one = ContactEstimate(contact_count=3, impulse_W=np.array([0.0, -0.2]),
                          torque_impulse_Nms=0.01)
    status = PlannerStatus(phase=Phase.LEARN, contacts_seen=2,
                           poke_start_W=start)
    learning._learn_from_poke(status, one, seen, 5.0)
    (row,) = status.pokes
    np.testing.assert_allclose(row[0], [0.0, -0.2])
    assert row[1] == 0.01
    np.testing.assert_allclose(row[2], [0.02, -0.03])
    assert status.poke_start_W is None and status.contacts_seen == 3
    status.poke_start_W = start
    learning._learn_from_poke(status, ContactEstimate(contact_count=5), seen,
                              6.0)
    assert len(status.pokes) == 1 and status.contacts_seen == 5
    assert status.events[-1] == (6.0, "poke felt as 2 contacts; not learned")


def test_baseline_places_lie_on_arcs_farthest_first():
    # Corners of the box at 0.51 m and 0.707 m from the base: arcs at
    # 0.707 − 0.04 and 0.15 m closer, while beyond 0.51 m.
    region = box(-0.1, 0.5, 0.1, 0.7)
    places = baseline_places(region, 0.1, 2.0)
    radii = list(np.round(np.hypot(*np.transpose(places)), 9))
    first = math.hypot(0.1, 0.7) - 0.04
    np.testing.assert_allclose(sorted(set(radii), reverse=True),
                               [first, first - 0.15], atol=1e-9)
    assert radii == sorted(radii, reverse=True)
    for x, y in places:
        assert -0.1 <= x <= 0.1 and 0.5 <= y <= 0.7


def test_the_configs_load_from_yaml_and_name_their_problems():
    config = yaml_load_typed(schema=PlannerConfig,
                             data="max_actions: 5\npoke_speeds_m_s: [0.3]")
    assert config.max_actions == 5 and config.poke_speeds_m_s == [0.3]
    assert config.problems() == []
    assert PlannerConfig().problems() == []
    assert PlannerConfig(max_actions=0, not_found_mass=1.5,
                         poke_speeds_m_s=[]).problems() == [
        "max_actions: must be at least 1, got 0",
        "not_found_mass: must be in (0, 1], got 1.5",
        "poke_speeds_m_s: must be one or more positive speeds, got []"]
    gains = yaml_load_typed(schema=ArmControllerConfig, data="kp: 50")
    assert gains.kp == 50.0 and gains.kd_joint == [6.0, 4.0, 1.5]
    assert gains.problems() == []
    assert ArmControllerConfig(kd=-1.0, kp_joint=[1.0]).problems() == [
        "kd: must not be negative, got -1.0",
        "kp_joint: must be 3 gains, none negative, got [1.0]"]


def test_a_touch_that_stops_the_way_in_counts_against_its_placement():
    # An arm touch on the way in (not the target: nothing localised) is
    # counted against the placement as a stopped swing-in is, so that the
    # same placement goes last after two (find_retrieval).
    face = _FACE
    status = PlannerStatus(phase=Phase.RETRIEVE, face=face, motion=_held(
        MotionKind.APPROACH, stop_on_contact=True))
    touch = ContactEstimate(in_contact=True, contact_count=0)
    assert task_rules.stop_on_contact(
        PLANNING, status, TaskInputs(contact=touch), 1.0, Q)
    assert status.swing_in_misses == [(0.25, 0.07)]
    assert status.touched_W is None
    assert status.motion.kind == MotionKind.RETREAT
