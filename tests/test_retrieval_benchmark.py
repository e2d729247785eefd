"""benchmarks/retrieval.py's plumbing: each planner's settings reach its
episodes' scenarios (checked with a planner setting that exists), the
baseline runs without localisation, and the side-by-side table from
hand-made evaluation summaries."""

import importlib.util
import json
from pathlib import Path

import pytest

from tbas_drake.experiments.evaluation.plan import scenario_for
from tbas_drake.experiments.scenario import load_scenario

BENCHMARK = Path(__file__).resolve().parent.parent / "benchmarks" / (
    "retrieval.py")


@pytest.fixture(scope="module")
def benchmark():
    spec = importlib.util.spec_from_file_location("retrieval_benchmark",
                                                  BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_planners_settings_reach_every_episode(benchmark, tmp_path):
    default = load_scenario().retrieval_planner.max_actions
    eight = benchmark.Planner("eight", {"retrieval_planner":
                                        {"max_actions": default // 2}})
    targets = [(0.05, 0.78), (-0.1, 0.7)]
    plan = benchmark.planner_plan(eight, ["T", "F"], targets,
                                  tmp_path / "eight", no_target_cases=1)
    assert len(plan) == 2 * (2 + 1)
    assert json.loads(Path(plan[0].scenario).read_text()) == eight.settings
    for spec in plan:
        scenario = scenario_for(spec)
        assert scenario.retrieval_planner.max_actions == default // 2
        assert spec.use_localization
    assert [spec.target_W for spec in plan[:3]] == [*targets, None]
    # The adaptive planner sets nothing: the default scenario.
    adaptive = benchmark.planner_plan(benchmark.PLANNERS["adaptive"], ["T"],
                                      targets, tmp_path / "adaptive")
    assert adaptive[0].scenario is None
    assert scenario_for(adaptive[0]).retrieval_planner.max_actions == default
    baseline = benchmark.planner_plan(benchmark.PLANNERS["baseline"], ["T"],
                                      targets, tmp_path / "baseline")
    assert not any(spec.use_localization for spec in baseline)
    assert benchmark.PLANNERS["drag"].settings == {
        "retrieval_planner": {"strategy": "drag"}}


def _summary(per_tool: dict) -> dict:
    def group(rate, scored, sim):
        return {"success_rate": rate, "scored_episodes": scored,
                "sim_time_s_median": sim, "episodes": scored, "errors": 0}

    tools = {tool: group(*figures) for tool, figures in per_tool.items()}
    scored = sum(g["scored_episodes"] for g in tools.values())
    right = sum(g["success_rate"] * g["scored_episodes"]
                for g in tools.values())
    return {**group(right / scored, scored, 20.0), "per_tool": tools}


def test_the_table_side_by_side(benchmark):
    figures = benchmark.comparison({
        "adaptive": _summary({"T": (1.0, 3, 18.0), "F": (2 / 3, 3, 25.5)}),
        "baseline": _summary({"T": (1 / 3, 3, 61.3)}),
    })
    assert figures["per_tool"]["T"]["baseline"]["right"] == 1
    assert figures["per_tool"]["F"]["baseline"] is None
    assert figures["overall"]["adaptive"]["right"] == 5
    lines = benchmark.format_comparison(figures).splitlines()
    assert lines[0] == ("| tool | adaptive: success, sim time | baseline: "
                        "success, sim time |")
    assert lines[2] == "| T | 3/3 100%, 18.0 s | 1/3 33%, 61.3 s |"
    assert lines[3] == "| F | 2/3 67%, 25.5 s | – |"
    assert lines[4] == "| all | 5/6 83%, 20.0 s | 1/3 33%, 20.0 s |"
