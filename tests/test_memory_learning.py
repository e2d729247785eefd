"""How the associative memory learns: the online update against a hand
computation, the spread's calibration on synthetic residuals, and the
online update in a world that changed (a heavier target) and one that did
not."""

from dataclasses import replace
import math

import numpy as np
import pytest

from tbas_drake.sensation.associative_memory import (
    AssociativeMemory,
    OnlineRule,
    Poke,
    SpreadStatistics,
    learn_memory,
    predict,
    update_memory,
)
from tbas_drake.sensation.memory_learning import (
    small_sample_factor,
    spread_line,
)

# A 0.2 kg body with μ = 0.3 slides J² / (2 m² μ g) after an impulse J.
K_TRUE = 1.0 / (2.0 * 0.2**2 * 0.3 * 9.81)  # ≈ 4.25 m / (N·s)²
# The synthetic blows: 5 % of the displacement and 2 mm spread, 2 mm
# across, displacements from 0 to 15 cm (`tbas learn`'s strikes of 0-17 cm
# show about 2 mm and 1-2 %, with one in ten far beyond: see
# docs/results/memory.md).
RELATIVE_NOISE, ABSOLUTE_NOISE_M, MAX_DISPLACEMENT_M = 0.05, 0.002, 0.15
# Student-t quantiles at Φ(2) = 0.97725, from tables: ν = 7, 7.5, 13.
T_7, T_7_5, T_13 = 2.42881, 2.39518, 2.21180


def hand_memory() -> AssociativeMemory:
    """a = 2, var(ln a) = 0.01, σ = 4 mm + 0.1·ŝ; statistics of 10 pokes
    of σ about 1 cm (weights 1e4) whose line is θ = (1 mm, 0.08) (M θ =
    b), whose across-push residuals were 2 mm."""
    return AssociativeMemory(
        a_m_per_N2s2=2.0, gain_log_variance=0.01, sigma0_m=0.004,
        sigma_slope=0.1, lateral_sigma_m=0.002,
        statistics=SpreadStatistics(
            information=np.array([[1e5, 5e3], [5e3, 500.0]]),
            moments=np.array([500.0, 45.0]), weight=10.0,
            lateral_sum_m2=10 * 0.002**2),
        target_radius_m=0.03, num_pokes=10)


def test_online_update_within_the_gate_against_a_hand_computation():
    # J = (0.2, 0): |J|² = 0.04, ŝ = 0.08; seen 0.07 along, 1 mm across.
    memory = update_memory(hand_memory(), Poke(
        np.array([0.2, 0.0]), 0.0, np.array([0.07, 0.001])))
    # c = max(4 mm, 1 cm) = 0.01; g = 0.08/0.09; n = 0.004 + 0.1·0.08
    # = 0.012, σy² = (0.012/0.09)² = 0.0177778; P = 0.01 + 0.02² = 0.0104;
    # ν = ln(0.08/0.09) = -0.117783; S = g²·P + σy² = 0.0259951
    # (ν² = 0.01387 < 9 S: within the gate); K = P g/S = 0.355623;
    # a = 2·exp(K ν) = 1.917957; P' = P σy²/S = 0.00711246.
    assert memory.a_m_per_N2s2 == pytest.approx(1.917957, abs=2e-6)
    assert memory.gain_log_variance == pytest.approx(0.00711246, abs=2e-8)
    # The spread: e = √(π/2)·0.01·0.012/√(0.08²·0.0104 + 0.012²) / f(10)
    # = 0.0103646 / (t_7/2) = 0.00853475, z = (1, 0.08), weight 1/0.012²
    # = 6944.44; statistics forgotten by 0.95: M = [[101944.44, 5305.556],
    # [5305.556, 519.4444]], b = [534.26907, 47.491525]; θ = M⁻¹b =
    # (1.03018e-3, 0.0809054); times f(10.5) = t_7.5/2.
    e = 1.2533141 * 0.01 * 0.012 / math.sqrt(0.0064 * 0.0104 + 0.000144)
    assert e / (T_7 / 2) == pytest.approx(0.00853475, rel=1e-5)
    assert memory.sigma0_m == pytest.approx(1.03018e-3 * T_7_5 / 2,
                                            rel=1e-4)
    assert memory.sigma_slope == pytest.approx(0.0809054 * T_7_5 / 2,
                                               rel=1e-4)
    # Across: √((0.95·10·0.002² + 0.001²)/10.5) = 1.92725 mm.
    assert memory.lateral_sigma_m == pytest.approx(1.92725e-3, rel=1e-5)
    assert memory.statistics.weight == pytest.approx(10.5)
    assert (memory.num_pokes, memory.online_updates) == (11, 1)
    np.testing.assert_array_equal(memory.pokes[-1], [0.2, 0, 0, 0.07, 0.001])


def test_online_update_beyond_the_gate_against_a_hand_computation():
    # The same blow moved the target 2 cm only (a heavier target).
    before = hand_memory()
    memory = update_memory(before, Poke(
        np.array([0.2, 0.0]), 0.0, np.array([0.02, 0.0])))
    # ν = ln(0.03/0.09) = -1.098612: ν² = 1.206949 > 9 S = 0.233956 and
    # the 6 cm innovation is above the 1 cm resolution: the world changed.
    # S = ν²/9 = 0.134105 (ν at the gate), P = (S − σy²)/g² = 0.147227,
    # K = P g/S = 0.975864; a = 2·exp(K ν) = 0.684581; P' = P σy²/S =
    # 0.0195173.
    assert memory.a_m_per_N2s2 == pytest.approx(0.684581, abs=2e-6)
    assert memory.gain_log_variance == pytest.approx(0.0195173, abs=2e-7)
    # Not evidence of the spread: it stays as it was.
    assert memory.statistics == before.statistics
    assert (memory.sigma0_m, memory.sigma_slope) == (0.004, 0.1)
    # Without the change gate (a gate no innovation passes), the plain
    # Kalman step: K = 0.355623, a = 2·exp(K ν) = 1.353177.
    plain = update_memory(before, Poke(np.array([0.2, 0.0]), 0.0,
                                       np.array([0.02, 0.0])),
                          OnlineRule(gate_sigmas=1e9))
    assert plain.a_m_per_N2s2 == pytest.approx(1.353177, abs=2e-6)


def test_a_small_innovation_never_says_the_world_changed():
    # A memory sure of its blows (σ = 0.5 mm + 0.05·ŝ): |J| = 0.05, ŝ = 5
    # mm, seen 14 mm. With c = 1 cm: ν = ln(0.024/0.015) = 0.4700, g = 1/3,
    # σy = 0.00075/0.015, S = 0.0036556: ν is 7.8 √S, but the 9 mm
    # innovation is below the 1 cm resolution: a plain Kalman step.
    memory = replace(hand_memory(), sigma0_m=0.0005, sigma_slope=0.05)
    poke = Poke(np.array([0.0, 0.05]), 0.0, np.array([0.0, 0.014]))
    plain = update_memory(memory, poke, OnlineRule(gate_sigmas=1e9))
    assert update_memory(memory, poke).a_m_per_N2s2 == pytest.approx(
        plain.a_m_per_N2s2, rel=1e-12)
    # With a 5 mm resolution (c = 5 mm: ν = ln(0.019/0.010) = 0.64185, 7.1
    # √S) it is a changed world: S = ν²/9 = 0.0457752, P = (S − σy²)/g² =
    # 0.160601 (σy = 0.075, g = 0.5), K = P g/S = 1.754234, a = 2·exp(K ν)
    # = 6.16636.
    finer = update_memory(memory, poke, OnlineRule(resolution_m=0.005))
    assert finer.a_m_per_N2s2 == pytest.approx(6.16636, rel=1e-5)


def test_a_poke_without_impulse_teaches_nothing():
    memory = hand_memory()
    assert update_memory(memory, (np.zeros(2), 0.0, [0.05, 0.0])) is memory


def test_spread_line_and_small_sample_factor_by_hand():
    # M θ = b with θ = (1 mm, 0.08): the unconstrained solution.
    M = np.array([[10.0, 0.5], [0.5, 0.05]])
    np.testing.assert_allclose(spread_line(M, [0.05, 0.0045]),
                               [0.001, 0.08], rtol=1e-12)
    # b = (0.05, 0.002): unconstrained θ = (0.01, -0.06); with the slope at
    # 0, σ0 = 0.05/10 (cost -0.025), with σ0 at 0, slope = 0.04 (cost
    # -0.00008): σ0 only.
    np.testing.assert_allclose(spread_line(M, [0.05, 0.002]), [0.005, 0.0])
    # Nothing to learn from: zero.
    np.testing.assert_array_equal(spread_line(M, [-1.0, -1.0]), [0.0, 0.0])
    assert small_sample_factor(16) == pytest.approx(T_13 / 2, rel=1e-5)
    assert small_sample_factor(1e6) == pytest.approx(1.0, abs=1e-5)


def world_pokes(n, gain, seed, max_displacement_m=MAX_DISPLACEMENT_M):
    """Blows whose noise-free displacements are uniform in
    [0, max_displacement_m] in a world of `gain`, in random directions."""
    rng = np.random.default_rng(seed)
    pokes = []
    for _ in range(n):
        s_true = rng.uniform(0.0, max_displacement_m)
        angle = rng.uniform(-math.pi, math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        s = max(0.0, s_true * (1.0 + RELATIVE_NOISE * rng.standard_normal())
                + ABSOLUTE_NOISE_M * rng.standard_normal())
        across = ABSOLUTE_NOISE_M * rng.standard_normal()
        pokes.append(Poke(math.sqrt(s_true / gain) * u, 0.0,
                          s * u + across * np.array([-u[1], u[0]])))
    return pokes


def scores(memory, pokes):
    """(fraction within 1σ, within 2σ, median absolute error)."""
    errors, sigmas = [], []
    for poke in pokes:
        recall = predict(memory, poke.impulse_W)
        u = poke.impulse_W / np.linalg.norm(poke.impulse_W)
        errors.append(float(poke.displacement_W @ u) - recall.mean_m)
        sigmas.append(recall.sigma_m)
    z = np.abs(errors) / np.array(sigmas)
    return np.mean(z <= 1), np.mean(z <= 2), float(np.median(np.abs(errors)))


def test_the_spread_is_calibrated_on_synthetic_residuals():
    """Gaussian blows, memories from 16 pokes each: over 200 memories the
    held-out displacements lie within the recalled 1σ in 68 % and within
    2σ in 95 % of the cases (the Student-t factor makes up for the spread
    estimated from few pokes; without it, 2σ holds about 93 %)."""
    within_1, within_2 = [], []
    for seed in range(200):
        memory = learn_memory(world_pokes(16, K_TRUE, seed))
        one, two, _ = scores(memory, world_pokes(100, K_TRUE, 1000 + seed))
        within_1.append(one)
        within_2.append(two)
    assert np.mean(within_1) == pytest.approx(0.68, abs=0.06)
    assert np.mean(within_2) == pytest.approx(0.95, abs=0.02)


def test_a_heavier_target_is_learned_within_three_contacts():
    """Twice the mass: a quarter of the displacement for the same impulse.
    From memories of 16 pokes (10 seeds), three blows on the heavy target
    bring the median recall error on further heavy blows below 2 cm (it
    was several centimetres), and the gain near the quarter."""
    heavy = K_TRUE / 4
    for seed in range(10):
        memory = learn_memory(world_pokes(16, K_TRUE, seed))
        # The heavy target's blows of the same impulses move it 0-4 cm.
        held_out = world_pokes(50, heavy, 500 + seed,
                               MAX_DISPLACEMENT_M / 4 * 1.6)
        assert scores(memory, held_out)[2] > 0.03
        for poke in world_pokes(3, heavy, 700 + seed,
                                MAX_DISPLACEMENT_M / 4 * 1.6):
            memory = update_memory(memory, poke)
        assert scores(memory, held_out)[2] < 0.02
        assert memory.a_m_per_N2s2 / heavy == pytest.approx(1.0, abs=0.35)


def test_an_unchanged_world_keeps_the_memory():
    """The same world: after 30 more blows each of 10 memories keeps its
    gain within 10 % of the truth and stays calibrated."""
    for seed in range(10):
        memory = learn_memory(world_pokes(16, K_TRUE, seed))
        for poke in world_pokes(30, K_TRUE, 300 + seed):
            memory = update_memory(memory, poke)
        assert memory.a_m_per_N2s2 / K_TRUE == pytest.approx(1.0, abs=0.1)
        one, two, _ = scores(memory, world_pokes(200, K_TRUE, 900 + seed))
        assert 0.5 <= one <= 0.85 and two >= 0.85


def test_pokes_the_impulse_does_not_explain_are_left_out():
    """Two blows of 30 that went 70 % farther than their impulses say (as
    a strike the contact solver felt only in part): left out, the gain and
    the spread are those of the other 28 alone."""
    clean = world_pokes(28, K_TRUE, 11)
    wild = [Poke(p.impulse_W, 0.0, 1.7 * p.displacement_W)
            for p in world_pokes(2, K_TRUE, 13)]  # 14 cm blows: 24 cm
    alone, both = learn_memory(clean), learn_memory(clean + wild)
    assert both.statistics.weight == 28 and both.num_pokes == 30
    assert both.a_m_per_N2s2 == pytest.approx(alone.a_m_per_N2s2, rel=1e-9)
    assert both.sigma0_m == pytest.approx(alone.sigma0_m, rel=1e-9)
    assert both.sigma_slope == pytest.approx(alone.sigma_slope, rel=1e-9,
                                             abs=1e-12)
    # Kept in, they would have pulled the gain up: the least squares gain
    # through the origin of all 30 is 10 % higher.
    x = np.array([p.impulse_W @ p.impulse_W for p in clean + wild])
    d = np.array([np.linalg.norm(p.displacement_W) for p in clean + wild])
    assert float(x @ d / (x @ x)) > 1.1 * alone.a_m_per_N2s2
