"""RetrievalPlanner: face choice, sweeps and the phase machine on fixed
inputs, against hand-computed geometry."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
import pytest
from shapely.geometry import Point, Polygon

from tbas_drake.action import retrieval_geometry as strategy
from tbas_drake.action.motion_planning import collision, kinematics
from tbas_drake.action.motion_planning.timing import hold
from tbas_drake.action.planner.config import PlannerConfig, PlannerSetup
from tbas_drake.action.planner.estimates import out_from_under, target_seen
from tbas_drake.action.planner.learning import learned_radius_m
from tbas_drake.action.planner.motions import plan_look
from tbas_drake.action.planner.retrieval import (
    placements,
    plan_retrieval,
    pull_length,
    swing_in_clearance,
)
from tbas_drake.action.planner.status import (
    Motion,
    PlannerStatus,
)
from tbas_drake.action.planner.system import RetrievalPlanner
from tbas_drake.action.retrieval_geometry import FaceCandidate
from tbas_drake.action.swing import Swing
from tbas_drake.core.messages import BodySchema, InertiaEstimate, Likelihood

# The target as the robot knows it from its memory (the world's: 3 cm,
# red).
TARGET = dict(target_radius_m=0.03, target_color=(0.9, 0.1, 0.1))
SHORT_SWING = Swing(rest_s=0.1, duration_s=0.4)
BAR = np.array([[0.0, -0.01], [0.3, -0.01], [0.3, 0.01], [0.0, 0.01]])
# An L-shaped hook: a bar along x and a 12 cm finger at its end along +y.
HOOK = np.array([[0.0, -0.01], [0.36, -0.01], [0.36, 0.12], [0.34, 0.12],
                 [0.34, 0.01], [0.0, 0.01]])


def test_flat_face_pushes_along_its_normal():
    faces = strategy.face_candidates(BAR, 0.03, min_enclosure=0.0)
    side = [f for f in faces if f.edge_index == 0]  # the y = -0.01 side
    assert side
    for face in side:
        assert abs(face.point_G[1] + 0.01) < 1e-12
        if 0.08 < face.point_G[0] < 0.22:  # away from the bar's ends
            np.testing.assert_allclose(face.normal_G, [0.0, -1.0],
                                       atol=1e-9)
        # The target would touch the face from outside.
        assert face.target_G[1] == pytest.approx(-0.01 - 0.03 - 0.004)


def test_hook_pocket_holds_better_than_a_flat_face():
    faces = strategy.face_candidates(HOOK, 0.03)
    best = faces[0]
    # The best place is the hook's inner corner: inside the finger
    # (x < 0.34) and above the bar (y > 0.01).
    assert best.target_G[0] < 0.34 and best.target_G[1] > 0.01
    flat = max(f.enclosure for f in strategy.face_candidates(
        BAR, 0.03, min_enclosure=0.0))
    assert best.enclosure > flat + 0.1
    # The corner's walls push the target when the hook moves: the finger
    # (on its +x side) toward −x, the bar (below it) toward +y.
    assert best.normal_G[0] < -0.3 and best.normal_G[1] > 0.3
    # The disk fits there without overlapping the hook.
    assert not Point(best.target_G).buffer(0.0295).intersects(Polygon(HOOK))


def test_hand_pose_puts_the_target_at_the_face_and_pushes_along_d():
    face = strategy.face_candidates(HOOK, 0.03)[0]
    target = np.array([0.1, 0.8])
    direction = np.array([0.0, -1.0])
    x, y, phi = strategy.hand_pose_for_face(face, target, direction)
    R = np.array([[math.cos(phi), -math.sin(phi)],
                  [math.sin(phi), math.cos(phi)]])
    np.testing.assert_allclose(np.array([x, y]) + R @ face.target_G, target,
                               atol=1e-12)
    np.testing.assert_allclose(R @ face.normal_G, direction, atol=1e-12)


def test_sweep_lanes_start_and_end_clear_of_the_hidden_region():
    region = strategy.occluded_region((-0.35, 0.35), (0.55, 0.95))
    lanes = strategy.sweep_lanes(HOOK, region, (0.30, 0.25, 0.10))
    assert len(lanes) >= 2
    tool = Polygon(HOOK)
    covered = []
    for lane in lanes:
        for q1 in (lane.start_q1, lane.end_q1):
            arm = strategy.radial_arm(lane.hand_radius_m, (0.3, 0.25, 0.1))
            alpha = q1 - arm[0]
            pose = (lane.hand_radius_m * math.cos(alpha),
                    lane.hand_radius_m * math.sin(alpha), alpha)
            assert not strategy.polygon_in_W(tool, pose).intersects(region)
        covered.append((lane.inner_m, lane.outer_m))
    # Together the bands cover the region's radii within the tool's reach.
    near = Point(0, 0).distance(region)
    assert min(a for a, _ in covered) <= near + 1e-9
    assert max(b for _, b in covered) >= 0.65 + 0.36 - 1e-9


def test_radial_arm_points_the_hand_outward_at_the_radius():
    from tbas_drake.core.arm_model import ArmModel
    for radius in (0.3, 0.45, 0.6, 0.65):
        q = strategy.radial_arm(radius, (0.3, 0.25, 0.1))
        x, y, phi = ArmModel().hand_pose(np.array(q))
        assert math.hypot(x, y) == pytest.approx(radius, abs=1e-12)
        assert y == pytest.approx(0.0, abs=1e-12) and phi == pytest.approx(
            0.0, abs=1e-12)


def test_pull_length_by_hand():
    # Straight in from 0.8 to 0.45: 0.35.
    assert pull_length(np.array([0.0, 0.8]), np.array([0.0, -1.0]), 0.45,
                       0.58) == pytest.approx(0.35)
    # Sideways from (0, 0.5): the closest point is (0, 0.5) itself → None.
    assert pull_length(np.array([0.0, 0.8]), np.array([1.0, 0.0]), 0.45,
                       0.58) is None
    # A slanted line that passes within 0.58 but not 0.45: to its closest
    # point, the projection.
    d = np.array([math.sin(0.8), -math.cos(0.8)])
    p = np.array([0.0, 0.8])
    length = pull_length(p, d, 0.45, 0.58)
    assert length == pytest.approx(-float(p @ d))
    assert np.linalg.norm(p + length * d) == pytest.approx(0.8 * math.sin(
        0.8))


def _planner_with_inputs(setup, *, config=None, schema=None,
                         likelihood=None):
    dut = RetrievalPlanner(config, setup)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("arm_state").FixValue(
        context, np.concatenate([setup.swing.home_q, np.zeros(3)]))
    dut.GetInputPort("body_schema").FixValue(context, schema or BodySchema())
    from tbas_drake.core.messages import Observations
    dut.GetInputPort("observations").FixValue(context, Observations())
    if likelihood is not None:
        dut.GetInputPort("likelihood").FixValue(context, likelihood)
    return dut, simulator, context


def _assimilated():
    return BodySchema(tool_polygon_G=HOOK, assimilated=True,
                      inertia=InertiaEstimate(valid=True, mass_kg=0.2,
                                              com_G=np.array([0.2, 0.01]),
                                              izz_com_kgm2=0.002))


def test_phases_swing_assimilate_then_done_when_identifying():
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING,
                         identify_only=True)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated())
    simulator.AdvanceTo(0.3)
    assert dut.status(context).phase == "swing"
    # The desired state follows the swing while it lasts.
    desired = dut.GetOutputPort("desired_state").Eval(context)
    q_d, _, _ = setup.swing.sample(0.3)
    np.testing.assert_allclose(desired[:3], q_d[:, 0], atol=1e-3)
    simulator.AdvanceTo(1.0)
    status = dut.status(context)
    assert status.phase == "done" and status.outcome is None
    texts = [text for _, text in status.events]
    assert "phase assimilate" in texts and "phase done" in texts


def test_assimilation_waits_for_the_body_schema_then_times_out():
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING, identify_only=True)
    dut, simulator, context = _planner_with_inputs(
        setup, config=PlannerConfig(assimilate_timeout_s=1.0))  # never ready
    simulator.AdvanceTo(1.2)
    assert dut.status(context).phase == "assimilate"
    simulator.AdvanceTo(1.7)
    assert dut.status(context).phase == "done"
    assert any("bare arm" in text for _, text in dut.status(context).events)


def _grid(region):
    """A 1 cm likelihood grid over x ∈ [-1, 1], y ∈ [0, 1.1], uniform over
    the cells whose centres `region(x, y)` accepts."""
    x = -1.0 + (np.arange(200) + 0.5) * 0.01
    y = (np.arange(110) + 0.5) * 0.01
    X, Y = np.meshgrid(x, y)
    P = region(X, Y).astype(float)
    return Likelihood(time_s=1.0, origin_W=np.array([-1.0, 0.0]),
                      cell_m=0.01, probability=P / P.sum(),
                      most_likely_W=np.array([X[P > 0][0], Y[P > 0][0]]),
                      mass_within_reach=1.0)


def _planner_with_no_mass_in_reach():
    """A planner with the hook assimilated whose likelihood holds all its
    mass beside the screen, out of the hook's reach (1.03 m), and no
    contact."""
    from tbas_drake.core.messages import ContactEstimate
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    empty = _grid(lambda X, Y: (np.hypot(X, Y) > 1.05) & (Y > 0.55)
                  & (np.abs(X) < 0.4))
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=empty)
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    return setup, dut, simulator, context


def test_not_found_when_no_mass_is_left_within_reach():
    _, dut, simulator, context = _planner_with_no_mass_in_reach()
    simulator.AdvanceTo(1.0)
    status = dut.status(context)
    assert status.phase == "done" and status.outcome == "not_found"
    assert "mass within reach" in status.reason


def test_a_target_let_go_beside_the_screen_is_looked_for_before_not_found():
    # The mass under the screen is gone (the target was pulled out), but
    # the last pull let go of it at (-0.53, 0.17), out in the open where
    # the camera has not seen it yet: the arm moves off to look, and only
    # when the camera still sees nothing is it not found.
    setup, dut, simulator, context = _planner_with_no_mass_in_reach()
    released = np.array([-0.53, 0.17])
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=3, released_W=released))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert status.phase == "retrieve" and status.motion.kind == "look"
    assert any("look for the target" in text for _, text in status.events)
    simulator.AdvanceTo(status.motion.end_s + 1.0)
    status = dut.status(context)
    assert status.phase == "done" and status.outcome == "not_found"


@pytest.mark.parametrize("released, looks", [
    ((0.10, 0.45), True),   # out in front of the screen: look, no action
    ((0.05, 0.62), False),  # still under the screen: pull again
])
def test_after_a_pull_a_target_let_go_in_the_open_is_looked_for(released,
                                                                  looks):
    # The check after a pull saw nothing, but the tool felt the target at
    # the end of it. In the open, within the bare hand's reach, the arm
    # hides it: the arm moves off to look, and no action is counted. Under
    # the screen it is pulled again.
    from tbas_drake.core.messages import ContactEstimate
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=Likelihood())
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    q = np.asarray(setup.swing.home_q)
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=2, motion=Motion("check", hold(q, 0.0,
                                                                 0.01)),
        released_W=np.array(released)))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert any("felt the target" in text for _, text in status.events)
    if looks:
        assert status.motion.kind == "look" and status.actions == 2
        assert status.released_W is None
    else:
        assert status.motion.kind != "look" and status.actions == 3


def test_a_retrieval_from_against_the_target_backs_off_first():
    # The hook lies across the likely target (a pull let go of it against
    # the tool): no path can start there. The planner first backs the hand
    # off in a straight line (its angle kept), not stopped by that contact,
    # to where the arm and tool keep 1 cm clear of the target, then goes
    # round it.
    from shapely.geometry import Polygon

    from tbas_drake.action import retrieval_geometry as strategy
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    dut = RetrievalPlanner(setup=setup)
    q = np.array([3.018, -1.956, 0.216])  # where a cloud's pull ended
    hand = dut.planning.arm.hand_pose(q)
    along = np.array([np.cos(hand[2]), np.sin(hand[2])])
    target = hand[:2] + 0.25 * along + 0.02 * np.array([-along[1],
                                                         along[0]])
    # The tool overlaps the target by 2 cm.
    assert strategy.polygon_in_W(Polygon(HOOK), hand).distance(
        Point(*target)) < setup.target_radius_m - 0.015
    status = PlannerStatus(phase="retrieve", actions=2)
    assert plan_retrieval(dut.planning, status, 10.0, q, None, HOOK, target)
    assert status.motion.kind == "back-off"
    assert not status.motion.stop_on_contact
    assert [m.kind for m in status.queue] == ["approach", "swing-in", "pull"]
    assert status.actions == 3
    trajectory = status.motion.trajectory
    np.testing.assert_allclose(trajectory.value(trajectory.start_time())[:, 0],
                               q)
    end = trajectory.value(trajectory.end_time())[:, 0]
    clear = collision.CollisionModel(HOOK, [(target[0], target[1],
                                             setup.target_radius_m + 0.01)])
    assert clear.is_free(end)
    moved = dut.planning.arm.hand_pose(end) - hand
    assert 0.04 < np.linalg.norm(moved[:2]) < 0.09 and abs(moved[2]) < 1e-3
    # Straight: the hand stays on the line from start to end.
    line = moved[:2] / np.linalg.norm(moved[:2])
    for s in np.linspace(trajectory.start_time(), trajectory.end_time(), 9):
        offset = dut.planning.arm.hand_pose(
            trajectory.value(s)[:, 0])[:2] - hand[:2]
        assert abs(offset[0] * line[1] - offset[1] * line[0]) < 2e-3


def test_a_target_that_slipped_off_during_a_pull_is_where_it_was_last_felt():
    # The pull ended without the tool touching the target any more, but
    # it felt it during the pull at (0.02, 0.70), pushed toward -y: the
    # target is one radius beyond that point along the push, and the arm
    # lets go and looks there.
    from tbas_drake.core.messages import ContactEstimate
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=Likelihood())
    q = np.asarray(setup.swing.home_q)
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=2, contacts_seen=1,
        motion=Motion("pull", hold(q, 0.0, 0.01)),
        pull_direction_W=np.array([0.0, -1.0])))
    dut.GetInputPort("contact").FixValue(context, ContactEstimate(
        time_s=0.04, in_contact=False, chosen_W=np.array([0.02, 0.70]),
        impulse_W=np.array([0.0, -0.3]), onset_s=0.004, contact_count=1))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert status.motion.kind == "release"
    np.testing.assert_allclose(
        status.released_W, [0.02, 0.70 - setup.target_radius_m])


def test_a_target_felt_in_the_last_pull_is_not_given_up():
    # The likelihood has no mass left within reach, but the last pull felt
    # the target (released_W, under the screen): the check after it plans
    # from there instead of ending not_found.
    setup, dut, simulator, context = _planner_with_no_mass_in_reach()
    q = np.asarray(setup.swing.home_q)
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=2, released_W=np.array([0.0, 0.75]),
        motion=Motion("check", hold(q, 0.0, 0.01))))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert status.phase == "retrieve" and status.outcome is None
    assert any("felt the target at [0.0, 0.75]" in text
               for _, text in status.events)


@pytest.mark.parametrize("felt_how", ["on the way in", "in the last pull"])
def test_a_touch_the_likelihood_holds_is_placed_at_its_peak(felt_how):
    # The likelihood is concentrated 5 cm from where the tool felt the
    # target (on the way in, or at the end of a pull). It holds the touch
    # and the push the touch gave the target since: the target is placed
    # at its peak, not at the touch.
    import re

    from tbas_drake.core.messages import ContactEstimate
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    peak = np.array([0.0, 0.74])
    likelihood = _grid(lambda X, Y: np.hypot(X - peak[0], Y - peak[1])
                       <= 0.02)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=likelihood)
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    q = np.asarray(setup.swing.home_q)
    felt = np.array([0.05, 0.74])
    if felt_how == "on the way in":
        status = PlannerStatus(phase="retrieve", actions=2, touched_W=felt,
                               motion=Motion("hold", hold(q, 0.0, 0.01)))
    else:
        status = PlannerStatus(phase="retrieve", actions=2, released_W=felt,
                               motion=Motion("check", hold(q, 0.0, 0.01)))
    context.get_mutable_abstract_state(0).set_value(status)
    simulator.AdvanceTo(0.06)
    said = [text for _, text in dut.status(context).events
            if text.startswith("felt the target at")]
    assert len(said) == 1
    where = np.array([float(v) for v in re.findall(r"-?[0-9.]+", said[0])])
    np.testing.assert_allclose(where, peak, atol=0.006)


def test_time_bound_ends_the_task():
    # The planner ends the task 1 s before the episode's time bound, so the
    # episode always closes with an outcome.
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING,
                         time_limit_s=3.0)
    # Spread over the whole screen: a sweep, no concentration.
    full = _grid(lambda X, Y: (np.abs(X) < 0.35) & (Y > 0.55) & (Y < 0.95))
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=full)
    from tbas_drake.core.messages import ContactEstimate
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    simulator.AdvanceTo(1.5)
    assert dut.status(context).phase == "search"  # a sweep under way
    assert dut.status(context).actions == 1
    simulator.AdvanceTo(2.1)
    status = dut.status(context)
    assert status.phase == "done" and status.reason == "time bound"



# A cup opening toward +y around a target at the origin: bottom wall at
# y ∈ [-0.045, -0.035], side walls at |x| ∈ [0.035, 0.045] up to y = 0.05.
CUP = np.array([[-0.045, -0.045], [0.045, -0.045], [0.045, 0.05],
                [0.035, 0.05], [0.035, -0.035], [-0.035, -0.035],
                [-0.035, 0.05], [-0.045, 0.05]])
# A fork like the F tool: a bar and two prongs on its +y side, 8 cm apart:
# a target fits between them only without the placement's fit margin.
FORK = np.array([[0.31, -0.012], [0.0, -0.012], [0.0, 0.012], [0.17, 0.012],
                 [0.17, 0.1], [0.2, 0.1], [0.2, 0.012], [0.28, 0.012],
                 [0.28, 0.13], [0.31, 0.13], [0.31, 0.012]])


def test_inward_reach_of_a_t_by_hand():
    # The hand anywhere within 0.5 m of the base, at any angle, and the
    # target pulled straight at the base (no deviation): a face point p_G
    # pushing along n_G puts the hand at target − R p_G with R n_G = −ŷ for
    # a target at (0, r); |hand| ≤ 0.5 gives r ≤ p·(−n) + √(0.25 − p⊥²),
    # p⊥ the part of p_G across n_G.
    tee = np.array([[0.0, -0.01], [0.30, -0.01], [0.30, -0.10],
                    [0.32, -0.10], [0.32, 0.10], [0.30, 0.10],
                    [0.30, 0.01], [0.0, 0.01]])

    def within(pose):
        return math.hypot(pose[0], pose[1]) <= 0.5

    reach = strategy.inward_reach_m(tee, 0.03, reachable=within, gap_m=0.004,
                                    max_deviation_rad=0.0, bare_reach_m=0.5)
    best = 0.0
    for face in strategy.face_candidates(tee, 0.03, gap_m=0.004,
                                         min_enclosure=0.15):
        p, n = face.target_G, face.normal_G
        along = -float(p @ n)
        across = float(p[0] * n[1] - p[1] * n[0])
        if along > 0 and across**2 < 0.25:
            best = max(best, along + math.sqrt(0.25 - across**2))
    # The cross piece's inner face holds the target 0.30 − 0.034 from G.
    assert 0.5 + 0.25 < best < 0.5 + 0.30
    assert best - 0.005 - 1e-9 <= reach <= best + 1e-9
    # Out of reach: a hand confined closer in pulls nothing that far.
    assert strategy.inward_reach_m(
        tee, 0.03, reachable=lambda pose: math.hypot(*pose[:2]) <= 0.3,
        gap_m=0.004, max_deviation_rad=0.0, bare_reach_m=0.3) < best - 0.19


def test_release_leaves_a_pocket_through_its_opening():
    # Held in the cup, a target is let go by moving the cup down (−y) until
    # its walls' tops are 2 cm below the disk; backing off sideways, as
    # asked, would drag the target with a wall.
    move = strategy.release_motion(CUP, (0.0, 0.0, 0.0), (0.0, 0.0), 0.03,
                                   (1.0, 0.0))
    assert move is not None
    direction, length = move
    np.testing.assert_allclose(direction, [0.0, -1.0], atol=1e-9)
    # The walls' top corners (±0.035, 0.05) must end 2 cm from the disk:
    # 0.05 − d ≤ −√((0.03 + 0.02)² − 0.035²) at the latest.
    needed = 0.05 + math.sqrt(0.05**2 - 0.035**2)
    assert needed - 0.005 <= length <= needed + 0.005
    disk = Point(0.0, 0.0).buffer(0.0299)
    for d in np.linspace(0.0, length, 30):
        cup = strategy.polygon_in_W(Polygon(CUP), (0.0, -d, 0.0))
        assert not cup.intersects(disk)
    # A flat face lets go straight back, as preferred.
    direction, length = strategy.release_motion(
        BAR, (0.0, 0.0, 0.0), (0.15, 0.045), 0.03, (0.0, -1.0))
    np.testing.assert_allclose(direction, [0.0, -1.0], atol=1e-9)


def _plan_retrieval_at(polygon, target):
    dut = RetrievalPlanner(setup=PlannerSetup(**TARGET))
    status = PlannerStatus(phase="search")
    planned = plan_retrieval(dut.planning, status, 0.0,
                             np.asarray(dut.setup.swing.home_q),
                             None, polygon, np.asarray(target))
    return dut, status, planned


def test_a_target_no_holding_face_gets_behind_is_dragged_in():
    # At 0.86 m no face of the fork gets behind the target with the margin
    # a retrieval keeps; the pocket between the prongs still fits it, and a
    # drag pulls it in as far as the arm can.
    from tbas_drake.core.arm_model import ArmModel
    target = np.array([0.05, 0.86])
    assert not placements(RetrievalPlanner(setup=PlannerSetup(
        **TARGET)).planning, FORK, target, drag=False)
    dut, status, planned = _plan_retrieval_at(FORK, target)
    assert planned
    assert status.action_log[-1].kind == "drag"
    assert [m.kind for m in status.queue] == ["swing-in", "pull"]
    pull = status.queue[-1].trajectory
    q_end = pull.value(pull.end_time())[:, 0]
    held = kinematics.tool_point_W(ArmModel().hand_pose(q_end),
                           status.face.target_G)
    assert np.linalg.norm(held) <= np.linalg.norm(target) - (
        PlannerConfig().min_drag_gain_m)
    # The face sits behind the target: its push points toward the base.
    assert float(status.pull_direction_W @ target) < 0
    # Beyond the fork's pull reach nothing is planned, and the planner says
    # so.
    reach = strategy.inward_reach_m(FORK, 0.03,
                                    reachable=kinematics.reachable,
                                    gap_m=PlannerConfig().face_gap_m)
    assert 0.86 < reach < 0.95
    _, status, planned = _plan_retrieval_at(FORK, [0.0, reach + 0.03])
    assert not planned and status.actions == 0
    assert "no face can reach behind" in status.events[-1][1]


def test_not_found_when_the_mass_left_is_beyond_the_pull_reach():
    # The hook can touch a target up to 1.03 m from the base but pull one
    # in only from about 0.96 m: mass between the two does not count.
    pull = strategy.inward_reach_m(HOOK, 0.03,
                                   reachable=kinematics.reachable,
                                   gap_m=PlannerConfig().face_gap_m)
    touch = 0.65 + float(np.max(np.hypot(HOOK[:, 0], HOOK[:, 1])))
    assert pull + 0.04 < touch - 0.01
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    beyond = _grid(lambda X, Y: (np.hypot(X, Y) > pull + 0.04)
                   & (np.hypot(X, Y) < touch - 0.01) & (Y > 0.55)
                   & (np.abs(X) < 0.35))
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=beyond)
    from tbas_drake.core.messages import ContactEstimate
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    simulator.AdvanceTo(1.0)
    status = dut.status(context)
    assert status.phase == "done" and status.outcome == "not_found"
    assert "can pull the target in" in status.reason


def test_a_target_seen_beyond_the_bare_hand_is_retrieved_from_there():
    # A drag can leave the target in view beside the screen but out of the
    # bare hand's reach: the planner plans the retrieval from where the
    # camera sees it, with no sweep.
    from tbas_drake.core.messages import (
        ContactEstimate,
        Observations,
        ObservedObject,
    )
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated())
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    seen = np.array([0.45, 0.6])  # beside the screen, 0.75 m from the base
    disk = np.array([seen + 0.03 * np.array([math.cos(a), math.sin(a)])
                     for a in np.linspace(0, 2 * math.pi, 16)])
    dut.GetInputPort("observations").FixValue(context, Observations(
        time_s=0.5, objects=[ObservedObject(
            id=7, color=setup.target_color, center_W=seen,
            axis_angle_rad=0.0, contour_W=disk, area_m2=math.pi * 0.03**2)]))
    simulator.AdvanceTo(1.0)
    status = dut.status(context)
    assert status.phase == "retrieve"
    assert status.action_log and status.action_log[0].kind == "retrieve"
    np.testing.assert_allclose(status.target_estimate_W, seen)
    texts = [text for _, text in status.events]
    assert any("beyond the bare hand's reach" in text for text in texts)
    assert not any("sweep" in text for text in texts)


def test_looking_for_a_target_let_go_beside_the_arm_moves_the_arm_off():
    # Pulled in close to the base, the target may hide in the arm's
    # outline in the camera's view: the arm moves off (round the target,
    # no action counted) and looks again.
    dut = RetrievalPlanner(setup=PlannerSetup(**TARGET))
    target = np.array([0.1, 0.45])
    # The hook's corner just behind the target, as at the end of a pull
    # (0.5 rad off the line to the base).
    inward = -target / np.linalg.norm(target)
    c, s = math.cos(0.5), math.sin(0.5)
    q = kinematics.solve_ik_nearest(strategy.hand_pose_for_face(
        strategy.face_candidates(HOOK, 0.03)[0], target,
        np.array([c * inward[0] - s * inward[1],
                  s * inward[0] + c * inward[1]])), dut.setup.swing.home_q)
    assert q is not None
    status = PlannerStatus(phase="retrieve", actions=3)
    assert plan_look(dut.planning, status, 10.0, q, HOOK, target)
    assert status.motion.kind == "look" and status.actions == 3
    assert [m.kind for m in status.queue] == ["check"]
    trajectory = status.motion.trajectory
    look = trajectory.value(trajectory.end_time())[:, 0]
    # Where it looks from, the arm and tool keep clear of the target.
    clear = collision.CollisionModel(HOOK, [(target[0], target[1], 0.05)],
                                     padding_m=0.0)
    assert clear.is_free(look)


# A 7 cm pocket between two prongs, open along +x in G.
POCKET = np.array([[0.0, -0.01], [0.2, -0.01], [0.2, -0.05], [0.3, -0.05],
                  [0.3, -0.035], [0.22, -0.035], [0.22, 0.035], [0.3, 0.035],
                  [0.3, 0.05], [0.2, 0.05], [0.2, 0.01], [0.0, 0.01]])


def test_looking_for_a_target_held_in_a_pocket_still_moves_the_arm_off():
    # A pull left the target in the fork's pocket, against its back: the
    # tool is closer to the target's centre than the planner's "round the
    # target itself" margin allows, so the arm plans round its middle.
    dut = RetrievalPlanner(setup=PlannerSetup(**TARGET))
    radius = dut.setup.target_radius_m
    target = np.array([0.05, 0.55])
    outward = target / np.linalg.norm(target)
    # The target's centre one radius in front of the pocket's back (x =
    # 0.22 in G), the tool pointing away from the base.
    hand = np.array([*(target - (0.22 + radius) * outward),
                     math.atan2(outward[1], outward[0])])
    q = kinematics.solve_ik_nearest(hand, dut.setup.swing.home_q)
    assert q is not None
    shape = strategy.polygon_in_W(Polygon(POCKET), hand)
    assert shape.distance(Point(*target)) == pytest.approx(radius, abs=1e-9)
    assert not collision.CollisionModel(POCKET, [(target[0], target[1],
                                                radius - 0.008)]).is_free(q)
    status = PlannerStatus(phase="retrieve", actions=2)
    assert plan_look(dut.planning, status, 10.0, q, POCKET, target)
    assert status.motion.kind == "look" and status.actions == 2
    trajectory = status.motion.trajectory
    look = trajectory.value(trajectory.end_time())[:, 0]
    clear = collision.CollisionModel(
        POCKET, [(target[0], target[1], radius + 0.02)], padding_m=0.0)
    assert clear.is_free(look)


# A T: the cross piece holds the target on either side of the shaft.
TEE = np.asarray(Polygon([(0.0, -0.012), (0.26, -0.012), (0.26, -0.1),
                          (0.29, -0.1), (0.29, 0.1), (0.26, 0.1),
                          (0.26, 0.012), (0.0, 0.012)]).exterior.coords)[:-1]


def test_a_place_on_the_tool_the_target_stopped_twice_is_tried_last():
    tee = TEE
    target = np.array([0.05, 0.7])
    dut, first, planned = _plan_retrieval_at(tee, target)
    assert planned
    missed = tuple(first.face.target_G)
    # One stopped swing-in there: the same place is still the best.
    status = PlannerStatus(phase="retrieve", swing_in_misses=[missed])
    assert plan_retrieval(dut.planning, status, 0.0, np.asarray(
        dut.setup.swing.home_q), None, tee, target)
    assert tuple(status.face.target_G) == missed
    # Two: a face at another place on the tool (> 2 cm away) goes first.
    status = PlannerStatus(phase="retrieve", swing_in_misses=[missed] * 2)
    assert plan_retrieval(dut.planning, status, 0.0, np.asarray(
        dut.setup.swing.home_q), None, tee, target)
    assert np.hypot(*(np.asarray(status.face.target_G)
                      - missed)) >= 0.02


def test_the_swing_in_comes_from_the_side_that_keeps_clear_of_the_target():
    # The T's cross piece holds the target beside the shaft: swung in from
    # one side the shaft would sweep through the target; from the other the
    # tool passes it by until the face arrives behind it.
    tee = TEE
    target = np.array([0.05, 0.7])
    dut, status, planned = _plan_retrieval_at(tee, target)
    assert planned
    approach = status.motion.trajectory
    swing_in = status.queue[0].trajectory
    q_behind = swing_in.value(swing_in.end_time())[:, 0]
    q_pre = swing_in.value(swing_in.start_time())[:, 0]
    np.testing.assert_allclose(
        approach.value(approach.end_time())[:, 0], q_pre, atol=1e-9)
    side = np.sign(q_pre[0] - q_behind[0])
    shape = Polygon(tee)
    arm = dut.planning.arm
    chosen = swing_in_clearance(arm, shape, target, q_behind, side)
    other = swing_in_clearance(arm, shape, target, q_behind, -side)
    assert chosen > dut.setup.target_radius_m > other


def test_a_check_on_a_lost_frame_looks_at_the_next_one():
    from tbas_drake.core.messages import Observations, ObservedObject
    setup = PlannerSetup(**TARGET)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated(), likelihood=Likelihood())
    q = np.asarray(setup.swing.home_q)
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=2, motion=Motion("check", hold(q, 0.0,
                                                                 0.01))))
    observations = dut.GetInputPort("observations")
    observations.FixValue(context, Observations(time_s=0.0, objects=[],
                                                frame_dropped=True))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert status.phase == "retrieve" and status.motion.kind == "check"
    # The next frame shows the target out in the open: retrieved.
    target = ObservedObject(id=3, color=tuple(setup.target_color),
                            center_W=np.array([0.05, 0.45]),
                            axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                            area_m2=0.003)
    observations.FixValue(context, Observations(time_s=0.1,
                                                objects=[target]))
    simulator.AdvanceTo(0.25)
    status = dut.status(context)
    assert status.phase == "done" and status.outcome == "retrieved"


def test_a_retrieval_leaves_the_target_wholly_clear_of_the_screen():
    # Screen x in [-0.35, 0.35], y in [0.55, 0.95]; the target's radius
    # 3 cm and a 1 cm margin: its centre must be 4 cm beyond an edge.
    dut = RetrievalPlanner(setup=PlannerSetup(**TARGET))
    assert out_from_under(dut.setup, [0.0, 0.50])
    assert not out_from_under(dut.setup, [0.0, 0.52])
    assert out_from_under(dut.setup, [-0.40, 0.70])
    assert not out_from_under(dut.setup, [-0.37, 0.70])
    # A pull the arm cannot finish past the edge is not a retrieval: the
    # T's retrievals from just inside the screen's near edge all end clear.
    tee = TEE
    _, status, planned = _plan_retrieval_at(tee, [-0.18, 0.57])
    assert planned and status.action_log[-1].kind == "retrieve"
    pull = status.queue[-1].trajectory
    from tbas_drake.core.arm_model import ArmModel
    end = kinematics.tool_point_W(ArmModel().hand_pose(
        pull.value(pull.end_time())[:, 0]), status.face.target_G)
    assert out_from_under(dut.setup, end)


def test_the_plan_tells_the_contact_solver_which_face_pulls():
    # During a pull the target is expected on the face the pull holds it
    # with; on the way there (or in any other motion) nowhere.
    setup = PlannerSetup(**TARGET, swing=SHORT_SWING)
    dut, _, context = _planner_with_inputs(setup, schema=_assimilated())
    port = dut.GetOutputPort("expected_contact_G")
    assert np.all(np.isnan(port.Eval(context)))
    q = np.asarray(setup.swing.home_q)
    face = FaceCandidate(edge_index=3, point_G=np.array([0.25, 0.04]),
                         normal_G=np.array([0.0, -1.0]),
                         target_G=np.array([0.25, 0.07]), enclosure=0.6)
    for kind, expected in (("swing-in", None), ("pull", [0.25, 0.04]),
                           ("release", None)):
        context.get_mutable_abstract_state(0).set_value(PlannerStatus(
            phase="retrieve", face=face,
            motion=Motion(kind, hold(q, 0.0, 0.3))))
        if expected is None:
            assert np.all(np.isnan(port.Eval(context)))
        else:
            np.testing.assert_allclose(port.Eval(context), expected)


def test_the_diagram_wires_the_plan_to_the_contact_solver():
    from tbas_drake.experiments.diagram import build_tbas_diagram
    from tbas_drake.experiments.scenario import load_scenario
    handles = build_tbas_diagram(load_scenario())
    context = handles.diagram.CreateDefaultContext()
    solver = handles.systems["contact"]
    port = solver.GetInputPort("expected_contact_G")
    solver_context = solver.GetMyContextFromRoot(context)
    assert port.HasValue(solver_context)
    assert np.all(np.isnan(port.Eval(solver_context)))


@pytest.mark.parametrize("seen", ["tool track", "self", "target"])
def test_whatever_the_body_schema_holds_is_never_the_target(seen):
    # Out in the open within the bare hand's reach, of the target's colour:
    # the tool's own track (as the body schema names it) or an is_self
    # object is never taken for the target; an object on another track is.
    from tbas_drake.core.messages import Observations, ObservedObject
    setup = PlannerSetup(**TARGET)
    schema = _assimilated()
    schema.tool_id = 4
    dut, simulator, context = _planner_with_inputs(
        setup, schema=schema, likelihood=Likelihood())
    q = np.asarray(setup.swing.home_q)
    # The last action's check, with the action budget spent: what the
    # camera shows decides between retrieved and not_found.
    context.get_mutable_abstract_state(0).set_value(PlannerStatus(
        phase="retrieve", actions=PlannerConfig().max_actions,
        motion=Motion("check", hold(q, 0.0, 0.01))))
    red = ObservedObject(id={"tool track": 4, "self": 103, "target": 5}[seen],
                         color=(0.9, 0.1, 0.1), center_W=np.array([0.05, 0.45]),
                         axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                         area_m2=0.003, is_self=seen == "self")
    dut.GetInputPort("observations").FixValue(
        context, Observations(time_s=0.0, objects=[red]))
    simulator.AdvanceTo(0.06)
    status = dut.status(context)
    assert status.phase == "done"
    assert status.outcome == ("retrieved" if seen == "target"
                              else "not_found")


def test_the_task_needs_the_target_as_the_memory_knows_it():
    # No true-value defaults: a task without the memory's radius is refused;
    # identification and `tbas learn` (which measures it) need none.
    assert PlannerSetup().target_radius_m is None
    assert PlannerSetup().target_color is None
    with pytest.raises(ValueError, match="radius"):
        RetrievalPlanner(setup=PlannerSetup())
    RetrievalPlanner(setup=PlannerSetup(identify_only=True))
    RetrievalPlanner(setup=PlannerSetup(learn_pokes=4))


def test_learn_takes_the_target_radius_from_the_camera():
    # `tbas learn` knows nothing of the target but what it sees: the
    # radius its pokes plan with is the one of the area the camera sees
    # (here a 2.5 cm target, not the world's 3 cm).
    from tbas_drake.core.messages import (
        ContactEstimate,
        Observations,
        ObservedObject,
    )
    setup = PlannerSetup(swing=SHORT_SWING, learn_pokes=1)
    dut, simulator, context = _planner_with_inputs(
        setup, schema=_assimilated())
    dut.GetInputPort("contact").FixValue(context, ContactEstimate())
    target = ObservedObject(id=2, color=(0.2, 0.8, 0.2),
                            center_W=np.array([0.1, 0.5]),
                            axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                            area_m2=math.pi * 0.025**2)
    dut.GetInputPort("observations").FixValue(
        context, Observations(time_s=0.5, objects=[target]))
    simulator.AdvanceTo(setup.swing.end_s + 0.2)
    status = dut.status(context)
    assert status.phase in ("learn", "done")
    assert status.seen_radius_m == pytest.approx(0.025, rel=1e-9)
    assert learned_radius_m(dut.setup, status) == pytest.approx(0.025)


@pytest.mark.parametrize("area_m2, found", [(math.pi * 0.03**2, True),
                                            (0.02, False)])
def test_with_no_colour_known_the_target_is_told_by_its_size(area_m2, found):
    # A memory that recorded no colour: an object of about the target's
    # area (≤ 2.5 times the disc's) is the target, a larger one is not.
    from tbas_drake.core.messages import Observations, ObservedObject
    dut = RetrievalPlanner(setup=PlannerSetup(target_radius_m=0.03))
    obj = ObservedObject(id=5, color=(0.2, 0.2, 0.9),
                         center_W=np.array([0.05, 0.45]), axis_angle_rad=0.0,
                         contour_W=np.zeros((0, 2)), area_m2=area_m2)
    seen = target_seen(dut.setup, Observations(objects=[obj]), BodySchema())
    assert (seen is not None) == found


def _arm_and_tool_outlines(arm, polygon, q):
    return [Polygon(o) for o in arm.link_outlines_W(q)] + [
        Polygon(strategy.polygon_in_W(Polygon(polygon), arm.hand_pose(q)))]


def _way_in_samples(status, samples=200):
    """The arm's configurations along the approach and the swing-in."""
    qs = []
    for motion in [status.motion, status.queue[0]]:
        trajectory = motion.trajectory
        for t in np.linspace(trajectory.start_time(), trajectory.end_time(),
                             samples):
            qs.append(trajectory.value(t)[:, 0])
    return qs


def test_the_way_in_goes_round_the_objects_lying_on_the_table():
    # A tool put down on the table lies in the plane the arm's links
    # sweep (tool_choice.md: the arm struck the T it had put down, 14
    # times): the retrieval's way in plans round it.
    from tbas_drake.core.messages import ObservedObject
    target = np.array([0.05, 0.7])
    dut, first, planned = _plan_retrieval_at(TEE, target)
    assert planned and first.motion.kind == "approach"
    arm = dut.planning.arm
    # A 6 cm square where the middle link passes halfway along the first
    # way in (an object the camera saw lying there).
    q_mid = _way_in_samples(first)[100]
    joints = arm.joint_positions_W(q_mid)
    centre = (joints[1] + joints[2]) / 2
    square = Point(*centre).buffer(0.03, cap_style=3)
    hits = [any(o.intersects(square) for o in _arm_and_tool_outlines(
        arm, TEE, q)) for q in _way_in_samples(first)]
    assert any(hits)  # the first way in goes through it
    lying = ObservedObject(
        id=4, color=(0.2, 0.6, 0.9), center_W=np.asarray(centre),
        axis_angle_rad=0.0, area_m2=square.area,
        contour_W=np.asarray(square.exterior.coords)[:-1])
    status = PlannerStatus(phase="search", pickup={"_seen": [lying]})
    assert plan_retrieval(dut.planning, status, 0.0, np.asarray(
        dut.setup.swing.home_q), None, TEE, target)
    assert not any(
        o.intersects(square) for q in _way_in_samples(status)
        for o in _arm_and_tool_outlines(arm, TEE, q))
