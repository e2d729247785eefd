"""Whole episodes under failure and repetition: a simulation that fails
ends the episode with outcome "error" and its message (and `tbas evaluate`
counts it and goes on); the same seed gives the same record."""

import json

import numpy as np
import pytest

from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.evaluation.plan import make_plan
from tbas_drake.experiments.evaluation.run import record_path, run_evaluation
from tbas_drake.experiments.evaluation.worker import run_spec_episode
from tbas_drake.experiments.scenario import load_scenario
import tbas_drake.world.sensors
from tbas_drake.world.tools import load_tool

FAILURE_TIME_S = 0.3


@pytest.fixture
def failing_wrist_sensor(monkeypatch):
    """The wrist sensor's output throws from inside the simulation (as a
    Drake system does when the plant fails) once the time passes 0.3 s."""
    original = tbas_drake.world.sensors.WristWrenchSensor._calc_wrench

    def calc(self, context, output):
        if context.get_time() > FAILURE_TIME_S:
            raise RuntimeError("injected sensor failure\nsecond line")
        original(self, context, output)

    monkeypatch.setattr(
        tbas_drake.world.sensors.WristWrenchSensor, "_calc_wrench", calc
    )


def test_a_failing_simulation_ends_the_episode_with_error(failing_wrist_sensor):
    scenario = load_scenario()
    result = run_episode(scenario, tool=load_tool("T"), mode="identify")
    record = result.record
    assert record["outcome"] == "error"
    assert record["message"] == "injected sensor failure"
    # It stopped where it failed, and the record still holds what it can.
    assert FAILURE_TIME_S <= record["sim_time_s"] < FAILURE_TIME_S + 0.1
    assert record["tool"] == "T" and record["seed"] == scenario.seed
    assert record["inertia"]["truth"]["mass_kg"] == pytest.approx(0.22)
    json.dumps(record)  # still a record that can be written


def test_evaluate_counts_the_error_and_goes_on(failing_wrist_sensor, tmp_path):
    plan = make_plan(
        ["T"],
        targets=[(0.05, 0.78)],
        no_target_cases=1,
        seeds=1,
        mode="identify",
    )
    real, other = plan

    def episode(spec):
        if spec == real:  # a real episode, whose simulation fails
            return run_spec_episode(spec)
        return {
            "tool": spec.label,
            "seed": spec.seed,
            "outcome": None,
            "sim_time_s": 9.5,
            "wall_time_s": 0.01,
            "actions": None,
            "contingency": {"tool_detected": True},
        }

    summary = run_evaluation(
        plan,
        tmp_path,
        engine="inline",
        episode_fn=episode,
        progress=False,
        plots=False,
        reaches={"T": 0.96},
    )
    assert summary["episodes"] == 2 and summary["errors"] == 1
    failed = json.loads(record_path(tmp_path, real).read_text())
    assert failed["outcome"] == "error" and failed["success"] is False
    assert failed["message"] == "injected sensor failure"
    went_on = json.loads(record_path(tmp_path, other).read_text())
    assert went_on["success"] is True


def _identify(seed: int) -> dict:
    scenario = load_scenario()
    scenario.seed = seed
    return run_episode(scenario, tool=load_tool("T"), mode="identify").record


def _without_wall_time(record: dict) -> str:
    return json.dumps(
        {k: v for k, v in record.items() if k != "wall_time_s"}, sort_keys=True
    )


def test_same_seed_same_record_and_another_seed_another_noise():
    first, again, other = _identify(7), _identify(7), _identify(8)
    assert first["outcome"] != "error" and other["outcome"] != "error"
    assert _without_wall_time(first) == _without_wall_time(again)
    # Another seed: other wrench noise, so another inertia estimate.
    a, b = first["inertia"]["estimate"], other["inertia"]["estimate"]
    assert a is not None and b is not None
    assert a["izz_com_kgm2"] != b["izz_com_kgm2"]
    assert a["mass_kg"] != b["mass_kg"]
    # ... close to each other, as both are estimates of the same tool.
    assert a["mass_kg"] == pytest.approx(b["mass_kg"], rel=0.2)
    assert np.isfinite([a["mass_kg"], b["mass_kg"]]).all()
