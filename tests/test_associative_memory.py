"""The associative memory: learning on synthetic pokes with a known
constant, recall, and the memory file (round trip, strict validation)."""

import json
import math

import numpy as np
import pytest

from tbas_drake.sensation.associative_memory import (
    FORMAT_VERSION,
    MIN_SPREAD_M,
    MemoryFileError,
    Poke,
    learn_memory,
    load_memory,
    memory_to_dict,
    predict,
    save_memory,
)

# A 0.2 kg body with μ = 0.3 slides J² / (2 m² μ g) after an impulse J.
MASS_KG, MU, G = 0.2, 0.3, 9.81
K_TRUE = 1.0 / (2.0 * MASS_KG**2 * MU * G)  # ≈ 4.25 m / (N·s)²


def synthetic_pokes(n=40, *, noise=0.0, lateral_m=0.0, seed=0):
    """Pokes as the contact solver reports them: the impulse the tool gave
    the target, which moves along +J (lines only matter: half the pokes
    carry the opposite sign)."""
    rng = np.random.default_rng(seed)
    pokes = []
    for _ in range(n):
        angle = rng.uniform(-np.pi, np.pi)
        magnitude = rng.uniform(0.05, 0.25)
        J = magnitude * np.array([np.cos(angle), np.sin(angle)])
        T = rng.uniform(-0.05, 0.05)
        s = K_TRUE * magnitude**2
        s *= 1.0 + noise * rng.standard_normal()
        u = J / magnitude
        if rng.uniform() < 0.5:
            J = -J
        n_perp = np.array([-u[1], u[0]])
        d = s * u + lateral_m * rng.standard_normal() * n_perp
        pokes.append((J, T, d))
    return pokes


def test_learns_the_known_constant_exactly_without_noise():
    memory = learn_memory(synthetic_pokes(), tool="T")
    assert memory.a_m_per_N2s2 == pytest.approx(K_TRUE, rel=1e-9)
    assert memory.num_pokes == 40 and memory.online_updates == 0
    assert memory.r_squared == pytest.approx(1.0, abs=1e-9)
    assert memory.median_abs_error_m < 1e-9
    # No residual: no spread but the numerical floor, a gain known exactly.
    assert memory.sigma0_m == MIN_SPREAD_M
    assert memory.sigma_slope == pytest.approx(0.0, abs=1e-9)
    assert memory.gain_log_variance < 1e-9
    # Recall: J = 0.2 N·s → 4.247·0.04 = 0.170 m.
    recall = predict(memory, [0.2, 0.0])
    assert recall.mean_m == pytest.approx(K_TRUE * 0.04, rel=1e-9)
    assert recall.sigma_m < 1e-5


def test_learns_the_constant_and_spread_from_noisy_pokes():
    pokes = synthetic_pokes(400, noise=0.1, lateral_m=0.004, seed=3)
    memory = learn_memory(pokes, tool="T")
    assert memory.a_m_per_N2s2 == pytest.approx(K_TRUE, rel=0.03)
    # Residuals are 10 % of s: σ(s) = 0.1·s, no constant part (the
    # Student-t factor is 1.003 for 400 pokes).
    assert memory.sigma_slope == pytest.approx(0.1, rel=0.1)
    assert memory.sigma0_m < 0.001
    assert memory.lateral_sigma_m == pytest.approx(0.004, rel=0.1)
    # The gain's own uncertainty: 10 % per poke over 400 pokes is 0.5 %.
    assert math.sqrt(memory.gain_log_variance) == pytest.approx(0.005,
                                                               rel=0.2)
    # Held-out pokes: median relative error near the noise level.
    held_out = synthetic_pokes(100, noise=0.1, seed=4)
    errors = [
        abs(predict(memory, J).mean_m - np.linalg.norm(d))
        / np.linalg.norm(d)
        for J, T, d in held_out
    ]
    assert np.median(errors) < 0.1


def test_accepts_poke_records_and_rejects_too_few():
    pokes = [Poke(J, T, d) for J, T, d in synthetic_pokes(5)]
    assert learn_memory(pokes).num_pokes == 5
    with pytest.raises(ValueError, match="at least 3 pokes"):
        learn_memory(synthetic_pokes(2))
    zero = [(np.zeros(2), 0.0, np.zeros(2))] * 5
    with pytest.raises(ValueError, match="at least 3 pokes"):
        learn_memory(zero)


def test_save_load_round_trip(tmp_path):
    memory = learn_memory(
        synthetic_pokes(30, noise=0.05),
        tool="branch",
        target_color=(0.9, 0.1, 0.1),
    )
    path = save_memory(memory, tmp_path / "sub" / "memory.json")
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    assert data["tool"] == "branch"
    assert data["num_pokes"] == 30
    for key in ("fit", "spread", "created_utc", "code_version", "target"):
        assert key in data
    assert data["code_version"]
    loaded = load_memory(path)
    for name in (
        "a_m_per_N2s2",
        "gain_log_variance",
        "sigma0_m",
        "sigma_slope",
        "lateral_sigma_m",
        "online_updates",
        "target_radius_m",
        "target_color",
        "tool",
        "num_pokes",
        "r_squared",
        "median_abs_error_m",
        "created_utc",
        "code_version",
    ):
        assert getattr(loaded, name) == getattr(memory, name), name
    np.testing.assert_array_equal(loaded.pokes, memory.pokes)
    for name in ("information", "moments"):
        np.testing.assert_array_equal(getattr(loaded.statistics, name),
                                      getattr(memory.statistics, name))
    assert loaded.statistics.weight == memory.statistics.weight == 30.0
    assert loaded.statistics.lateral_sum_m2 == (
        memory.statistics.lateral_sum_m2)
    assert not (tmp_path / "sub" / "memory.json.tmp").exists()


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


def _valid_dict():
    return memory_to_dict(learn_memory(synthetic_pokes(10), tool="T"))


@pytest.mark.parametrize(
    "edit, message",
    [
        # Version 1 (σ = σ0 + slope·s with a 2 mm floor, no statistics).
        (
            lambda d: d.update(format_version=1),
            r"incompatible format_version 1; this code reads version 2 "
            r"\(regenerate with `tbas learn`\)",
        ),
        (
            lambda d: d.update(format="something-else"),
            "not an associative memory file",
        ),
        (
            lambda d: d["fit"].pop("a_m_per_N2s2"),
            "missing key 'fit.a_m_per_N2s2'",
        ),
        (
            lambda d: d["fit"].update(a_m_per_N2s2="big"),
            "'fit.a_m_per_N2s2' must be a number",
        ),
        (
            lambda d: d["fit"].update(a_m_per_N2s2=-1.0),
            "'fit.a_m_per_N2s2' must be >= 0",
        ),
        (
            lambda d: d["fit"].update(a_m_per_N2s2=0.0),
            "predicts no displacement",
        ),
        (
            lambda d: d["spread"].update(sigma0_m=0.0),
            "'spread.sigma0_m' must be > 0",
        ),
        (
            lambda d: d["fit"].update(gain_log_variance=-0.1),
            "'fit.gain_log_variance' must be >= 0",
        ),
        (
            lambda d: d["spread"]["statistics"].update(moments=[1.0]),
            "'spread.statistics.moments' must be 2 numbers",
        ),
        (
            lambda d: d["spread"]["statistics"].update(
                information=[[1, 0], [0, "x"]]),
            "'spread.statistics.information' must be 2 by 2 numbers",
        ),
        (
            lambda d: d["spread"]["statistics"].pop("weight"),
            "missing key 'spread.statistics.weight'",
        ),
        (lambda d: d.update(num_pokes=0), "'num_pokes' must be an integer"),
        (
            lambda d: d.update(online_updates=11),
            "'online_updates' must be at most 'num_pokes'",
        ),
        (lambda d: d["target"].update(color=[2, 0, 0]), "'target.color'"),
        (lambda d: d["pokes"].update(rows=[[1, 2, 3]]), "'pokes.rows'"),
        (lambda d: d.pop("spread"), "missing key 'spread'"),
    ],
)
def test_incompatible_or_invalid_files_are_rejected(tmp_path, edit, message):
    data = _valid_dict()
    edit(data)
    path = _write(tmp_path / "memory.json", data)
    with pytest.raises(MemoryFileError, match=message) as info:
        load_memory(path)
    assert str(path) in str(info.value)


def test_non_finite_numbers_are_rejected(tmp_path):
    text = json.dumps(_valid_dict()).replace(
        '"a_m_per_N2s2": ', '"a_m_per_N2s2": NaN, "x": ', 1
    )
    path = tmp_path / "memory.json"
    path.write_text(text)
    with pytest.raises(MemoryFileError, match="must be finite"):
        load_memory(path)


def test_corrupt_and_missing_files_are_rejected(tmp_path):
    path = tmp_path / "memory.json"
    save_memory(learn_memory(synthetic_pokes(10)), path)
    path.write_text(path.read_text()[: len(path.read_text()) // 2])
    with pytest.raises(MemoryFileError, match="corrupt JSON"):
        load_memory(path)
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(MemoryFileError, match="not a text file|corrupt"):
        load_memory(path)
    _write(path, [1, 2, 3])
    with pytest.raises(MemoryFileError, match="not a JSON object"):
        load_memory(path)
    with pytest.raises(MemoryFileError, match="no such memory file"):
        load_memory(tmp_path / "absent.json")


def test_spread_grows_with_the_prediction():
    memory = learn_memory(synthetic_pokes(200, noise=0.2, seed=7))
    small, large = predict(memory, [0.05, 0]), predict(memory, [0.25, 0])
    assert large.mean_m == pytest.approx(25 * small.mean_m)
    assert large.sigma_m > small.sigma_m
    assert math.isfinite(large.lateral_sigma_m)


def test_the_first_problem_in_file_order_is_named():
    # The readers go format, provenance, target, fit, spread, pokes: with a
    # bad radius, a bad fit and bad rows, the radius is named; without it,
    # the fit; then the rows (their 5 columns).
    from tbas_drake.sensation.associative_memory import memory_from_dict

    data = _valid_dict()
    data["target"]["radius_m"] = -0.03
    data["fit"]["gain_log_variance"] = "small"
    data["pokes"]["rows"] = [[1, 2]]
    with pytest.raises(MemoryFileError, match="'target.radius_m' must be > 0"):
        memory_from_dict(data, "m.json")
    data["target"]["radius_m"] = 0.03
    with pytest.raises(MemoryFileError,
                       match="'fit.gain_log_variance' must be a number"):
        memory_from_dict(data, "m.json")
    data["fit"]["gain_log_variance"] = 0.01
    with pytest.raises(MemoryFileError,
                       match="m.json: 'pokes.rows' must be rows of 5 numbers"):
        memory_from_dict(data, "m.json")
    data["pokes"]["rows"] = [[0.1, 0.0, 0.0, 0.02, 0.0]]
    loaded = memory_from_dict(data, "m.json")
    assert loaded.target_radius_m == 0.03 and loaded.tool == "T"
    assert loaded.gain_log_variance == 0.01 and loaded.pokes.shape == (1, 5)
