"""CcaContingency: canonical correlations against an independent CCA (the
classic whitened cross-covariance formula through scipy.linalg), and the
tool judgement on synthetic object motions."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
import pytest
import scipy.linalg

from tbas_drake.core.messages import Observations, ObservedObject
from tbas_drake.perception.cca_contingency import (
    CcaContingency,
    CcaContingencyConfig,
    canonical_correlations,
    ridge_canonical_correlations,
)


def reference_cca(X, Y):
    """Classic CCA: singular values of Cxx^-1/2 Cxy Cyy^-1/2."""
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    n = len(X)
    Cxx, Cyy, Cxy = Xc.T @ Xc / n, Yc.T @ Yc / n, Xc.T @ Yc / n
    Wx = np.real(scipy.linalg.inv(scipy.linalg.sqrtm(Cxx)))
    Wy = np.real(scipy.linalg.inv(scipy.linalg.sqrtm(Cyy)))
    return scipy.linalg.svdvals(Wx @ Cxy @ Wy)


def latent_signals(rho, n, rng):
    """X, Y (n, 3) whose population canonical correlations are `rho`,
    mixed by random invertible matrices."""
    U = rng.standard_normal((n, 3))
    E = rng.standard_normal((n, 3))
    V = U * rho + E * np.sqrt(1 - np.square(rho))
    A, B = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    return U @ A + 5.0, V @ B - 2.0


def test_matches_the_classic_formula_and_the_population_values():
    rng = np.random.default_rng(1)
    rho = np.array([0.95, 0.6, 0.2])
    X, Y = latent_signals(rho, 20000, rng)
    ours = canonical_correlations(X, Y, ridge=0.0)
    np.testing.assert_allclose(ours, reference_cca(X, Y), atol=1e-8)
    np.testing.assert_allclose(ours, rho, atol=0.02)


def test_small_windows_agree_with_the_reference():
    rng = np.random.default_rng(2)
    for _ in range(20):
        X, Y = latent_signals(rng.uniform(0, 1, 3), 30, rng)
        np.testing.assert_allclose(
            canonical_correlations(X, Y), reference_cca(X, Y), atol=1e-7
        )


def test_invariant_to_invertible_maps_of_either_block():
    rng = np.random.default_rng(3)
    X, Y = latent_signals(np.array([0.8, 0.4, 0.1]), 200, rng)
    M = rng.standard_normal((3, 3)) + 3 * np.eye(3)
    np.testing.assert_allclose(
        canonical_correlations(X @ M, Y * 1e3),
        canonical_correlations(X, Y),
        atol=1e-7,
    )


def test_never_breaks_on_a_still_or_degenerate_object():
    rng = np.random.default_rng(4)
    X = rng.standard_normal((40, 3))
    for Y in (
        np.zeros((40, 3)),
        np.ones((40, 3)),
        np.column_stack([X[:, 0], X[:, 0], np.zeros(40)]),
    ):
        rho = canonical_correlations(X, Y, ridge=0.02)
        assert np.all(np.isfinite(rho)) and np.all((rho >= 0) & (rho <= 1))
    # Still (up to pixel jitter): the ridge keeps it near zero.
    jitter = 1e-4 * rng.standard_normal((40, 3))
    assert canonical_correlations(X, jitter, ridge=0.02)[0] < 0.05
    # Rank deficient but moving with the hand: still found.
    held = np.column_stack([X[:, 0], 2 * X[:, 0], np.zeros(40)])
    assert canonical_correlations(X, held, ridge=0.0)[0] > 0.999
    assert canonical_correlations(np.zeros((1, 3)), X[:1]).tolist() == [0] * 3


# --- the system on synthetic motions -------------------------------------

RATE_HZ = 30.0


def hand_pose(t):
    """A persistently exciting planar hand motion starting at t = 0.5."""
    s = np.clip((t - 0.5) / 0.5, 0, 1)
    x = 0.35 + s * (
        0.05 * np.sin(2 * np.pi * 0.7 * t)
        + 0.02 * np.sin(2 * np.pi * 1.6 * t + 1)
    )
    y = 0.25 + s * (
        0.04 * np.sin(2 * np.pi * 0.9 * t + 2)
        + 0.02 * np.sin(2 * np.pi * 1.3 * t)
    )
    phi = -0.5 + s * (
        0.4 * np.sin(2 * np.pi * 1.1 * t + 0.5)
        + 0.15 * np.sin(2 * np.pi * 0.5 * t)
    )
    return np.array([x, y, phi])


def held(t, offset=(0.15, 0.02), shift=(0.0, 0.0)):
    x, y, phi = hand_pose(t)
    c, s = np.cos(phi), np.sin(phi)
    center = np.array(
        [
            x + c * offset[0] - s * offset[1] + shift[0],
            y + s * offset[0] + c * offset[1] + shift[1],
        ]
    )
    angle = (phi + np.pi / 2) % np.pi - np.pi / 2
    return center, angle


def circling(t):
    w = 2 * np.pi / 3
    return (
        np.array([-0.5 + 0.1 * np.cos(w * t), 0.3 + 0.1 * np.sin(w * t)]),
        (w * t + np.pi / 2) % np.pi - np.pi / 2,
    )


def observed(obj_id, pose, rng):
    center, angle = pose
    return ObservedObject(
        id=obj_id,
        color=(0.5, 0.5, 0.5),
        center_W=center + 0.0008 * rng.standard_normal(2),
        axis_angle_rad=float(angle + 0.01 * rng.standard_normal()),
        contour_W=np.zeros((0, 2)),
    )


def simulate(objects_at, duration_s=4.0, config=None, epoch_at=None):
    """Runs the system; objects_at(t) lists the ObservedObjects of the
    frame taken at t; epoch_at(t), if given, the hand's epoch. The
    observations read at t are the previous frame's, as in the diagram.
    Returns Contingency samples."""
    dut = CcaContingency(period_s=1 / RATE_HZ, config=config)
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    samples = []
    frame_times = np.arange(0.0, duration_s, 1 / RATE_HZ)
    for k, t in enumerate(frame_times):
        previous = (
            Observations()
            if k == 0
            else Observations(
                time_s=frame_times[k - 1],
                objects=objects_at(frame_times[k - 1]),
            )
        )
        dut.GetInputPort("observations").FixValue(
            context, AbstractValue.Make(previous)
        )
        dut.GetInputPort("hand_state").FixValue(
            context, np.concatenate([hand_pose(t), np.zeros(6)])
        )
        if epoch_at is not None:
            dut.GetInputPort("hand_epoch").FixValue(
                context, [float(epoch_at(t)), np.nan, np.nan])
        simulator.AdvanceTo(t + 0.5 / RATE_HZ)
        samples.append(dut.GetOutputPort("contingency").Eval(context))
    return samples


def correlation_of(c, obj_id):
    return c.correlations[c.object_ids.index(obj_id)]


def test_the_held_object_is_the_tool_not_the_circling_or_still_one():
    rng = np.random.default_rng(5)
    still = (np.array([0.2, 0.6]), 0.3)
    samples = simulate(
        lambda t: [
            observed(0, circling(t), rng),
            observed(1, still, rng),
            observed(2, held(t), rng),
        ]
    )
    final = samples[-1]
    assert final.tool_id == 2
    assert final.detected_at_s - 0.5 < 1.5
    assert correlation_of(final, 2) > 0.9
    assert correlation_of(final, 0) < 0.5
    assert correlation_of(final, 1) < 0.1
    # Before the hand moves nothing is judged.
    assert all(c.tool_id == -1 for c in samples if c.time_s < 0.5)


def test_a_new_hand_epoch_judges_afresh():
    """Object 2 is held, then put down at 3 s (a new epoch) while the hand
    takes object 3: the tool is 2, then none, then 3."""
    rng = np.random.default_rng(6)
    put_down = held(3.0)

    def objects_at(t):
        if t < 3.0:
            return [observed(2, held(t), rng),
                    observed(3, (np.array([-0.3, 0.2]), 0.0), rng)]
        return [observed(2, put_down, rng),
                observed(3, held(t, offset=(0.12, -0.03)), rng)]

    samples = simulate(objects_at, duration_s=6.0,
                       epoch_at=lambda t: 0 if t < 3.0 else 1)
    before = [c for c in samples if c.time_s < 2.9]
    assert before[-1].tool_id == 2
    just_after = [c for c in samples if 3.0 < c.time_s < 3.2]
    assert just_after and all(c.tool_id == -1 for c in just_after)
    final = samples[-1]
    assert final.tool_id == 3 and final.detected_at_s > 3.0


def test_once_the_tool_is_found_only_new_frames_change_the_judgement():
    rng = np.random.default_rng(5)
    dut = CcaContingency(period_s=1 / RATE_HZ)
    state = dut.CreateDefaultContext().get_abstract_state(0).get_value()
    frame_times = np.arange(0.0, 3.0, 1 / RATE_HZ)
    for k, t in enumerate(frame_times[1:], start=1):
        seen = frame_times[k - 1]
        state = dut.step(
            state,
            Observations(time_s=seen,
                         objects=[observed(2, held(seen), rng)]),
            hand_pose(t), t)
    assert state.contingency.tool_id == 2
    judged = state.contingency
    # An update with the same (already used) frame: the hand is remembered,
    # the judgement kept.
    t = frame_times[-1] + 1 / RATE_HZ
    stale = Observations(time_s=frame_times[-2],
                         objects=[observed(2, held(frame_times[-2]), rng)])
    after = dut.step(state, stale, hand_pose(t), t)
    assert after.contingency is judged
    assert t in after.hand_times and t not in state.hand_times
    # The next frame is judged again.
    fresh = Observations(time_s=frame_times[-1],
                         objects=[observed(2, held(frame_times[-1]), rng)])
    t_next = t + 1 / RATE_HZ
    judged_again = dut.step(after, fresh, hand_pose(t_next), t_next)
    assert judged_again.contingency.time_s == t_next
    assert judged_again.contingency.tool_id == 2
    assert correlation_of(judged_again.contingency, 2) > 0.9


def test_in_step_then_not_is_rejected():
    """A box that copies the hand's motion until 2 s, then circles: while
    both qualify no tool is named; then the held object is."""
    rng = np.random.default_rng(6)

    def box(t):
        if t < 2.0:
            return held(t, offset=(0.0, 0.0), shift=(-0.9, 0.0))
        return circling(t)

    samples = simulate(
        lambda t: [observed(0, box(t), rng), observed(1, held(t), rng)],
        duration_s=5.0,
    )
    assert samples[-1].tool_id == 1
    assert samples[-1].detected_at_s > 2.0
    during = [c for c in samples if 1.2 < c.time_s < 2.0]
    assert all(correlation_of(c, 0) > 0.9 for c in during)
    assert all(c.tool_id == -1 for c in during)
    assert correlation_of(samples[-1], 0) < 0.5


def test_empty_hand_names_no_tool_and_self_is_never_the_tool():
    rng = np.random.default_rng(7)

    def frame(t):
        link = observed(102, held(t, offset=(-0.05, 0.0)), rng)
        link.is_self = True
        return [observed(0, circling(t), rng), link]

    samples = simulate(frame)
    assert all(c.tool_id == -1 for c in samples)
    assert correlation_of(samples[-1], 102) > 0.9  # the arm moves with it


def test_dropped_frames_only_thin_the_samples():
    rng = np.random.default_rng(8)
    drop = np.random.default_rng(9)

    def frame(t):
        return [observed(0, circling(t), rng), observed(1, held(t), rng)]

    dut_samples = []
    dut = CcaContingency(period_s=1 / RATE_HZ)
    state = dut._initial_state()
    for t in np.arange(0.0, 4.0, 1 / RATE_HZ):
        dropped = drop.uniform() < 0.2
        obs = Observations(
            time_s=t, objects=[] if dropped else frame(t), frame_dropped=dropped
        )
        state = dut.step(state, obs, hand_pose(t), t)
        dut_samples.append(state.contingency)
    assert dut_samples[-1].tool_id == 1
    assert correlation_of(dut_samples[-1], 0) < 0.5


def test_windows_are_fixed_size_arrays():
    dut = CcaContingency(period_s=0.1,
                         config=CcaContingencyConfig(window_s=2.0))
    state = dut._initial_state()
    assert state.samples.shape == (12, 22, 6)
    assert np.isnan(state.above_since).all()


def test_stacked_ridge_correlations_are_each_pairs_own():
    # One stacked call for all objects gives, bit for bit, what one call
    # per object gives.
    rng = np.random.default_rng(7)
    pairs = [(rng.standard_normal((n, 3)), rng.standard_normal((n, 3)))
             for n in (8, 20, 57)]
    pairs.append((pairs[0][0], pairs[0][0] @ rng.standard_normal((3, 3))))
    stacked = ridge_canonical_correlations(pairs, ridge=0.02)
    for (X, Y), rho in zip(pairs, stacked):
        np.testing.assert_array_equal(
            rho, canonical_correlations(X, Y, ridge=0.02))


def test_the_config_loads_from_yaml_names_bad_fields_and_is_used():
    default = yaml_load_typed(schema=CcaContingencyConfig, data="{}")
    assert default == CcaContingencyConfig() and default.problems() == []
    bad = yaml_load_typed(schema=CcaContingencyConfig,
                          data="{max_objects: 0, threshold: 1.5}")
    assert bad.problems() == ["max_objects: must be at least 1, got 0",
                              "threshold: must be in (0, 1], got 1.5"]
    with pytest.raises(ValueError, match="max_objects"):
        CcaContingency(period_s=0.1, config=bad)
    # The window holds window_s / period_s samples and two more.
    dut = CcaContingency(period_s=0.1, config=CcaContingencyConfig(
        window_s=1.0, max_objects=3))
    assert dut._initial_state().samples.shape == (3, 12, 6)
