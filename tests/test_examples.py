"""The example scripts run, so they never rot."""

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_replace_module_swaps_the_contact_solver():
    handles = _load("replace_module").main()
    assert handles.systems["contact"].get_name() == "never_touches"


def test_custom_tool_is_identified():
    record = _load("custom_tool").main()
    assert record["tool"] == "rake"
    assert record["contingency"]["tool_detected"]
    assert record["body_schema"]["iou_truth"] > 0.75


def test_full_episode_script_runs_to_an_outcome():
    status = _load("full_episode").main(["--tool", "T",
                                         "--time-limit", "40"])
    assert status.phase == "done"
    assert status.outcome in ("retrieved", "not_found")
