"""Strikes: the effective mass against Drake's own plant, the impulse for a
wanted slide by hand, the slide that clears the screen by hand, and the
action-choice rule on synthetic beliefs."""

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
import pytest
from scipy.stats import norm

from tbas_drake.action.planner.config import PlannerSetup
from tbas_drake.action.planner.strike_choice import blocked_slide_m
from tbas_drake.action.planner.strike_expectation import (
    ActionOption,
    StrikeRecall,
    aimed_slide_m,
    choose_action,
    clearing_slide_m,
    furthest_slide_m,
    impulse_for_slide,
    least_slide_m,
    slide_probability,
    strike_chain,
    strike_success,
    with_delivery,
)
from tbas_drake.action.planner.strikes import (
    contact_speed_for_impulse,
    effective_mass_kg,
    joint_limited_speed_m_s,
    strike_impulse_Ns,
    target_mass_from_strike,
)
from tbas_drake.core.arm_model import ArmModel, PlanarBody
from tbas_drake.core.messages import Likelihood
from tbas_drake.sensation.associative_memory import (
    AssociativeMemory,
    DisplacementPrediction,
)
from tests.test_arm_model import make_plant

CLOUD = PlanarBody(1.2, (0.15, 0.0), 0.01)


def _drake_strikes(payload, seed):
    """Ten random (plant, context, q, point_G, u, J): Drake's translational
    Jacobian J (2 × 3) of the tool point at joint angles q."""
    plant, arm = make_plant(payload)
    context = plant.CreateDefaultContext()
    grip = plant.GetFrameByName("grip", arm)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, 3)
        point_G = rng.uniform(-0.2, 0.3, 2)
        angle = rng.uniform(0, 2 * math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        plant.SetPositions(context, q)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, grip, [*point_G, 0.0],
            plant.world_frame(), plant.world_frame())[:2]
        yield plant, context, grip, q, point_G, u, J


@pytest.mark.parametrize("payload", [None, CLOUD])
def test_effective_mass_is_drakes_operational_inertia(payload):
    for plant, context, _, q, point_G, u, J in _drake_strikes(payload, 3):
        M = plant.CalcMassMatrix(context)
        Ju = J.T @ u
        expected = 1.0 / (Ju @ np.linalg.solve(M, Ju))
        assert effective_mass_kg(ArmModel(), q, point_G, u, payload) == (
            pytest.approx(expected, rel=1e-9))


def test_a_heavy_tool_delivers_more_at_the_same_speed():
    q, point_G, u = np.array([1.2, 0.6, 0.3]), [0.25, 0.0], [0.0, -1.0]
    light = effective_mass_kg(ArmModel(), q, point_G, u, None)
    heavy = effective_mass_kg(ArmModel(), q, point_G, u, CLOUD)
    assert heavy > light
    assert strike_impulse_Ns(0.8, heavy, 0.2) > strike_impulse_Ns(
        0.8, light, 0.2)


def test_impulse_and_speed_for_a_wanted_slide_by_hand():
    memory = AssociativeMemory(a_m_per_N2s2=4.0)
    # s = a·J²: 0.16 m takes J = √(0.16 / 4) = 0.2 N·s.
    assert impulse_for_slide(memory, 0.16) == pytest.approx(0.2)
    # Λ = 1 kg against m = 0.25 kg: reduced mass 0.2 kg, so 1 m/s.
    assert contact_speed_for_impulse(0.2, 1.0, 0.25) == pytest.approx(1.0)
    assert strike_impulse_Ns(1.0, 1.0, 0.25) == pytest.approx(0.2)
    # And back: the mass that explains 0.2 N·s at 1 m/s against 1 kg.
    assert target_mass_from_strike(0.2, 1.0, 1.0) == pytest.approx(0.25)
    assert target_mass_from_strike(1.0, 1.0, 1.0) is None


SETUP = PlannerSetup(target_radius_m=0.03)  # screen x ±0.35, y 0.55-0.95


def test_the_slide_that_clears_the_screen_by_hand():
    # The screen grown by 0.03 + 0.01: its near edge at y = 0.51.
    assert clearing_slide_m(SETUP, [0.0, 0.7], [0.0, -1.0]) == (
        pytest.approx(0.19))
    # Along −x from x = 0.2: to x = −0.39, 0.59 m.
    assert clearing_slide_m(SETUP, [0.2, 0.7], [-1.0, 0.0]) == (
        pytest.approx(0.59))
    # Diagonally from (0.3, 0.6): y reaches 0.51 after 0.09·√2, x reaches
    # 0.39 first, after 0.09·√2 too; equal, so 0.1273.
    d = np.array([1.0, -1.0]) / math.sqrt(2)
    assert clearing_slide_m(SETUP, [0.3, 0.6], d) == pytest.approx(
        0.09 * math.sqrt(2))
    assert clearing_slide_m(SETUP, [0.0, 0.4], [0.0, -1.0]) == 0.0
    # Toward the base, it may slide to the base's nearest point: 0.7 m.
    assert furthest_slide_m(SETUP, [0.0, 0.7], [0.0, -1.0]) == (
        pytest.approx(0.7))


def test_slide_probability_and_the_aim_by_hand():
    prediction = DisplacementPrediction(0.2, 0.02, 0.005)
    # N(0.2, 0.02²) in [0.19, 0.4]: Φ(10) − Φ(−0.5).
    assert slide_probability(prediction, 0.19, 0.4) == pytest.approx(
        norm.cdf(10) - norm.cdf(-0.5))
    assert slide_probability(prediction, 0.3, 0.2) == 0.0
    memory = AssociativeMemory(a_m_per_N2s2=4.0, sigma0_m=0.01,
                               sigma_slope=0.1)
    # σ at the least slide 0.19: 0.01 + 0.019 = 0.029; 1.5 σ beyond it.
    assert aimed_slide_m(memory, 0.19, 0.7) == pytest.approx(
        0.19 + 1.5 * 0.029)
    assert aimed_slide_m(memory, 0.19, 0.2) == pytest.approx(0.195)
    # The impulse delivered 10 % off what was planned: the slide (∝ J²)
    # 20 % off, σ √(0.029² + 0.038²) at 0.19; the aim rises with it.
    assert aimed_slide_m(memory, 0.19, 0.7, 0.1) == pytest.approx(
        0.19 + 1.5 * math.hypot(0.029, 0.2 * 0.19))
    np.testing.assert_allclose(with_delivery([0.03, 0.0], [0.2, 0.5], 0.1),
                               [0.05, 0.1])


def _belief(center, sigma_m, cell=0.01):
    """A Gaussian belief over the table's front, on a 1 cm grid."""
    x = np.arange(-0.5, 0.5, cell) + cell / 2
    y = np.arange(0.3, 1.05, cell) + cell / 2
    X, Y = np.meshgrid(x, y)
    P = np.exp(-((X - center[0])**2 + (Y - center[1])**2)
               / (2 * sigma_m**2))
    return Likelihood(origin_W=np.array([-0.5, 0.3]), cell_m=cell,
                      probability=P / P.sum(),
                      most_likely_W=np.asarray(center, float))


def _strike_option(belief, aim, impulse, memory, duration_s=4.0):
    prediction = DisplacementPrediction(
        memory.a_m_per_N2s2 * impulse**2, 0.02, 0.005)
    return ActionOption("strike", strike_success(
        SETUP, belief, np.asarray(aim), np.array([0.0, -1.0]),
        (0.04, 0.04), prediction), duration_s)


def test_a_heavy_tool_strikes_a_light_one_drags_a_wide_belief_sweeps():
    memory = AssociativeMemory(a_m_per_N2s2=3.7)
    aim = [0.0, 0.68]  # 0.17 m from clear of the screen, toward the base
    tight = _belief(aim, 0.01)
    # The heavy tool's strike at its speed limit: Λ = 5 kg, 1.1 m/s,
    # m = 0.2 kg: J = 1.1·0.2·5/5.2 = 0.2115 N·s, s = 3.7·J² = 0.166 m
    # against the 0.17 m it needs (+2 σ of 0.02): about half.
    heavy_J = strike_impulse_Ns(1.1, 5.0, 0.2)
    heavy = _strike_option(tight, aim, heavy_J, memory)
    # A light tool, Λ = 0.7 kg: J = 1.1·0.2·0.7/0.9 = 0.171, s = 0.108 m.
    light = _strike_option(tight, aim, strike_impulse_Ns(1.1, 0.7, 0.2),
                           memory)
    drag = ActionOption("drag", 0.0, 9.0)  # only brings it nearer
    pull = ActionOption("retrieve", 0.9, 10.0)
    assert heavy.probability == pytest.approx(
        norm.cdf((0.7 - 0.166) / 0.02) - norm.cdf(
            (0.17 - 3.7 * heavy_J**2) / 0.02), abs=0.03)
    assert light.probability < 0.01
    assert choose_action([pull, heavy], 0.3) is heavy
    assert choose_action([pull, light], 0.3) is pull
    assert choose_action([drag, light], 0.3) is None  # the drag, then
    # A wide belief: a strike or a pull reaches little of it; the sweep
    # over the band holding most of it is likelier per second.
    wide = _belief([0.0, 0.75], 0.12)
    wide_strike = _strike_option(wide, aim, heavy_J, memory)
    assert wide_strike.probability < 0.2
    sweep = ActionOption("sweep", 0.6 * 0.9, 20.0)
    wide_pull = ActionOption("retrieve", 0.05, 10.0)
    assert choose_action([wide_pull, wide_strike, sweep], 0.3) is sweep


def test_a_slide_is_blocked_where_the_robots_own_tool_lies():
    # The arm straight up (q = [π/2, 0, 0]): the hand at (0, 0.65) facing
    # +y, a 10 cm square tool ahead of it: x in [−0.05, 0.05], y in
    # [0.65, 0.75]. A target at (0.3, 0.7) sliding along −x touches its
    # right side when its centre is at x = 0.08: after 0.22 m (checked
    # every 5 mm).
    square = np.array([[0.0, -0.05], [0.1, -0.05], [0.1, 0.05],
                       [0.0, 0.05]])
    q = np.array([math.pi / 2, 0.0, 0.0])
    blocked = blocked_slide_m(ArmModel(), square, q, [0.3, 0.7],
                              [-1.0, 0.0], 0.03, 0.0, 0.6)
    assert 0.22 - 1e-9 <= blocked <= 0.225 + 1e-9
    # Along +x nothing is in the way.
    assert blocked_slide_m(ArmModel(), square, q, [0.3, 0.7], [1.0, 0.0],
                           0.03, 0.0, 0.6) == math.inf


def test_the_least_slide_also_brings_the_target_within_the_bare_hand():
    # At (−0.45, 0.61) the target is clear of the screen already (x below
    # −0.35 − 0.04) but 0.758 m from the base, beyond the bare hand's 0.65
    # (less 0.01). Straight toward the base it must slide 0.758 − 0.64.
    point = np.array([-0.45, 0.61])
    u = -point / np.linalg.norm(point)
    assert clearing_slide_m(SETUP, point, u) == 0.0
    assert least_slide_m(SETUP, point, u) == pytest.approx(
        np.linalg.norm(point) - 0.64)
    # Along −y from (0.0, 0.7): clear of the screen after 0.19 m, within
    # reach at once: 0.19.
    assert least_slide_m(SETUP, [0.0, 0.7], [0.0, -1.0]) == pytest.approx(
        0.19)
    # Along +x from (0.5, 0.6), away from the base: never within reach.
    assert least_slide_m(SETUP, [0.5, 0.6], [1.0, 0.0]) == math.inf


def test_the_joint_limited_strike_speed_against_drakes_jacobian():
    # With the hand angle held, the tool point's fastest speed along u is
    # that at which the first joint reaches its limit, for the joint rates
    # Drake's own Jacobian gives for the motion (u, ω = 0).
    limits = np.array([3.0, 4.0, 5.0])  # any limits: the rule is checked
    for plant, context, grip, q, point_G, u, Jv in _drake_strikes(None, 5):
        Jw = plant.CalcJacobianAngularVelocity(
            context, JacobianWrtVariable.kV, grip, plant.world_frame(),
            plant.world_frame())[2]
        rates = np.linalg.solve(np.vstack([Jv, Jw]), [*u, 0.0])
        expected = float(np.min(limits / np.abs(rates)))
        assert joint_limited_speed_m_s(ArmModel(), q, point_G, u, limits) == (
            pytest.approx(expected, rel=1e-9))


def test_a_strike_chain_by_hand():
    # σ 1 cm at every slide; the target at (0, 0.7) is 0.19 m from clear
    # along −y and may slide 0.7 m.
    memory = AssociativeMemory(a_m_per_N2s2=4.0, sigma0_m=0.01,
                               sigma_slope=0.0)
    aim, u = np.array([0.0, 0.7]), np.array([0.0, -1.0])
    tight = _belief(aim, 0.01)
    step = DisplacementPrediction(0.08, 0.01, 0.005)
    chain = strike_chain(SETUP, memory, tight, aim, u, (0.04, 0.04), step,
                         math.inf, 2.0)
    # 0.08 now, ceil(0.11 / 0.08) = 2 more: 3 strikes; this one does its
    # part (slides at least 0.08 − 2σ) with Φ(2); the last has 0.03 left
    # and aims 1.5 σ beyond it, so it ends in [0.03, 0.54] with
    # probability Φ(1.5) − Φ(−49.5). The face (±4 cm) meets the belief
    # (σ 1 cm) but for its tails beyond 4 σ.
    assert chain.strikes == 3
    assert chain.duration_s == pytest.approx(6.0)
    met = 1.0 - 2.0 * norm.sf(4.05)  # cells reach 4.05 σ (grid offset)
    assert chain.probability == pytest.approx(
        norm.cdf(2.0) * norm.cdf(1.5) * met, abs=2e-3)
    # One strike that clears is no chain; nor is a slide the robot's own
    # arm would stop within 2 σ of this strike's.
    clears = DisplacementPrediction(0.25, 0.01, 0.005)
    assert strike_chain(SETUP, memory, tight, aim, u, (0.04, 0.04), clears,
                        math.inf, 2.0) is None
    assert strike_chain(SETUP, memory, tight, aim, u, (0.04, 0.04), step,
                        0.095, 2.0) is None


def test_a_heavy_tool_chains_strikes_a_light_one_pulls():
    # The same 2.3 s strike: the heavy tool's slides 0.12 m (2 strikes to
    # clear 0.19 m), the light one's 0.04 m (5 strikes); the pull is 0.9
    # likely in 9 s (0.1 per s).
    memory = AssociativeMemory(a_m_per_N2s2=4.0, sigma0_m=0.01,
                               sigma_slope=0.0)
    aim, u = np.array([0.0, 0.7]), np.array([0.0, -1.0])
    tight = _belief(aim, 0.01)

    def chain(step_m):
        return strike_chain(SETUP, memory, tight, aim, u, (0.04, 0.04),
                            DisplacementPrediction(step_m, 0.01, 0.005),
                            math.inf, 2.3)

    heavy, light = chain(0.12), chain(0.04)
    assert (heavy.strikes, light.strikes) == (2, 5)
    pull = ActionOption("retrieve", 0.9, 9.0)
    assert choose_action([pull, heavy], 0.3) is heavy  # 0.93 / 4.6 s
    assert choose_action([pull, light], 0.3) is pull  # 0.93 / 11.5 s


def test_a_target_off_the_aim_is_met_at_the_speed_the_run_has_there():
    # A run at 1 m/s to 0.08 m, braking linearly to rest at 0.10 m; aimed
    # to meet the target 0.09 m in (at 0.5 m/s). Λ = 1 kg, m = 0.25 kg:
    # J = 0.2·v; a = 4: s = 4·(0.2 v)² = 0.16 v².
    memory = AssociativeMemory(a_m_per_N2s2=4.0, sigma0_m=0.01,
                               sigma_slope=0.0)
    travel = np.array([0.0, 0.08, 0.10])
    speed = np.array([1.0, 1.0, 0.0])
    recall = StrikeRecall(memory, 0.09, travel, speed, 1.0, 0.25)
    mean, sigma = recall([-0.005, 0.0, 0.005, 0.02, -0.2])
    # Met at 0.75, 0.5, 0.25 m/s; beyond the run's end and before its
    # start, not at all.
    np.testing.assert_allclose(
        mean, 0.16 * np.array([0.75, 0.5, 0.25, 0.0, 0.0])**2)
    np.testing.assert_allclose(sigma, 0.01)
    # With σ 1 mm: a belief 5 mm beyond the aim (σ 1 mm) is met at about
    # 0.25 m/s and slides 0.01 m, far short of the 0.19 m that clears the
    # screen, and of the 0.04 − 2σ a chain's first strike must do (at the
    # aim, 0.5 m/s: 0.04 m). A belief at the aim: its cells lie 0.5 mm
    # either side (the grid); those short of the aim are met faster
    # (0.525 m/s, 0.044 m) and do their part, those 0.5 mm beyond (0.475
    # m/s, 0.0361 m) with 1 − Φ(1.9), and farther ones not at all; times
    # the last strike's Φ(1.5). On the grid, the row 0.5 mm beyond holds
    # e^(−1/8) / Σₖ e^(−(k + ½)²/2) = 0.352 of the mass.
    memory = AssociativeMemory(a_m_per_N2s2=4.0, sigma0_m=0.001,
                               sigma_slope=0.0)
    recall = StrikeRecall(memory, 0.09, travel, speed, 1.0, 0.25)
    aim, u = np.array([0.0, 0.7]), np.array([0.0, -1.0])
    beyond = _belief(aim + 0.005 * u, 0.001, cell=0.001)
    at_aim = DisplacementPrediction(0.04, 0.001, 0.005)
    assert strike_success(SETUP, beyond, aim, u, (0.04, 0.04),
                          recall) < 1e-9
    assert strike_chain(SETUP, memory, beyond, aim, u, (0.04, 0.04),
                        at_aim, math.inf, 2.0, recall).probability < 1e-9
    chain = strike_chain(SETUP, memory, _belief(aim, 0.001, cell=0.001),
                         aim, u, (0.04, 0.04), at_aim, math.inf, 2.0, recall)
    assert chain.strikes == 5  # 0.04 now, ceil(0.15 / 0.04) = 4 more
    rows = np.exp(-(np.arange(-8, 8) + 0.5)**2 / 2)
    beyond_row = math.exp(-1 / 8) / rows.sum()
    assert beyond_row == pytest.approx(0.352, abs=1e-3)
    assert chain.probability == pytest.approx(
        (0.5 + beyond_row * norm.sf(1.9)) * norm.cdf(1.5), abs=1e-3)
